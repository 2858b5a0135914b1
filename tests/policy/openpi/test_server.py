"""``python -m give_drake.serve_policy``: openpi's own client talks to it (metadata, action
chunks, errors as strings, /healthz, API key), two clients at once; privileged
backends are refused."""

import logging
import threading

import numpy as np
import pytest
from openpi_client.websocket_client_policy import WebsocketClientPolicy
from websockets.exceptions import InvalidStatus

from give_drake import serve_policy
from give_drake.policy.openpi.config import OpenpiConfig
from give_drake.policy.openpi.connection import PolicyConnection, PolicyServerError
from give_drake.policy.openpi.server import PolicyServer
from openpi_servers import ScriptedPolicy, r1_lite_observation, start_server, stop_server

KEY_ENV = "GIVE_TEST_POLICY_KEY"


@pytest.fixture(scope="module")
def hold_server():
    process, port = start_server("hold")
    yield port
    stop_server(process)


def test_openpi_client_gets_metadata_and_an_action_chunk(hold_server):
    client = WebsocketClientPolicy("127.0.0.1", hold_server)
    metadata = client.get_server_metadata()
    assert metadata["policy"] == "hold" and metadata["action_dim"] == 17
    reply = client.infer(r1_lite_observation())
    actions = reply["actions"]
    assert actions.shape == (16, 17) and actions.dtype == np.float32
    obs = r1_lite_observation()
    # hold: every row keeps the observed right arm and gripper (IK of FK(q))
    np.testing.assert_allclose(actions[:, 7:14], np.tile(obs["state"][7:14], (16, 1)), atol=2e-3)
    assert reply["server_timing"]["infer_ms"] > 0


def test_a_bad_observation_gets_the_error_string_then_the_connection_closes(hold_server):
    client = WebsocketClientPolicy("127.0.0.1", hold_server)
    bad = r1_lite_observation()
    bad["state"] = np.zeros(3, np.float32)
    with pytest.raises(RuntimeError, match="(?s)Error in inference server.*must be 14 finite numbers"):
        client.infer(bad)
    with pytest.raises(Exception):
        client.infer(r1_lite_observation())


def test_malformed_give_extras_get_a_one_line_error_string(hold_server):
    connection = PolicyConnection(OpenpiConfig(port=hold_server))
    try:
        metadata = connection.connect()
        assert metadata["give_extras"] is False and "give_scenario" not in metadata  # hold reads none
        bad = r1_lite_observation() | {"give/head_depth": np.zeros((4, 4), np.uint16)}
        with pytest.raises(PolicyServerError, match=r"policy server error: \S*MalformedExtras: "
                                                    r"observation 'give/head_depth' must be an"):
            connection.infer(bad)
    finally:
        connection.close()


def test_two_clients_at_once(hold_server):
    replies = []

    def one_client():
        client = WebsocketClientPolicy("127.0.0.1", hold_server)
        replies.extend(client.infer(r1_lite_observation())["actions"].shape for _ in range(3))

    threads = [threading.Thread(target=one_client) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert replies == [(16, 17)] * 6


def test_api_key_is_required_and_never_logged(monkeypatch, caplog):
    key = "sk-test-4f1c9e0b7a"
    monkeypatch.setenv(KEY_ENV, key)
    caplog.set_level(logging.DEBUG)
    server = PolicyServer(ScriptedPolicy, "127.0.0.1", 0, api_key_env=KEY_ENV).start()
    try:
        with pytest.raises(InvalidStatus):
            WebsocketClientPolicy("127.0.0.1", server.port)
        client = WebsocketClientPolicy("127.0.0.1", server.port, api_key=key)
        assert client.infer(r1_lite_observation())["actions"].shape == (16, 17)
        ours = PolicyConnection(OpenpiConfig(port=server.port, api_key_env=KEY_ENV))
        assert ours.infer(r1_lite_observation())["actions"].shape == (16, 17)
        ours.close()
        monkeypatch.delenv(KEY_ENV)
        with pytest.raises(PolicyServerError, match=f"environment variable {KEY_ENV} is not set"):
            PolicyConnection(OpenpiConfig(port=server.port, api_key_env=KEY_ENV)).connect()
    finally:
        server.shutdown()
    # openpi's client logs its own handshake headers at DEBUG (logger websockets.client);
    # nothing of ours (server or client) may log the key at any level.
    ours = [r for r in caplog.records if r.name != "websockets.client"]
    assert ours and not any(key in r.getMessage() for r in ours)


def test_refuses_to_serve_a_privileged_backend(capsys):
    assert serve_policy.main(["--policy", "expert", "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert "backend 'expert' reads privileged simulator inputs" in err
    assert len(err.strip().splitlines()) == 1


