"""The ``openpi`` PolicySystem backend: a policy served over openpi's websocket protocol.

Schedule: the PolicySystem asks for a chunk every ``replan_period``; the backend
sends a new observation when the robot has executed ``steps_per_chunk`` steps of
the last reply (at the first policy tick at or after
``t_request + steps_per_chunk * step``) and otherwise hands the smoother the
chunk it already has (the same object: the smoother keeps following it).  The reply
goes through the smoother and the safety filter like any other chunk.

GIVE extras (``config.give_extras``, give_extras.py): sent when the server's
metadata asks for them (``auto``) or always; a server that asks also announces
the scenario fields its backend depends on (``give_scenario``), and a server
whose fields differ from this station's scenario is refused with a one-line
reason naming the field (serve it with the same ``--scenario`` file).

Every failure -- server unreachable, an error string, a lost connection that
does not come back, a reply slower than ``reply_timeout_s``, malformed actions
-- raises with a one-line reason; the PolicySystem then holds the robot and
raises ``policy_error``, and the episode record carries the reason.
"""

from __future__ import annotations

import weakref

from give_drake.policy.openpi import give_extras
from give_drake.policy.openpi.config import OpenpiConfig
from give_drake.policy.openpi.connection import PolicyConnection, PolicyServerError
from give_drake.policy.openpi.convention import (MalformedActions, chunk_from_actions,
                                                 openpi_observation)
from give_drake.policy.config import PolicyConfig
from planning.action_chunk import ActionChunk
from planning.robot_model import ArmModel

TIME_EPSILON = 1e-6


class OpenpiBackend:
    def __init__(self, policy: PolicyConfig, config: OpenpiConfig, arm: ArmModel | None = None,
                 scenario_fields: dict | None = None):
        """``scenario_fields``: this station's ``give_extras.shared_scenario`` (None: no check)."""
        error = config.validation_error()
        if error:
            raise ValueError(f"policy.openpi.{error}")
        self.policy = policy
        self.config = config
        self.arm = arm or ArmModel("right")
        self.scenario_fields = scenario_fields
        self.connection = PolicyConnection(config)
        weakref.finalize(self, self.connection.close)
        self._chunk: ActionChunk | None = None
        self._next_request = 0.0

    @property
    def metadata(self) -> dict | None:
        return self.connection.metadata

    def reset(self) -> None:
        """A new episode: the next tick requests a fresh chunk (the connection is kept)."""
        self._chunk = None
        self._next_request = 0.0

    def act(self, obs) -> ActionChunk:
        if self._chunk is not None and obs.time < self._next_request - TIME_EPSILON:
            return self._chunk
        reply = self.connection.infer(openpi_observation(obs, self.config, self._send_extras()))
        self._check_scenario()              # the server may have changed on a reconnect
        try:
            chunk = chunk_from_actions(reply, obs, self.config, self.arm, self.policy.step)
        except MalformedActions as e:
            raise PolicyServerError(f"policy server sent malformed actions: {e}") from None
        self._chunk = chunk
        self._next_request = obs.time + self.config.steps_per_chunk * self.policy.step
        return chunk

    def _send_extras(self) -> bool:
        """Whether this request carries the GIVE extras (``auto``: connects to read the metadata)."""
        if self.config.give_extras == "auto" and not self.connection.connected:
            self.connection.connect_with_retries()
            self._check_scenario()
        return give_extras.wants_extras(self.config.give_extras, self.connection.metadata)

    def _check_scenario(self) -> None:
        theirs = (self.connection.metadata or {}).get("give_scenario")
        if self.scenario_fields is None or not isinstance(theirs, dict):
            return
        mismatch = give_extras.scenario_mismatch(self.scenario_fields, theirs)
        if mismatch:
            self.connection.close()
            raise PolicyServerError(f"policy server at {self.connection.uri} was started with "
                                    f"another scenario: {mismatch} (serve_policy --scenario "
                                    "must be this station's scenario file)")

    def close(self) -> None:
        self.connection.close()


def make_openpi(plant, scenario, config: PolicyConfig) -> OpenpiBackend:
    return OpenpiBackend(config, config.openpi,
                         scenario_fields=give_extras.shared_scenario(scenario, config.step))
