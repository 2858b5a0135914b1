"""A policy server speaking openpi's websocket protocol, for the project's own backends.

Per connection: the server sends one msgpack frame of metadata, then answers each
msgpack observation with ``{"actions": (H, D) float32, "server_timing":
{"infer_ms", "prev_total_ms"}}``.  A request that fails (undecodable message,
bad observation, a backend exception) is answered with the traceback as a text
frame and the connection is closed, as openpi's server does.  ``GET /healthz``
on the same port answers ``OK``.  With ``api_key_env`` set, a connection
without the header ``Authorization: Api-Key <key>`` is refused (401).

Each connection gets its own policy from ``make_policy()`` (one connection is one
episode: stateful backends start fresh), served on its own thread, so two
clients are answered concurrently.

``BackendPolicy`` adapts a PolicySystem backend: openpi observation ->
PolicyObservation -> ``backend.act`` -> ActionChunk -> actions in the configured
action space (joint spaces through IK; see convention.py).  A backend that reads
GIVE's outputs (``GIVE_EXTRAS_READERS``, e.g. ``grounded``) is announced with
``"give_extras": true`` and ``"give_scenario"`` (the scenario fields it depends
on) in the metadata, so that the client sends the ``give/`` keys and checks
that both ends run the same scenario (give_extras.py).
"""

from __future__ import annotations

import hmac
import http
import logging
import os
import threading
import time
import traceback
from typing import Callable

import numpy as np
from websockets.exceptions import ConnectionClosed
from websockets.sync.server import serve

from give_drake.policy.openpi import codec
from give_drake.policy.openpi.config import OpenpiConfig
from give_drake.policy.openpi.connection import WEBSOCKET_LOG
from give_drake.policy.openpi.convention import (STATE_DIM, actions_from_chunk,
                                                 policy_observation)
from planning.action_chunk import ActionChunk

LOG = logging.getLogger(__name__)


class BackendPolicy:
    """One PolicySystem backend behind openpi's ``infer(observation) -> {"actions"}``."""

    def __init__(self, name: str, backend, policy_config, ik, give_scenario: dict | None = None):
        """``give_scenario``: announced with ``give_extras: true`` when the backend reads the extras."""
        self.name = name
        self.give_scenario = give_scenario
        self.backend = backend
        self.policy_config = policy_config
        self.config: OpenpiConfig = policy_config.openpi
        self.ik = ik
        self._clock_start = time.monotonic()

    @property
    def metadata(self) -> dict:
        c = self.config
        metadata = {"server": "give_drake", "policy": self.name, "action_space": c.action_space,
                    "action_dim": c.action_dim if c.action_space != "tcp" else 10,
                    "state_dim": STATE_DIM, "step_s": self.policy_config.step,
                    "horizon": c.serve_horizon or self.policy_config.horizon,
                    "images": sorted(c.image_sources()), "image_size_hw": list(c.image_size_hw),
                    "image_layout": c.image_layout,
                    "give_extras": self.give_scenario is not None}
        if self.give_scenario is not None:
            metadata["give_scenario"] = dict(self.give_scenario)
        return metadata

    def reset(self) -> None:
        self.backend.reset()
        self._clock_start = time.monotonic()

    def infer(self, message: dict) -> dict:
        obs = policy_observation(message, self.config, self._clock_start)
        chunk = self.backend.act(obs)
        error = chunk.validation_error()
        if error:
            raise ValueError(f"backend '{self.name}' returned an invalid chunk: {error}")
        actions = actions_from_chunk(_due_from(chunk, obs.time), obs.robot_state, self.config,
                                     self.ik, self.config.serve_horizon)
        return {"actions": actions}


def _due_from(chunk: ActionChunk, t: float) -> ActionChunk:
    """The chunk from the waypoint in progress at ``t`` on (earlier rows are past)."""
    if chunk.is_empty:
        return chunk
    k = int(np.clip(np.floor((t - chunk.start_time) / chunk.step + 1e-9), 0, chunk.horizon - 1))
    return ActionChunk(chunk.start_time + k * chunk.step, chunk.step, chunk.tcp_positions[k:],
                       chunk.tcp_rotations[k:], chunk.gripper[k:])


class PolicyServer:
    """Serve ``make_policy()`` policies (objects with ``metadata``, ``reset()``, ``infer()``)."""

    def __init__(self, make_policy: Callable[[], object], host: str = "127.0.0.1",
                 port: int = 8000, api_key_env: str = ""):
        self._make_policy = make_policy
        self._api_key = os.environ.get(api_key_env) if api_key_env else None
        if api_key_env and not self._api_key:
            raise ValueError(f"--api-key-env: environment variable {api_key_env} is not set")
        self._server = serve(self._handle, host, port, compression=None, max_size=None,
                             process_request=self._process_request, logger=WEBSOCKET_LOG)
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return self._server.socket.getsockname()[1]

    def serve_forever(self) -> None:
        self._server.serve_forever()

    def start(self) -> "PolicyServer":
        """Serve on a background thread (tests, benchmarks); returns self."""
        self._thread = threading.Thread(target=self.serve_forever, daemon=True)
        self._thread.start()
        return self

    def shutdown(self) -> None:
        """Stop listening and close every connection."""
        self._server.shutdown()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def _process_request(self, connection, request):
        if request.path == "/healthz":
            return connection.respond(http.HTTPStatus.OK, "OK\n")
        if self._api_key is not None:
            sent = request.headers.get("Authorization", "")
            if not hmac.compare_digest(sent.encode(), f"Api-Key {self._api_key}".encode()):
                return connection.respond(http.HTTPStatus.UNAUTHORIZED, "missing or wrong API key\n")
        return None

    def _handle(self, connection) -> None:
        try:
            policy = self._make_policy()
            policy.reset()
            connection.send(codec.packb(policy.metadata))
        except ConnectionClosed:
            return
        except Exception:
            self._fail(connection, traceback.format_exc())
            return
        self._serve(connection, policy)

    def _serve(self, connection, policy) -> None:
        previous_total_ms = 0.0
        while True:
            try:
                message = connection.recv()
            except ConnectionClosed:
                return
            start = time.monotonic()
            try:
                if isinstance(message, str):
                    raise ValueError("observations must be binary msgpack frames, got text")
                reply = policy.infer(codec.unpackb(message))
                infer_ms = 1e3 * (time.monotonic() - start)
                reply["server_timing"] = {"infer_ms": infer_ms, "prev_total_ms": previous_total_ms}
                connection.send(codec.packb(reply))
            except ConnectionClosed:
                return
            except Exception:
                self._fail(connection, traceback.format_exc())
                return
            previous_total_ms = 1e3 * (time.monotonic() - start)

    @staticmethod
    def _fail(connection, text: str) -> None:
        LOG.error("policy request failed: %s", text.strip().splitlines()[-1])
        try:
            connection.send(text)
            connection.close()
        except ConnectionClosed:
            pass


class NotServable(ValueError):
    """A backend that cannot be served (unknown, or reads privileged inputs)."""


def backend_policy_factory(name: str, scenario) -> Callable[[], BackendPolicy]:
    """``make_policy`` for PolicyServer: a fresh ``name`` backend per connection.

    The backend is built as the PolicySystem builds it, from the station plant of
    ``scenario`` and ``scenario.policy`` (whose ``openpi`` section sets the action
    space and image keys the server speaks).  One is built and dropped here, so
    that the imports and caches of a first build (seconds for ``grounded``) are
    paid before the server listens, not inside a client's connect timeout.
    """
    from give_drake.policy.config import GIVE_EXTRAS_READERS, POLICY_BACKENDS, PRIVILEGED_BACKENDS
    from give_drake.policy.factory import make_backend
    from give_drake.policy.openpi.give_extras import shared_scenario
    from give_drake.station.builder import MakeGiveStation, station_plant
    from planning.ik import IkSolver
    from planning.robot_model import ArmModel

    if name not in POLICY_BACKENDS:
        raise NotServable(f"--policy: unknown backend '{name}' "
                          f"(known: {', '.join(sorted(POLICY_BACKENDS))})")
    if name in PRIVILEGED_BACKENDS:
        raise NotServable(f"--policy: backend '{name}' reads privileged simulator inputs "
                          "(object poses, the human's phase) and cannot be served")
    error = scenario.policy.openpi.validation_error()
    if error:
        raise NotServable(f"policy.openpi.{error}")
    scenario.policy.backend = name
    plant = station_plant(MakeGiveStation(scenario))
    give_scenario = shared_scenario(scenario, scenario.policy.step) \
        if name in GIVE_EXTRAS_READERS else None

    def make_policy() -> BackendPolicy:
        backend = make_backend(plant, scenario, scenario.policy)
        return BackendPolicy(name, backend, scenario.policy, IkSolver(ArmModel("right")),
                             give_scenario)

    make_policy()          # warm-up before listening: the first build imports and caches (s)
    return make_policy
