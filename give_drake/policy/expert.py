"""The expert policy backend: a privileged scripted demonstrator.

It knows the target and the human's true phase (the paper's teleoperator saw
the gesture); everything else is the real pipeline -- its plans are sampled
into action chunks of TCP poses and gripper widths, exactly the format learned
policies emit, and go through the chunk smoother and the safety filter.

Stages (``ExpertStage``):

  WAIT      until the human has pointed for ``decision_delay`` s, then
            ``start_delay`` s more (0 by default; whatever the hand does
            meanwhile: a slow demonstrator's late start)
  GRASP     free move to the pre-grasp pose above the target, straight
            descent, close, lift, rise to the staging pose (the transit
            height over the expected palm, turned for the release; one
            Timeline, TOPP-RA timed)
  HOLD      keep the fruit there until the human's palm has been open for
            ``reaction_delay`` s
  DELIVER   free move to above the palm (gripper pitched forward-down),
            descend into the release zone, open, retreat
  DONE      hold

Plans come from ``motion_planner.MotionPlanner``.  Free moves are straight lines in joint space (the carry may pass one via
point: up, then in over the palm) when the swept collision spheres keep
``clearance_margin`` beyond the safety filter's own margins from the chest,
head, table and the other fruits (and, when delivering, above the filter's
above-palm crater); otherwise the Cartesian detour (out in front, across at a
safe height, down) is used.  TCP speeds are capped in the TOPP-RA timing:
``free_tcp_speed`` in free space, ``grasp_tcp_speed`` at the fruit, and near
the open hand ``ssm_fraction`` of what the filter's speed-and-separation
monitoring allows at the fruit's distance from the hand (``palm_tcp_speed``
inside the release funnel) -- so the filter rarely has to slow the arm and the
arm keeps to the planned path.  When it does slow it, the plan's clock and
rate follow the arm (``MotionPlanner.advance_clock``).

Grasp poses are top-down with the fingers closing along world y (every fruit
lies along x); the TCP never goes lower than ``pad_clearance`` above what the
finger pads need to clear the table.
"""

from __future__ import annotations

from enum import IntEnum

from give_drake.policy.config import ExpertConfig, PolicyConfig
from give_drake.policy.execution_noise import ExecutionNoise
from give_drake.policy.motion_planner import (FRUIT_HALF_SIZES, GRASP_ROTATION,  # noqa: F401
                                              HANDOVER_ROTATION, MotionPlanner)
from give_drake.station.human_actor import HumanPhase
from planning.action_chunk import ActionChunk


class ExpertStage(IntEnum):
    WAIT = 0
    GRASP = 1
    HOLD = 2
    DELIVER = 3
    DONE = 4


class ExpertBackend(MotionPlanner):
    """The privileged demonstrator's decisions; its plans are ``MotionPlanner``'s."""

    def __init__(self, scenario, policy: PolicyConfig, config: ExpertConfig | None = None):
        super().__init__(scenario, policy, config)
        self.noise = ExecutionNoise(self.config.execution_noise, int(scenario.random_seed))

    def reset(self) -> None:
        super().reset()
        self.stage = ExpertStage.WAIT
        self._stage_since = 0.0
        self.intended_chunk: ActionChunk | None = None   # what the dataset records (execution_noise.py)
        self._pointing_since: float | None = None
        self._decided_at: float | None = None
        self._palm_since: float | None = None

    # --- decisions -------------------------------------------------------------
    def act(self, obs) -> ActionChunk:
        phase = HumanPhase(int(obs.human_phase or 0))
        stage_before = self.stage
        self.advance_clock(obs)
        if self.stage == ExpertStage.WAIT and self._decided(phase, obs.time):
            self.start_plan(self.plan_grasp(obs), obs.time)
            self.stage = ExpertStage.GRASP
        elif self.stage == ExpertStage.GRASP and self.plan_finished:
            self.stage = ExpertStage.HOLD
        if self.stage == ExpertStage.HOLD and self._stable(
                phase in (HumanPhase.PALM_OPEN, HumanPhase.DONE) and obs.palm is not None
                and obs.palm.is_open, obs.time, "_palm_since", self.config.reaction_delay):
            self.start_plan(self.plan_delivery(obs), obs.time)
            self.stage = ExpertStage.DELIVER
        elif self.stage == ExpertStage.DELIVER and self.plan_finished:
            self.stage = ExpertStage.DONE
        return self.executed(self.chunk(obs.time), stage_before, obs.time)

    def measured_tcp(self, obs):
        """The measured TCP less the execution noise of the stage that was executing."""
        actual = super().measured_tcp(obs)
        if not self.noise.applies_to(self.stage.name):
            return actual
        return actual - self.noise.offsets([obs.time], self._stage_since)[0]

    def executed(self, chunk: ActionChunk, stage_before: "ExpertStage", t: float) -> ActionChunk:
        """The chunk to execute: ``chunk`` itself (kept as ``intended_chunk``), with
        the execution noise added in its stages."""
        if self.stage != stage_before:
            self._stage_since = t
        self.intended_chunk = chunk
        if not self.noise.applies_to(self.stage.name):
            return chunk
        return self.noise.perturb(chunk, self._stage_since)

    def _decided(self, phase: HumanPhase, t: float) -> bool:
        """The grasp may start: pointing was stable for ``decision_delay`` s at some
        time d (latched) and ``t >= d + start_delay``."""
        if self._decided_at is None and self._stable(phase == HumanPhase.POINTING, t,
                                                     "_pointing_since", self.config.decision_delay):
            self._decided_at = t
        return self._decided_at is not None and t - self._decided_at >= self.config.start_delay

    def _stable(self, condition: bool, t: float, attr: str, delay: float) -> bool:
        if not condition:
            setattr(self, attr, None)
            return False
        if getattr(self, attr) is None:
            setattr(self, attr, t)
        return t - getattr(self, attr) >= delay


def make_expert(plant, scenario, config: PolicyConfig) -> ExpertBackend:
    return ExpertBackend(scenario, config, getattr(scenario, "expert", None))
