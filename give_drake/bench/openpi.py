"""openpi protocol benchmark: ``python -m give_drake.bench --only openpi``.

A ``serve_policy --policy hold`` server runs in its own process on 127.0.0.1;
the client is the ``openpi`` backend's connection, sending the R1-Lite
observation (3 cameras at 240 x 424 HWC uint8 = 916 kB, state 14, prompt), and
the same observation with the GIVE extras (raw 640 x 480 head RGB, float32 depth,
camera pose, hand with lifted keypoints, ray: + 2.15 MB), which the server
decodes and checks (``hold`` ignores them).

* round trip per infer: encode + send + server (decode, ``hold`` backend, IK of
  16 waypoints, encode) + receive + decode, median and p90 over ``requests``
  calls, and its share of the policy period (``replan_period``); the client
  process's CPU time per call (less sensitive to other jobs on the machine); the
  encoding alone with a reused ``codec.Packer`` (a fresh ``packb`` of the 3 MB
  observation with the extras costs ~15 x more: a new buffer each call);
* the same round trip with the GIVE extras, and the client's cost of adding
  them to the observation;
* throughput: requests per second answered with 1 and with 2 clients sending
  back-to-back on their own connections (threads of this process).
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
import urllib.request

import numpy as np

SERVER_START_S = 120.0


def _policy_observation(extras: bool = False):
    from give_drake.common.hand_types import HandObservation
    from give_drake.policy.observation import PolicyObservation

    rng = np.random.default_rng(0)
    q = np.array([0.1, 1.0, -1.0, 0.2, 0.5, -0.3])
    state = np.r_[np.zeros(7), q, 0.08]
    obs = PolicyObservation(time=0.0, arm_q=q, arm_v=np.zeros(6), robot_state=state,
                            augmented_image=rng.integers(0, 256, (480, 640, 3), dtype=np.uint8),
                            wrist_image=rng.integers(0, 256, (240, 320, 3), dtype=np.uint8),
                            instruction="pick up the peach and hand it to me")
    if extras:
        obs.head_rgb = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
        obs.head_depth = rng.uniform(0.3, 3.0, (480, 640)).astype(np.float32)
        obs.head_camera_pose = np.eye(4)
        obs.hand = HandObservation(True, rng.uniform(0, 640, (21, 2)), np.ones(21), "pointing", 0.9,
                                   rng.normal(size=(21, 3)), rng.normal(size=(21, 3)), 0.0)
        obs.ray_end_px, obs.ray_hit_W = np.array([320.0, 300.0]), np.array([0.7, 0.0, 0.75])
    return obs


def _observation(extras: bool = False):
    from give_drake.policy.openpi.config import OpenpiConfig
    from give_drake.policy.openpi.convention import openpi_observation

    return openpi_observation(_policy_observation(extras), OpenpiConfig(), extras)


def _build_time(extras: bool = False) -> float:
    """Median ms to build the openpi observation (letterbox 640x480 and 320x240 to 240x424)."""
    from give_drake.policy.openpi.config import OpenpiConfig
    from give_drake.policy.openpi.convention import openpi_observation

    obs, config = _policy_observation(extras), OpenpiConfig()
    return 1e3 * float(np.median([_timed(lambda: openpi_observation(obs, config, extras))
                                  for _ in range(20)]))


def _start_server(port: int) -> subprocess.Popen:
    process = subprocess.Popen([sys.executable, "-m", "give_drake.serve_policy", "--policy", "hold",
                                "--port", str(port)], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + SERVER_START_S
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1.0):
                return process
        except OSError:
            time.sleep(0.2)
    process.kill()
    raise RuntimeError("serve_policy did not start")


def _round_trips(port: int, message: dict, requests: int) -> dict:
    from give_drake.policy.openpi import codec
    from give_drake.policy.openpi.config import OpenpiConfig
    from give_drake.policy.openpi.connection import PolicyConnection

    connection = PolicyConnection(OpenpiConfig(port=port, reply_timeout_s=10.0))
    connection.connect()
    connection.infer(message)                                   # warm-up
    totals, server = [], []
    cpu_start = time.process_time()
    for _ in range(requests):
        start = time.perf_counter()
        reply = connection.infer(message)
        totals.append(time.perf_counter() - start)
        server.append(reply["server_timing"]["infer_ms"] / 1e3)
    client_cpu = (time.process_time() - cpu_start) / requests
    connection.close()
    packer = codec.Packer()                      # reused, as the connection does
    encode = [_timed(lambda: packer.pack(message)) for _ in range(20)]
    return {"median_ms": 1e3 * float(np.median(totals)), "p90_ms": 1e3 * float(np.percentile(totals, 90)),
            "server_infer_median_ms": 1e3 * float(np.median(server)),
            "client_cpu_ms": 1e3 * client_cpu,
            "encode_median_ms": 1e3 * float(np.median(encode)),
            "message_kB": len(codec.packb(message)) / 1e3}


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _throughput(port: int, message: dict, clients: int, seconds: float) -> float:
    from give_drake.policy.openpi.config import OpenpiConfig
    from give_drake.policy.openpi.connection import PolicyConnection

    counts = [0] * clients
    stop = time.monotonic() + seconds

    def client(i: int) -> None:
        connection = PolicyConnection(OpenpiConfig(port=port, reply_timeout_s=10.0))
        connection.connect()
        while time.monotonic() < stop:
            connection.infer(message)
            counts[i] += 1
        connection.close()

    start = time.monotonic()
    threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return sum(counts) / (time.monotonic() - start)


def run_all(requests: int = 50, seconds: float = 5.0, port: int = 8765) -> dict:
    from give_drake.policy.config import PolicyConfig

    message, with_extras = _observation(), _observation(extras=True)
    process = _start_server(port)
    try:
        trips = _round_trips(port, message, requests)
        extra_trips = _round_trips(port, with_extras, requests)
        one = _throughput(port, message, 1, seconds)
        two = _throughput(port, message, 2, seconds)
    finally:
        process.terminate()
        process.wait(timeout=10)
    period = PolicyConfig().replan_period
    build, extra_build = _build_time(), _build_time(extras=True)
    return {"observation_build_median_ms": build,
            "round_trip": _with_shares(trips, build, period),
            "observation_with_give_extras_build_median_ms": extra_build,
            "round_trip_with_give_extras": _with_shares(extra_trips, extra_build, period),
            "throughput_requests_per_s": {"one_client": one, "two_clients": two}}


def _with_shares(trips: dict, build_ms: float, period: float) -> dict:
    return trips | {"share_of_policy_period": trips["median_ms"] / (1e3 * period),
                    "share_with_build": (trips["median_ms"] + build_ms) / (1e3 * period)}
