"""The openpi backend without a simulation: its request schedule, reconnection after a
server restart, and its settings (scenario section, one-line errors)."""

import pytest

from give_drake.policy.openpi.backend import OpenpiBackend
from give_drake.policy.openpi.config import OpenpiConfig
from give_drake.policy.openpi.connection import PolicyServerError
from give_drake.policy.openpi.server import PolicyServer
from give_drake.policy.config import PolicyConfig
from openpi_servers import ScriptedPolicy, ScriptedServer, station_observation as observation


def test_requests_follow_steps_per_chunk():
    with ScriptedServer() as server:
        backend = OpenpiBackend(PolicyConfig(step=0.1), OpenpiConfig(port=server.port, steps_per_chunk=10))
        backend.reset()
        chunks = [backend.act(observation(t)) for t in (0.0, 0.5, 1.0, 1.5, 2.0)]
        backend.close()
    assert server.policies[0].requests == 3                        # at 0, 1.0 and 2.0 s
    assert chunks[1] is chunks[0] and chunks[2] is not chunks[0]   # the chunk is kept meanwhile
    assert backend.metadata == {"policy": "scripted"}


def test_reconnects_after_a_server_restart_on_the_same_port():
    first = ScriptedServer().__enter__()
    port = first.port
    config = OpenpiConfig(port=port, steps_per_chunk=1, reconnect_attempts=3, reconnect_backoff_s=0.05)
    backend = OpenpiBackend(PolicyConfig(step=0.1), config)
    backend.act(observation(0.0))
    first.shutdown()
    second = PolicyServer(ScriptedPolicy, "127.0.0.1", port).start()
    try:
        assert backend.act(observation(0.1)).horizon == 16
    finally:
        backend.close()
        second.shutdown()


def test_invalid_settings_are_one_line_errors():
    with pytest.raises(ValueError, match="policy.openpi.action_space: 'cartesian' is not one of"):
        OpenpiBackend(PolicyConfig(), OpenpiConfig(action_space="cartesian"))
    backend = OpenpiBackend(PolicyConfig(), OpenpiConfig(port=1, connect_timeout_s=0.2,
                                                         reconnect_attempts=0))
    with pytest.raises(PolicyServerError, match="cannot connect to the policy server at ws://127.0.0.1:1"):
        backend.act(observation())


def test_scenario_policy_section_configures_the_backend(tmp_path):
    from give_drake.scenario import ScenarioError, load_scenario
    from openpi_servers import openpi_scenario_file

    path = openpi_scenario_file(tmp_path, 9001, images={"cam_high": "head"}, image_size_hw=[224, 224],
                                image_layout="CHW", right_arm_columns=[0, 1, 2, 3, 4, 5],
                                right_gripper_column=6, action_dim=7, api_key_env="MY_KEY")
    config = load_scenario(path).policy.openpi
    assert (config.port, config.images, config.image_size_hw, config.action_dim) == (
        9001, {"cam_high": "head"}, [224, 224], 7)
    bad = openpi_scenario_file(tmp_path, 9001, action_space="cartesian")
    with pytest.raises(ScenarioError, match="field 'policy.openpi.action_space: 'cartesian' is not one of"):
        load_scenario(bad)
