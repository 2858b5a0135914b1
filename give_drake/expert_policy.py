"""The expert policy backend: a privileged scripted demonstrator.

It knows the target and the human's true phase (the paper's teleoperator saw
the gesture); everything else is the real pipeline -- its plans are sampled
into action chunks of TCP poses and gripper widths, exactly the format learned
policies emit, and go through the chunk smoother and the safety filter.

Stages (``ExpertStage``):

  WAIT      until the human has pointed for ``decision_delay`` s
  GRASP     lifted path to the pre-grasp pose above the target, straight
            descent, close, lift (one Timeline, TOPP-RA timed)
  HOLD      keep the fruit up until the human's palm has been open for
            ``reaction_delay`` s
  DELIVER   lifted path to above the palm (gripper pitched forward-down),
            descend into the release zone, open, retreat
  DONE      hold

Grasp poses are top-down with the fingers closing along world y (every fruit
lies along x); the TCP never goes lower than ``pad_clearance`` above what the
finger pads need to clear the table.
"""

from __future__ import annotations

import dataclasses as dc
from enum import IntEnum

import numpy as np
import pinocchio as pin

from give_drake.human_actor import HumanPhase
from give_drake.policy_system import PolicyConfig, register_backend
from planning.action_chunk import GRIPPER_MAX_WIDTH, ActionChunk
from planning.expert_plans import Timeline, cartesian_path, ik_path, lifted_path
from planning.ik import IkConfig, IkSolver
from planning.robot_model import ArmLimits, ArmModel

GRASP_ROTATION = pin.utils.rotate("y", np.pi / 2)       # gripper +x down, fingers along y
HANDOVER_ROTATION = pin.utils.rotate("y", np.pi / 3)    # pitched 60 deg, forward-down
PAD_BELOW_TCP = 0.02                                    # finger pads reach 2 cm past the TCP


@dc.dataclass
class ExpertConfig:
    decision_delay: float = 1.0        # s of stable pointing before moving (SIP's 1.0 s)
    reaction_delay: float = 0.3        # s after the palm opens
    velocity_scale: float = 0.8        # of the arm's velocity limits
    acceleration_scale: float = 0.5
    pregrasp_height: float = 0.12      # above the grasp point (m)
    lift_height: float = 0.15
    pad_clearance: float = 0.006       # finger pads above the table (m)
    close_duration: float = 0.8
    release_height: float = 0.075      # TCP above the palm centre when releasing
    transit_height: float = 0.14       # over the palm before descending
    open_duration: float = 0.4
    release_hold: float = 1.0
    retreat: list[float] = dc.field(default_factory=lambda: [-0.12, 0.0, 0.10])
    tracking_tolerance: float = 0.05   # m: beyond this lag the plan's clock waits for the arm


class ExpertStage(IntEnum):
    WAIT = 0
    GRASP = 1
    HOLD = 2
    DELIVER = 3
    DONE = 4


class ExpertBackend:
    def __init__(self, scenario, policy: PolicyConfig, config: ExpertConfig | None = None):
        self.config = config or ExpertConfig()
        self.policy = policy
        self.target = scenario.target
        self.table_height = scenario.table.height
        self.arm = ArmModel("right")
        self.ik = IkSolver(self.arm, IkConfig(restarts=4, seed=scenario.random_seed))
        lim = self.arm.limits
        self.limits = ArmLimits(lim.q_min, lim.q_max, lim.v_max * self.config.velocity_scale,
                                lim.a_max * self.config.acceleration_scale, lim.j_max)
        self.reset()

    def reset(self) -> None:
        self.stage = ExpertStage.WAIT
        self.timeline: Timeline | None = None
        self._clock = 0.0                  # time along the current timeline
        self._last_time: float | None = None
        self._pointing_since: float | None = None
        self._palm_since: float | None = None

    # --- decisions -------------------------------------------------------------
    def act(self, obs) -> ActionChunk:
        phase = HumanPhase(int(obs.human_phase or 0))
        self._advance_clock(obs)
        if self.stage == ExpertStage.WAIT and self._stable(phase == HumanPhase.POINTING,
                                                            obs.time, "_pointing_since",
                                                            self.config.decision_delay):
            self._start(self._plan_grasp(obs), obs.time)
            self.stage = ExpertStage.GRASP
        elif self.stage == ExpertStage.GRASP and self._clock >= self.timeline.end_time:
            self.stage = ExpertStage.HOLD
        if self.stage == ExpertStage.HOLD and self._stable(
                phase in (HumanPhase.PALM_OPEN, HumanPhase.DONE) and obs.palm is not None
                and obs.palm.is_open, obs.time, "_palm_since", self.config.reaction_delay):
            self._start(self._plan_delivery(obs), obs.time)
            self.stage = ExpertStage.DELIVER
        elif self.stage == ExpertStage.DELIVER and self._clock >= self.timeline.end_time:
            self.stage = ExpertStage.DONE
        if self.timeline is None:
            return ActionChunk.empty(obs.time)
        return self._sample(self.timeline, self._clock, obs.time)

    def _start(self, timeline: Timeline, t: float) -> None:
        self.timeline = timeline
        self._clock = t

    def _advance_clock(self, obs) -> None:
        """Advance the plan's clock with time, but never far ahead of the arm.

        While the measured TCP is within ``tracking_tolerance`` of where the plan
        will be after this step, the clock runs with simulated time.  When the
        safety filter has slowed the arm (a person close by) the clock moves
        only to the latest plan time in the step whose TCP is (within 5 mm)
        closest to the measured TCP -- so the plan never runs ahead, and in
        particular the gripper opens only once the fruit is where the plan
        releases it.
        """
        dt = 0.0 if self._last_time is None else obs.time - self._last_time
        self._last_time = obs.time
        if self.timeline is None or dt <= 0:
            return
        actual = self.arm.tcp_pose(obs.arm_q).translation
        candidates = self._clock + np.linspace(0.0, dt, 11)
        errors = np.array([np.linalg.norm(
            self.arm.tcp_pose(self.timeline.q_at(t)).translation - actual) for t in candidates])
        if errors[-1] <= self.config.tracking_tolerance:
            self._clock = float(candidates[-1])
        else:
            self._clock = float(candidates[errors <= errors.min() + 0.005][-1])

    def _stable(self, condition: bool, t: float, attr: str, delay: float) -> bool:
        if not condition:
            setattr(self, attr, None)
            return False
        if getattr(self, attr) is None:
            setattr(self, attr, t)
        return t - getattr(self, attr) >= delay

    # --- plans -----------------------------------------------------------------
    def _plan_grasp(self, obs) -> Timeline:
        c = self.config
        centre = np.array(obs.object_poses[self.target].translation())
        z = max(centre[2], self.table_height + PAD_BELOW_TCP + c.pad_clearance)
        grasp = np.array([centre[0], centre[1], z])
        pre = grasp + [0, 0, c.pregrasp_height]
        q0 = obs.arm_q
        p0 = self.arm.tcp_pose(q0)
        timeline = Timeline(obs.time, q0, GRIPPER_MAX_WIDTH)
        # Out in front first, then across: going straight across from the home
        # pose sweeps the gripper past the chest (the safety filter's self
        # clearance would stop it there).
        forward = np.array([max(pre[0], p0.translation[0]), p0.translation[1], p0.translation[2]])
        approach = (cartesian_path(p0.translation, p0.rotation, forward, GRASP_ROTATION)
                    + lifted_path(forward, GRASP_ROTATION, pre, GRASP_ROTATION, pre[2]))
        timeline.add_motion(ik_path(self.ik, approach, q0), self.limits, "approach")
        descend = lifted_path(pre, GRASP_ROTATION, grasp, GRASP_ROTATION, pre[2])
        timeline.add_motion(ik_path(self.ik, descend, timeline.final_q), self.limits, "descend")
        timeline.add_hold(c.close_duration, "close", gripper_to=0.0)
        lift = lifted_path(grasp, GRASP_ROTATION, grasp + [0, 0, c.lift_height], GRASP_ROTATION,
                           grasp[2])
        timeline.add_motion(ik_path(self.ik, lift, timeline.final_q), self.limits, "lift")
        return timeline

    def _plan_delivery(self, obs) -> Timeline:
        c = self.config
        start_q = self.timeline.final_q
        start = self.arm.tcp_pose(start_q)
        palm = np.asarray(obs.palm.center_W, float)
        release = palm + [0, 0, c.release_height]
        above = palm + [0, 0, c.transit_height]
        timeline = Timeline(obs.time, start_q, 0.0)
        # Up (turning the gripper to the release pitch on the way), across at
        # the transit height, then down: the fruit comes from above the palm and
        # the arm stays clear of the fingers, which point toward the robot.
        carry = lifted_path(start.translation, start.rotation, above, HANDOVER_ROTATION,
                            above[2], turn_while_rising=True)
        timeline.add_motion(ik_path(self.ik, carry, start_q), self.limits, "carry")
        lower = lifted_path(above, HANDOVER_ROTATION, release, HANDOVER_ROTATION, above[2])
        timeline.add_motion(ik_path(self.ik, lower, timeline.final_q), self.limits, "lower")
        timeline.add_hold(c.open_duration, "release", gripper_to=GRIPPER_MAX_WIDTH)
        timeline.add_hold(c.release_hold, "let_go")
        back = release + np.asarray(c.retreat)
        retreat = lifted_path(release, HANDOVER_ROTATION, back, HANDOVER_ROTATION, back[2])
        timeline.add_motion(ik_path(self.ik, retreat, timeline.final_q), self.limits, "retreat")
        return timeline

    def _sample(self, timeline: Timeline, clock: float, t: float) -> ActionChunk:
        times = clock + self.policy.step * np.arange(self.policy.horizon)
        poses = [self.arm.tcp_pose(timeline.q_at(tk)) for tk in times]
        return ActionChunk(start_time=t, step=self.policy.step,
                           tcp_positions=np.array([p.translation for p in poses]),
                           tcp_rotations=np.array([p.rotation for p in poses]),
                           gripper=np.clip([timeline.gripper_at(tk) for tk in times],
                                           0.0, GRIPPER_MAX_WIDTH))


@register_backend("expert")
def make_expert(plant, scenario, config: PolicyConfig) -> ExpertBackend:
    return ExpertBackend(scenario, config, getattr(scenario, "expert", None))
