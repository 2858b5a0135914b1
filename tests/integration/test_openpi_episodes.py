"""Episodes whose ``openpi`` backend talks over a real websocket on 127.0.0.1 to
``python -m give_drake.serve_policy`` in another process (``hold``; ``grounded``, which
reads the GIVE extras), and that process killed."""

import numpy as np
import pytest

from give_drake.policy.config import PolicyConfig
from give_drake.policy.observation import PolicyObservation
from give_drake.policy.openpi.backend import OpenpiBackend
from give_drake.policy.openpi.config import OpenpiConfig
from give_drake.policy.openpi.connection import PolicyServerError
from give_drake.scenario import load_scenario
from openpi_servers import (free_port, openpi_scenario_file, run_simulate, start_server,
                            stop_server)

HANDOVER_BY_S = 24.0
# For speed (the episode is one of the slowest tests): SIP's simulated VLM latency (4.65 s
# per phase by default) and the human's idle start only delay the phases, and the head
# camera at 5 Hz (not 10) still gives the policy a new frame at each 0.5 s replan.
# Handover at 16.5 s of simulation (about 25 s with the defaults): 81 s of CPU time
# (client and server), 173 s of wall time on the shared 2-core box at load 10.
FASTER = {"prompt": {"latency_s": 0.5}, "head_camera": {"rate_hz": 5.0},
          "human_actor": {"initial_relaxed_duration": 0.3, "onset_delay_jitter": 0.0}}


def run_until_handover(scenario, limit: float):
    """Simulate in 0.5 s steps until the monitor's Handover stage or ``limit`` s."""
    from pydrake.systems.analysis import Simulator

    from give_drake.diagram.builder import MakeGiveDiagram

    give = MakeGiveDiagram(scenario)
    simulator = Simulator(give.diagram)
    simulator.Initialize()
    context = simulator.get_context()
    while context.get_time() < limit and not give.monitor.results(context)["stages"]["handover"]:
        simulator.AdvanceTo(context.get_time() + 0.5)
    return give, context


@pytest.fixture(scope="module")
def hold_server():
    process, port = start_server("hold")
    yield port
    stop_server(process)


def test_episode_through_serve_policy_in_another_process(hold_server, tmp_path):
    record = run_simulate(openpi_scenario_file(tmp_path, hold_server), tmp_path / "run")
    assert not record["metrics"]["flags"]["policy_error"], record["policy_error_reason"]
    assert record["metrics"]["timings"]["policy_compute_time"]["chunks"] >= 3


def test_server_process_killed_between_requests():
    process, port = start_server("hold")
    q = np.array([0.1, 1.0, -1.0, 0.2, 0.5, -0.3])
    obs = PolicyObservation(time=0.0, arm_q=q, arm_v=np.zeros(6), robot_state=np.r_[np.zeros(7), q, 0.08])
    config = OpenpiConfig(port=port, steps_per_chunk=1, reconnect_attempts=2, reconnect_backoff_s=0.05)
    backend = OpenpiBackend(PolicyConfig(), config)
    try:
        assert backend.act(obs).horizon == 16
        process.kill()                                   # SIGKILL: no close handshake
        process.wait(timeout=10)
        obs.time = 0.5
        with pytest.raises(PolicyServerError, match="closed the connection and reconnecting "
                                                    "failed: cannot connect"):
            backend.act(obs)
    finally:
        backend.close()
        stop_server(process)


def test_episode_via_websocket_to_grounded_reaches_handover(tmp_path):
    """Acceptance: the station's openpi backend -> ``serve_policy --policy grounded`` in
    another process, started with the station's own scenario file, cameras on.  The server
    asks for the GIVE extras (raw head RGB-D, camera pose, hand, ray) in its metadata, the
    client sends them, and the served grounded policy reaches Handover.  The episode runs
    only until Handover (the wrist camera is off: grounded does not look at it).  A
    reply may take ~3 s on a loaded machine (the server plans the grasp and the delivery
    inside ``infer``), hence the 10 s reply timeout."""
    port = free_port()
    scenario_file = openpi_scenario_file(tmp_path, port, duration=HANDOVER_BY_S, cameras=True,
                                         wrist_camera=False, sections=FASTER, reply_timeout_s=10.0)
    process, _ = start_server("grounded", scenario_file, port)
    try:
        give, context = run_until_handover(load_scenario(scenario_file), HANDOVER_BY_S)
        backend = give.system("policy").backend
        assert backend.metadata["give_extras"] and backend.metadata["policy"] == "grounded"
    finally:
        log = stop_server(process)
    results = give.monitor.results(context)
    assert not results["flags"]["policy_error"], give.system("policy").error_reason(context)
    assert results["stages"]["handover"], (results, log[-2000:])
