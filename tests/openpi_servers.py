"""Policy servers that tests start and control, and short episodes against them.

``start_server(policy)`` runs ``python -m give_drake.serve_policy`` in another
process and waits for its ``/healthz``; ``r1_lite_observation()`` is what an
openpi client of an R1-Lite policy sends; ``station_observation()`` is what the
station's openpi backend is given (arm at ``ARM_Q``).

``ScriptedPolicy`` is served by the real PolicyServer (real websocket, real codec);
its replies hold the observed joints (a valid R1-Lite action chunk) until the
script says otherwise: an error, a slow reply, wrong-shape or NaN actions, or the
server going away mid-episode.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import yaml

from give_drake.common.paths import DIAGRAMS_DIR
from give_drake.policy.openpi.server import PolicyServer

HORIZON = 16
ARM_Q = np.array([0.1, 1.0, -1.0, 0.2, 0.5, -0.3])     # right arm joints of the sample observations
STARTUP_S = 90.0
ACTION_DIM = 17


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def hold_actions(state: np.ndarray) -> np.ndarray:
    rows = np.zeros((HORIZON, ACTION_DIM), np.float32)
    rows[:, :14] = state
    return rows


class ScriptedPolicy:
    """Good replies for ``good_replies`` requests, then ``fault`` (None: good forever).
    ``received`` keeps the sorted keys of every observation."""

    def __init__(self, fault: str | None = None, good_replies: int = 0, delay_s: float = 0.0,
                 server: "ScriptedServer | None" = None, metadata: dict | None = None):
        self.fault, self.good_replies, self.delay_s, self.server = fault, good_replies, delay_s, server
        self.metadata = metadata or {"policy": "scripted"}
        self.requests = 0
        self.received: list[list[str]] = []

    def reset(self) -> None:
        pass

    def infer(self, message: dict) -> dict:
        self.requests += 1
        self.received.append(sorted(message))
        state = np.asarray(message["state"], dtype=np.float32)
        actions = hold_actions(state)
        if self.fault is None or self.requests <= self.good_replies:
            return {"actions": actions}
        if self.fault == "error":
            raise RuntimeError("the model ran out of memory")
        if self.fault == "slow":
            time.sleep(self.delay_s)
            return {"actions": actions}
        if self.fault == "wrong_shape":
            return {"actions": actions[:, :14]}
        if self.fault == "nan":
            actions[3, 9] = np.nan
            return {"actions": actions}
        if self.fault == "out_of_range":
            actions[:, 8] = 10.0
            return {"actions": actions}
        if self.fault == "killed":
            threading.Thread(target=self.server.shutdown, daemon=True).start()
            time.sleep(2.0)                    # the connection goes away before any reply
            return {"actions": actions}
        raise ValueError(f"unknown fault {self.fault}")


class ScriptedServer:
    """A PolicyServer on a free loopback port serving one ScriptedPolicy per connection
    (announcing ``metadata``)."""

    def __init__(self, fault: str | None = None, good_replies: int = 0, delay_s: float = 0.0,
                 metadata: dict | None = None):
        self.policies: list[ScriptedPolicy] = []
        self._args = (fault, good_replies, delay_s)
        self._metadata = metadata
        self._server = PolicyServer(self._make_policy, "127.0.0.1", 0)
        self.port = self._server.port

    def _make_policy(self) -> ScriptedPolicy:
        policy = ScriptedPolicy(*self._args, server=self, metadata=self._metadata)
        self.policies.append(policy)
        return policy

    def shutdown(self) -> None:
        self._server.shutdown()

    def __enter__(self):
        self._server.start()
        return self

    def __exit__(self, *exc):
        self.shutdown()


def openpi_scenario_file(tmp_path: Path, port: int, duration: float = 1.1, cameras: bool = False,
                         wrist_camera: bool | None = None, sections: dict | None = None,
                         **openpi) -> Path:
    """handover.yaml with the ``openpi`` backend on 127.0.0.1:``port`` (cameras off by default;
    the wrist camera follows ``cameras`` unless ``wrist_camera`` says otherwise); ``sections``
    updates the file's sections (``{"prompt": {"latency_s": 0.5}}``)."""
    data = yaml.safe_load((DIAGRAMS_DIR / "handover.yaml").read_text())
    for section, values in (sections or {}).items():
        data[section] = data.get(section, {}) | values
    data["duration"] = duration
    data["head_camera"]["enabled"] = cameras
    data["wrist_camera"]["enabled"] = cameras if wrist_camera is None else wrist_camera
    settings = {"host": "127.0.0.1", "port": port, "connect_timeout_s": 1.0,
                "reply_timeout_s": 1.0, "reconnect_attempts": 1, "reconnect_backoff_s": 0.1}
    data["policy"] = {"backend": "openpi", "openpi": settings | openpi}
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def run_simulate(scenario: Path, out_dir: Path) -> dict:
    """``python -m give_drake.simulate`` in this process; the written episode.json."""
    from give_drake.simulate import main

    assert main(["--scenario", str(scenario), "--out", str(out_dir)]) == 0
    return json.loads((out_dir / "episode.json").read_text())


def _healthy(port: int) -> bool:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1.0) as reply:
            return reply.status == 200 and reply.read().strip() == b"OK"
    except OSError:
        return False


def start_server(policy: str, scenario: Path | None = None,
                 port: int | None = None) -> tuple[subprocess.Popen, int]:
    """``serve_policy --policy policy`` (with ``--scenario scenario``) on ``port`` (default: a free one)."""
    port = port or free_port()
    command = [sys.executable, "-m", "give_drake.serve_policy", "--policy", policy, "--port", str(port)]
    if scenario is not None:
        command += ["--scenario", str(scenario)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + STARTUP_S
    while not _healthy(port):
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            raise RuntimeError(f"serve_policy did not come up: {process.communicate()[0]}")
        time.sleep(0.2)
    return process, port


def stop_server(process) -> str:
    process.terminate()
    try:
        return process.communicate(timeout=10)[0]
    except subprocess.TimeoutExpired:
        process.kill()
        return process.communicate()[0]


def r1_lite_observation(prompt="pick up the peach and hand it to me"):
    state = np.zeros(14, np.float32)
    state[7:13] = [0.0, 1.0, -1.0, 0.0, 0.5, 0.0]
    state[13] = 0.08
    images = {k: np.zeros((240, 424, 3), np.uint8)
              for k in ("base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb")}
    return {"images": images, "state": state, "prompt": prompt}


def station_observation(t=0.0, head_hw=(480, 640)):
    """A PolicyObservation as the station's PolicySystem gives it (no GIVE extras)."""
    from give_drake.policy.observation import PolicyObservation

    state = np.zeros(14)
    state[7:13], state[13] = ARM_Q, 0.08
    head = np.full((*head_hw, 3), 200, np.uint8)
    return PolicyObservation(time=t, arm_q=ARM_Q.copy(), arm_v=np.zeros(6), robot_state=state,
                             augmented_image=head, wrist_image=np.full((240, 320, 3), 50, np.uint8),
                             instruction="hand me the peach")
