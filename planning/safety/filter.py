"""The safety filter: one QP per control step between the smoother and the arm.

Each step (period dt) it chooses the joint velocity v for the next step,

    minimise  (v - v_ref)^T W (v - v_ref) + eps ||v - v_prev||^2 + w_s sigma^2 + c_s sigma
    v_ref  =  v_cmd + a_cmd dt / 2 + clip(Kp (q_cmd - q), +-correction_max)

subject to the rows of every enabled constraint (``planning.safety.constraints``),
and integrates its OWN command state q+ = q + v dt (integrating from the
measured state would let the PD tracking lag accumulate); it re-syncs to the
measured state when that is more than ``resync_tolerance`` away.  The
regulariser pulls towards the previous velocity, so it adds no bias in steady
motion.

Relaxed rows asking less: a barrier row asking for more than one step can
reach asks for RELAX_FRACTION of its own reachable change; rows that pull
different joints can each get that alone but not together.  So if the QP is
infeasible or unsolved while some row was relaxed, it is solved once more with
the relaxed rows asking for RETRY_RELAX_FRACTION instead (diagnostics.fallback =
"relaxed rows ask less"), every barrier still hard and recovering.  Without it
the arm could stay parked inside a clearance in the next fallback, which only
asks "do not get worse" (found on a new CPU: 9.7 mm from the chest, 15 mm inside).

Fallback: if the QP is still infeasible or unsolved, it is solved once more with
violated barriers asking only "do not get worse" (no recovery) and the
speed-separation slack freed (diagnostics.fallback says so).

Least shortfall (``least_shortfall``): if the fallback QP fails too (several barriers, each
reachable alone, cannot be met together within the joint box), it is solved
once more with every human-clearance row r (the sphere rows and the shoulder
and upper arm's box rows, ``human_link_clearance``) softened by its OWN slack s_r >= 0,

    g_r^T v + s_r >= lo_r   (every human row r),   joint box and other rows hard,
    minimise  (v - v_prev)^T (W + eps I) (v - v_prev) + sum_r (w_s s_r^2 + SHORTFALL_WEIGHT s_r)

(x = [v, sigma, s_1 .. s_R], its own QP object), which is feasible whenever the
box and the hard rows are (each s_r large enough) and, the linear weight
being large (an exact penalty), meets every human row whenever that is
possible and otherwise falls short of as few rows, by as little in sum
(L1), as the box allows, a row of a contact that is there now (inside d_min
without anticipating the hand's motion) weighing PRESENT_CONTACT_PRIORITY
times a row of one that may come: the arm backs away from the person as well as it
can instead of braking blindly (diagnostics.fallback = "least shortfall";
diagnostics.slack = the largest s_r).  One slack shared by every row was
used before: there a deep row (the anticipated hand, 7-34 cm inside its
clearance) set sigma, and every shallow row, the real contact among them,
could then close by as much (``per_row_shortfall`` false keeps it, for
comparison).  The reference is the previous velocity: no progress towards
the policy's goal (rest as the reference was tried: in the closed-loop bench
it let the arm close more contacts, 103 against 59 steps in one case).

Its last pass: where the hard rows themselves cannot be met within the box (a
push has folded the arm into itself or pinned it against the body), the same
QP is solved with the table, self, own-arm, arm-body and pinch rows softened by
the same sigma too (LAST_PASS_SOFTENED; diagnostics.fallback = "least shortfall, every
barrier").  It is feasible whenever the joint box is, so the arm makes the
largest shortfall of any barrier as small as the box allows instead of
braking blind.  There the human rows weigh no more than the others, which is
why it comes only after the human-first pass.  It has its own QP object (more
slack entries in its pattern, and LAST_PASS_ITERATIONS times the iteration
budget), so the first passes keep their problem.

Yielding to a push (``yield_to_push``): when the human pushes the arm, the
plant leaves the command state and the PD would drive it back into the
person.  So when the measured q is more than ``yield_tolerance`` from the
command state q_c, the command state is inside the human clearance
(min_ij d_ij(q_c) < d_min, distances to the human spheres without
anticipation) and the measured state is farther from the human
(min d(q) > min d(q_c)), the filter re-syncs to the measured state (q, v):
the arm gives way to the push instead of springing back (diagnostics.yielded).
Every re-sync caps the adopted velocity at v_max and at what can still stop
before the position limits (``adopted_velocity``): a push can drive a joint
faster than the filter would ever command it.

Safe stop: if an input is NaN/inf (or the human is unknown and
``stop_when_human_unknown``), or the least-shortfall QP's last pass fails too, every joint
decelerates at a_max towards zero velocity, v+ = v - clip(v, +-a_max dt), and
then holds; the gripper keeps its last command; the reason is reported.  This
respects the position limits because the braking-distance bound held before.

The gripper command passes the interlock (``constraints/gripper_interlock.py``):
a held object is released only over the palm (diagnostics.gripper_blocked
otherwise), and the gripper does not close while part of the person is
between its pads (``jaws.py``; diagnostics.gripper_close_blocked).

Assembly: the QP has a fixed number of rows and a fixed sparsity pattern
(``SafetyQp``); every constraint writes its rows in place into one
preallocated column-major buffer, so only values change between steps.

Pruning (``prune_rows``): a row lo_r <= g_r^T v (+ s_r sigma) <= hi_r cannot
bind this step when the joint-velocity box B = [b_lo, b_hi] (the identity
rows, always in the QP) already implies it,

    min_{v in B} g^T v = g^T m - |g|^T h >= lo_r   and   max_{v in B} g^T v = g^T m + |g|^T h <= hi_r

(m, h the box's centre and half width; for the slack, s_r >= 0 on a lower
and s_r <= 0 on an upper bound, as sigma >= 0).  Such a row is redundant, so
removing it leaves the QP's solution unchanged; it is made free (A row 0,
+-inf), which OSQP skips, and the pattern stays as it is.  Far-away spheres'
clearance rows are the usual case: their barrier allows more than the arm can
reach in one step.

The step is a function of (memory, inputs) -> (output, memory): ``FilterMemory``
is everything carried between steps, so the Drake system can keep it in its
state.  The OSQP warm start is a cache inside the filter; ``reset`` (and the
Drake system's initialisation) restarts it, so episodes do not depend on each
other.
"""

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from planning.config import GRIPPER_MAX_WIDTH
from planning.robot_model import ArmModel
from planning.safety.constraints.above_palm import AbovePalm, AbovePalmConfig
from planning.safety.constraints.base import NV, NX, SLACK, StepContext, StepState
from planning.safety.constraints.gripper_interlock import (GripperInterlock, GripperInterlockConfig,
                                                          in_release_zone, is_holding)
from planning.safety.constraints.human_clearance import (HumanClearance, HumanClearanceConfig,
                                                        exempt_spheres)
from planning.safety.constraints.joint_acceleration_limit import (JointAccelerationLimit,
                                                                 JointAccelerationLimitConfig)
from planning.safety.constraints.joint_position_limit import (JointPositionLimit, JointPositionLimitConfig,
                                                             braking_speeds)
from planning.safety.constraints.joint_velocity_limit import JointVelocityLimit, JointVelocityLimitConfig
from planning.safety.constraints.human_link_clearance import HumanLinkClearance
from planning.safety.constraints.own_arm_clearance import OwnArmClearance
from planning.safety.constraints.arm_body_clearance import ArmBodyClearance
from planning.safety.constraints.pinch_guard import PinchGuard
from planning.safety.constraints.self_clearance import SelfClearance, SelfClearanceConfig
from planning.safety.constraints.speed_separation import SpeedSeparation, SpeedSeparationConfig
from planning.safety.constraints.table_clearance import TableClearance, TableClearanceConfig
from planning.safety.inputs import HumanPoints, PalmState
from planning.safety.jaws import Jaws
from planning.safety.palm_funnel import PalmFunnelConfig, ReleaseFunnel
from planning.safety.qp import OsqpConfig, SafetyQp
from planning.safety.spheres import ARM_SPHERES, RobotSpheres
from planning.safety.barrier import RELAX_FRACTION, validate_barrier_config
from planning.safety.config import SafetyFilterConfig


PRUNE_MARGIN = 1.0e-6      # m/s (rad/s): a pruned row holds with at least this much to spare on the box
RETRY_RELAX_FRACTION = 0.2  # of its reachable change a relaxed row asks for when the first QP fails
SHORTFALL_WEIGHT = 1.0e3   # 1 / (m/s): linear cost of a barrier slack in the last-resort QP
# Its multiple on the per-row slack of a human row whose pair is inside d_min now, not
# only once the hand's motion is anticipated (HumanClearance.present): an L1 sum alone
# lets the many rows of a far, fast hand outvote the two rows of a hand already touching.
PRESENT_CONTACT_PRIORITY = 10.0
SOFTENED_CONSTRAINTS = ("human_clearance", "human_link_clearance")   # the rows the least-shortfall QP softens
# The rows its last pass softens as well before a safe stop (module docstring).
LAST_PASS_SOFTENED = SOFTENED_CONSTRAINTS + ("self_clearance", "own_arm_clearance", "arm_body_clearance",
                                             "table_clearance", "pinch_guard")
# Its OSQP iteration budget, in multiples of the first passes' ``max_iter``: it is
# the answer before a blind brake, and it runs only where the others failed (in
# benign episodes: a carried fruit meeting a palm raised fast towards it).  Where
# it converges within the first budget its answer is the same.
LAST_PASS_ITERATIONS = 4


@dataclass
class FilterInputs:
    arm_command: np.ndarray                  # (18,) q, v, a from the smoother
    arm_state: np.ndarray                    # (12,) measured q, v
    gripper_command: float = 0.0             # desired width, m
    gripper_state: float = 0.0               # measured width, m
    human: HumanPoints = field(default_factory=HumanPoints)
    palm: PalmState = field(default_factory=PalmState)
    delivering: float = 0.0                  # 1.0 while carrying the object to the palm


@dataclass
class FilterMemory:
    q: np.ndarray = field(default_factory=lambda: np.zeros(NV))
    v: np.ndarray = field(default_factory=lambda: np.zeros(NV))
    gripper: float = 0.0
    initialized: bool = False
    human_points: np.ndarray | None = None
    human_time: float = 0.0
    human_velocities: np.ndarray | None = None


@dataclass
class SafetyDiagnostics:
    active: tuple = ()                 # names of constraints with an active row
    relaxed: tuple = ()                # barriers relaxed to the reachable set
    slack: float = 0.0                 # m/s the TCP may exceed the speed-separation limit
    solve_time: float = 0.0            # s, OSQP solve
    qp_time: float = 0.0               # s, OSQP update + solve through Python
    step_time: float = 0.0             # s, the whole step
    iterations: int = 0
    status: str = ""
    safe_stop_reason: str = ""         # "" when the QP's answer was used
    fallback: str = ""                 # set when the fallback QP was used
    resynced: bool = False
    yielded: bool = False              # re-synced because the human pushed the arm clear
    holding: bool = False
    exempt: bool = False               # gripper/fruit exempt (release funnel)
    gripper_blocked: bool = False      # a release held back (not over the palm)
    gripper_close_blocked: bool = False  # a closing held back (part of the person between the pads)
    separation: float = float("inf")   # m, robot-human
    speed_limit: float = float("inf")  # m/s, TCP
    above_palm_branch: str = ""


@dataclass
class SafetyOutput:
    v: np.ndarray
    q_next: np.ndarray
    gripper: float
    diagnostics: SafetyDiagnostics


def _close(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.isclose(a, b, rtol=0, atol=1e-9), without its cost when all is finite."""
    if np.isfinite(a).all() and np.isfinite(b).all():
        return np.abs(a - b) <= 1e-9
    return np.isclose(a, b, rtol=0, atol=1e-9)   # infinite bounds: equal infinities are close


class SafetyFilter:
    def __init__(self, arm: ArmModel, config: SafetyFilterConfig | None = None, spheres=ARM_SPHERES):
        self.arm = arm
        self.config = cfg = config or SafetyFilterConfig()
        self._validate_config()
        self.spheres = RobotSpheres(arm, spheres, fruit_radius=cfg.fruit_radius)
        groups = self.spheres.groups
        self.box_constraints = [c for c, on in (
            (JointPositionLimit(cfg.joint_position), cfg.joint_position.enabled),
            (JointVelocityLimit(cfg.joint_velocity), cfg.joint_velocity.enabled),
            (JointAccelerationLimit(cfg.joint_acceleration), cfg.joint_acceleration.enabled)) if on]
        optional = (
            (lambda: HumanClearance(len(self.spheres), cfg.human_clearance), cfg.human_clearance.enabled),
            (lambda: HumanLinkClearance(arm, cfg.human_link_clearance, cfg.human_clearance),
             cfg.human_clearance.enabled and cfg.human_link_clearance.enabled),
            (lambda: AbovePalm(cfg.above_palm), cfg.above_palm.enabled),
            (lambda: TableClearance(groups, cfg.table_clearance), cfg.table_clearance.enabled),
            (lambda: SelfClearance(arm, groups, cfg.self_clearance), cfg.self_clearance.enabled),
            (lambda: OwnArmClearance(arm, cfg.own_arm_clearance), cfg.own_arm_clearance.enabled),
            (lambda: ArmBodyClearance(arm, cfg.arm_body_clearance), cfg.arm_body_clearance.enabled),
            (lambda: PinchGuard(arm, cfg.pinch_guard), cfg.pinch_guard.enabled),
            (lambda: SpeedSeparation(cfg.speed_separation), cfg.speed_separation.enabled))
        self.row_constraints = [make() for make, on in optional if on]
        self.constraints = self.box_constraints + self.row_constraints
        self._speed_separation = next((c for c in self.constraints if isinstance(c, SpeedSeparation)), None)
        self._above_palm = next((c for c in self.constraints if isinstance(c, AbovePalm)), None)
        self._human = next((c for c in self.constraints if isinstance(c, HumanClearance)), None)
        self.interlock = GripperInterlock(cfg.gripper_interlock)
        self.jaws = Jaws(arm)
        self.num_box_rows = NV if self.box_constraints else 0
        self.row_slices = []
        row = self.num_box_rows
        for c in self.row_constraints:
            self.row_slices.append(slice(row, row + c.num_rows))
            row += c.num_rows
        self.num_rows = row + 1                                  # + sigma >= 0
        self.weights = np.asarray(cfg.weights, dtype=float)
        ss = cfg.speed_separation
        self.p_diagonal = 2.0 * np.concatenate([self.weights + cfg.regularization, [ss.slack_weight]])
        self.pattern = self._sparsity_pattern()
        self.qp = SafetyQp(self.p_diagonal, self.num_rows, cfg.osqp, self.pattern)
        # The last pass has its own QP (its pattern has more slack entries), so
        # the first passes' problem stays the same one.
        self.last_pass_qp = SafetyQp(self.p_diagonal, self.num_rows,
                                     replace(cfg.osqp, max_iter=cfg.osqp.max_iter * LAST_PASS_ITERATIONS),
                                     self._sparsity_pattern(LAST_PASS_SOFTENED))
        self._shortfall_qp = self._per_row_shortfall_qp() if cfg.per_row_shortfall else None
        self._A = np.zeros((self.num_rows, NX), order="F")       # column-major, as OSQP stores it
        self._lo, self._hi = np.empty(self.num_rows), np.empty(self.num_rows)
        self._A[:self.num_box_rows, :NV] = np.eye(NV)[:self.num_box_rows]
        self._A[-1, SLACK] = 1.0
        self.pruned = np.zeros(self.num_rows, dtype=bool)
        self._active_spheres = {True: self._read_only(np.ones(len(self.spheres), dtype=bool)),
                                False: self._read_only(groups != "fruit")}
        self.memory = FilterMemory()

    @staticmethod
    def _read_only(array: np.ndarray) -> np.ndarray:
        array.setflags(write=False)
        return array

    def _sparsity_pattern(self, softened=SOFTENED_CONSTRAINTS) -> np.ndarray:
        """Box rows: the identity; every constraint's ``column_pattern``; the slack row."""
        parts = [np.eye(NV, NX, dtype=bool)] if self.box_constraints else []
        for c in self.row_constraints:
            pattern = c.column_pattern()
            if c.name in softened:
                pattern[:, SLACK] = True            # softened only in the least-shortfall QP
            parts.append(pattern)
        parts.append(np.eye(1, NX, SLACK, dtype=bool))
        return np.vstack(parts)

    def _validate_config(self):
        cfg = self.config
        if cfg.dt <= 0 or len(cfg.weights) != NV or min(cfg.weights) <= 0:
            raise ValueError(f"SafetyFilterConfig: dt must be > 0 and weights 6 positive numbers, "
                             f"got dt={cfg.dt}, weights={cfg.weights}")
        if not cfg.human_velocity_time_constant >= 0:
            raise ValueError(f"SafetyFilterConfig: human_velocity_time_constant must be >= 0, "
                             f"got {cfg.human_velocity_time_constant}")
        for name in ("human_clearance", "above_palm", "table_clearance", "self_clearance",
                     "own_arm_clearance", "arm_body_clearance"):
            validate_barrier_config(getattr(cfg, name).barrier, cfg.dt, name)

    # ------------------------------------------------------------------ API
    def reset(self, q: np.ndarray, v: np.ndarray | None = None, gripper: float = 0.0) -> None:
        self.memory = FilterMemory(np.array(q, dtype=float), np.zeros(NV) if v is None else np.array(v, float),
                                   float(gripper), True)
        self.restart_solvers()

    def restart_solvers(self) -> None:
        """Forget every QP's warm start and adapted rho (``SafetyQp.restart``): a new
        episode then runs as it would in a fresh process."""
        for qp in (self.qp, self.last_pass_qp, self._shortfall_qp):
            if qp is not None:
                qp.restart()

    def step(self, inputs: FilterInputs) -> SafetyOutput:
        """Stateful convenience: ``compute`` with the filter's own memory."""
        output, self.memory = self.compute(self.memory, inputs)
        return output

    def compute(self, memory: FilterMemory, inputs: FilterInputs) -> tuple[SafetyOutput, FilterMemory]:
        start = time.perf_counter()
        arm_command, arm_state = self._shaped(inputs)
        human, palm = inputs.human.checked(), inputs.palm.checked()
        reason = self._bad_input_reason(arm_command, arm_state, inputs, human, palm)
        memory, resynced = self._synced(memory, arm_state, inputs.gripper_state)
        if reason:
            return self._safe_stop(memory, reason, resynced, start)
        memory, yielded = self._yielded(memory, arm_state, human, inputs.gripper_state)
        resynced = resynced or yielded
        memory = self._with_human_velocity(memory, human)
        output = self._solve_step(memory, arm_command, inputs, human, palm, resynced)
        if output is None:
            return self._safe_stop(memory, self._last_qp_reason, resynced, start)
        output.diagnostics.step_time = time.perf_counter() - start
        output.diagnostics.yielded = yielded
        new_memory = FilterMemory(output.q_next, output.v, output.gripper, memory.initialized,
                                  memory.human_points, memory.human_time, memory.human_velocities)
        return output, new_memory

    # -------------------------------------------------------------- helpers
    @staticmethod
    def _shaped(inputs: FilterInputs):
        arm_command = np.asarray(inputs.arm_command, dtype=float).reshape(-1)
        arm_state = np.asarray(inputs.arm_state, dtype=float).reshape(-1)
        if arm_command.shape != (3 * NV,) or arm_state.shape != (2 * NV,):
            raise ValueError(f"SafetyFilter: arm_command must have 18 entries (q, v, a) and arm_state 12 "
                             f"(q, v); got {arm_command.shape[0]} and {arm_state.shape[0]}")
        return arm_command, arm_state

    def _bad_input_reason(self, arm_command, arm_state, inputs, human, palm) -> str:
        if self._all_inputs_usable(arm_command, arm_state, inputs, human, palm):
            return ""
        return self._first_bad_input(arm_command, arm_state, inputs, human, palm)

    def _first_bad_input(self, arm_command, arm_state, inputs, human, palm) -> str:
        """The reason for a safe stop, checking the inputs one by one ("" if none)."""
        checks = (
            ("arm_state", np.all(np.isfinite(arm_state))),
            ("arm_command", np.all(np.isfinite(arm_command))),
            ("gripper_command", np.isfinite(inputs.gripper_command)),
            ("gripper_state", np.isfinite(inputs.gripper_state)),
            ("delivering", np.isfinite(inputs.delivering)),
            ("human_points", not human.valid or human.is_finite()),
            ("palm", not palm.valid or palm.is_finite()),
        )
        for name, ok in checks:
            if not ok:
                return f"non-finite {name}"
        if self.config.stop_when_human_unknown and not human.valid:
            return "human not perceived"
        return ""

    def _all_inputs_usable(self, arm_command, arm_state, inputs, human, palm) -> bool:
        """One check for the common case that ``_bad_input_reason`` finds nothing."""
        numbers = [arm_state, arm_command, (inputs.gripper_command, inputs.gripper_state, inputs.delivering)]
        if human.valid:
            numbers += [human.points.reshape(-1), human.radii, (human.time,)]
            if human.velocities is not None:
                numbers.append(human.velocities.reshape(-1))
        if palm.valid:
            numbers += [palm.centre, palm.normal]
        try:
            finite = bool(np.isfinite(np.concatenate(numbers)).all())
        except (TypeError, ValueError):
            return False                         # odd shapes or types: the detailed checks decide
        return (finite and (not human.valid or bool((human.radii >= 0).all()))
                and (not palm.valid or math.sqrt(float(palm.normal @ palm.normal)) > 1e-6)   # as PalmState.is_finite
                and not (self.config.stop_when_human_unknown and not human.valid))

    def _synced(self, memory: FilterMemory, arm_state: np.ndarray, gripper_state: float):
        """Initialise from, or re-sync to, the measured state when it is usable."""
        if not np.all(np.isfinite(arm_state)):
            if not memory.initialized:
                raise ValueError("SafetyFilter: cannot initialise, the first arm_state is not finite")
            return memory, False
        q_meas, v_meas = arm_state[:NV], arm_state[NV:]
        if not memory.initialized:
            width = float(gripper_state) if np.isfinite(gripper_state) else 0.0
            return replace(memory, q=q_meas.copy(), v=v_meas.copy(), gripper=width, initialized=True), False
        if np.abs(q_meas - memory.q).max() > self.config.resync_tolerance:
            return replace(memory, q=q_meas.copy(), v=self.adopted_velocity(q_meas, v_meas)), True
        return memory, False

    def adopted_velocity(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The measured velocity v at q as the command state's, capped where a
        push drove a joint faster than the filter ever commands: each joint to
        v_max and, with the position limits on, to the braking speed of its room,

            -min(v_max, s_brake(q - q_min))  <=  v  <=  min(v_max, s_brake(q_max - q))

        (``joint_position_limit.braking_speeds``, the position constraint's own bound).  Adopting the push's speed as it is
        lets every re-sync under a push raise the command (the PD then drives
        the joint with the push) and leaves a joint too fast to stop before its
        stop at a_max."""
        lim = self.arm.limits
        down, up = lim.v_max, lim.v_max
        if self.config.joint_position.enabled:
            down, up = np.minimum(braking_speeds(q, lim, self.config.dt), lim.v_max)
        return np.minimum(np.maximum(v, -down), up)

    def _yielded(self, memory: FilterMemory, arm_state: np.ndarray, human: HumanPoints, gripper_state):
        """Re-sync to the measured state when the human pushed the arm clear (module docstring)."""
        cfg = self.config
        q_meas = arm_state[:NV]
        if not (cfg.yield_to_push and human.valid and len(human.points)
                and np.abs(q_meas - memory.q).max() > cfg.yield_tolerance):
            return memory, False
        travel = self.finger_travel(gripper_state)
        d_cmd = self._human_clearance(memory.q, human, travel)
        if d_cmd >= cfg.human_clearance.d_min or self._human_clearance(q_meas, human, travel) <= d_cmd:
            return memory, False
        return replace(memory, q=q_meas.copy(), v=self.adopted_velocity(q_meas, arm_state[NV:])), True

    def _human_clearance(self, q: np.ndarray, human: HumanPoints, travel: float) -> float:
        """Smallest surface distance between the (non-fruit) robot spheres at q and the human spheres."""
        kin = self.spheres.evaluate(q, travel)
        body = self._active_spheres[False]
        diff = kin.centres[body, None, :] - human.points[None]
        distance = np.sqrt(np.einsum("mnk,mnk->mn", diff, diff)) - kin.radii[body, None] - human.radii[None]
        return float(distance.min())

    def _with_human_velocity(self, memory: FilterMemory, human: HumanPoints) -> FilterMemory:
        """Human point velocities: given, or differenced between time stamps and
        low-pass filtered, then capped at ``max_human_speed``.

        With the raw difference w_k = (p_k - p_{k-1}) / (t_k - t_{k-1}) and the
        previous estimate u_{k-1}, the estimate is

            u_k = u_{k-1} + beta (w_k - u_{k-1}),   beta = h / (tau + h),  h = t_k - t_{k-1}

        (first-order low-pass with time constant tau =
        ``human_velocity_time_constant``; tau = 0 gives the raw difference).
        """
        if not human.valid:
            return replace(memory, human_points=None, human_velocities=None)
        if human.velocities is not None:
            vel = human.velocities
        elif memory.human_points is not None and memory.human_points.shape == human.points.shape:
            h = human.time - memory.human_time
            if h > 0:
                vel = (human.points - memory.human_points) / h
                previous = memory.human_velocities
                if previous is not None and previous.shape == vel.shape:
                    beta = h / (self.config.human_velocity_time_constant + h)
                    vel = previous + beta * (vel - previous)
            elif h == 0:
                return memory                              # same measurement: keep the estimate
            else:
                vel = np.zeros_like(human.points)
        else:
            vel = np.zeros_like(human.points)
        speed = np.sqrt(np.einsum("ij,ij->i", vel, vel))[:, None]
        vel = vel * np.minimum(1.0, self.config.max_human_speed / np.maximum(speed, 1e-12))
        return FilterMemory(memory.q, memory.v, memory.gripper, memory.initialized,
                            human.points.copy(), human.time, vel)

    @staticmethod
    def finger_travel(gripper_width: float) -> float:
        """Travel of each finger (m): half the measured opening, within its stroke."""
        width = float(gripper_width) if np.isfinite(gripper_width) else GRIPPER_MAX_WIDTH
        return min(max(0.5 * width, 0.0), 0.5 * GRIPPER_MAX_WIDTH)

    def reference_velocity(self, q: np.ndarray, arm_command: np.ndarray) -> np.ndarray:
        cfg = self.config
        q_cmd, v_cmd, a_cmd = arm_command[:NV], arm_command[NV:2 * NV], arm_command[2 * NV:]
        correction = np.minimum(np.maximum(cfg.kp * (q_cmd - q), -cfg.correction_max), cfg.correction_max)
        return v_cmd + 0.5 * a_cmd * cfg.dt + correction

    def build_step(self, memory: FilterMemory, inputs: FilterInputs, human: HumanPoints,
                   palm: PalmState) -> tuple[StepState, StepContext]:
        cfg = self.config
        travel = self.finger_travel(inputs.gripper_state)
        kin = self.spheres.evaluate(memory.q, travel)
        state = StepState(memory.q, memory.v, cfg.dt, self.arm.limits, kin, self.spheres.groups,
                          finger_travel=travel)
        delivering = bool(inputs.delivering > 0.5)
        holding = is_holding(memory.gripper, float(inputs.gripper_state), delivering, cfg.gripper_interlock)
        funnel = ReleaseFunnel(palm, cfg.funnel) if palm.valid else None
        velocities = (memory.human_velocities if memory.human_velocities is not None
                      else np.zeros_like(human.points))
        context = StepContext(human, velocities, palm, delivering, holding, funnel,
                              sphere_active=self._active_spheres[holding],
                              anticipate=cfg.human_clearance.anticipate)
        context.exempt = exempt_spheres(self.spheres.groups, kin.tcp_position, context,
                                        cfg.human_clearance) & context.sphere_active
        return state, context

    def _solve_step(self, memory, arm_command, inputs, human, palm, resynced) -> SafetyOutput | None:
        cfg = self.config
        state, context = self.build_step(memory, inputs, human, palm)
        v_ref = self.reference_velocity(memory.q, arm_command)
        w = self.weights
        c = np.empty(NX)
        c[:NV], c[SLACK] = -2.0 * (w * v_ref + cfg.regularization * memory.v), cfg.speed_separation.slack_linear_weight
        result = self.qp.solve(c, *self.assemble(state, context))
        fallback = ""
        if not result.accepted and self._any_relaxed():
            # Relaxed rows each ask for most of their OWN reachable change, which
            # rows pulling different joints cannot all get at once: ask for less.
            context.relax_fraction = RETRY_RELAX_FRACTION
            context.cache.clear()
            retry = self.qp.solve(c, *self.assemble(state, context))
            retry.solve_time += result.solve_time
            retry.iterations += result.iterations
            result, fallback = retry, "relaxed rows ask less"
            context.relax_fraction = RELAX_FRACTION
        if not result.accepted:
            # Recoveries of several violated barriers can conflict: without
            # them the arm at least makes nothing worse; and the speed limit
            # may give way (sigma) to the hard constraints.
            context.recover = False
            context.cache.clear()
            retry = self.qp.solve(c, *self.assemble(state, context, slack=True))
            retry.solve_time += result.solve_time
            retry.iterations += result.iterations
            result, fallback = retry, "no recovery, speed slack"
        for last_pass, name in ((False, "least shortfall"), (True, "least shortfall, every barrier")):
            if result.accepted or not cfg.least_shortfall:
                break
            last = self._least_shortfall(state, context, last_pass)
            last.solve_time += result.solve_time
            last.iterations += result.iterations
            result, fallback = last, name
        self._last_result = result
        if not result.accepted:
            self._last_qp_reason = f"qp {result.status}"
            return None
        box_lo, box_hi = self._box
        # OSQP meets the rows to ~eps; the joint limits are made exact.
        v = np.minimum(np.maximum(result.x[:NV], box_lo), box_hi)
        gripper, blocked = self.interlock.apply(
            float(inputs.gripper_command), memory.gripper, context.holding,
            in_release_zone(state.spheres.tcp_position, palm, context.funnel,
                            cfg.gripper_interlock.release_max_height))
        gripper, close_blocked = self.interlock.limit_closing(
            gripper, memory.gripper, float(inputs.gripper_state),
            self._person_in_jaws(state, context, gripper < memory.gripper))
        diag = self._diagnostics(result, state, context, resynced, blocked)
        diag.fallback = fallback
        diag.gripper_close_blocked = close_blocked
        return SafetyOutput(v, memory.q + v * cfg.dt, gripper, diag)

    def _person_in_jaws(self, state: StepState, context: StepContext, closing: bool) -> bool:
        """Part of the person between the finger pads (only asked when the gripper would close)."""
        if not (closing and context.human_present and self.config.gripper_interlock.guard_jaws):
            return False
        margin = self.config.gripper_interlock.jaws_margin
        return self.jaws.clearance(state.q, state.finger_travel, context.human.points,
                                   context.human.radii) < margin

    def _any_relaxed(self) -> bool:
        return any(c.relaxed.any() for c in self.row_constraints)

    def _softened_rows(self, softened) -> np.ndarray:
        return np.concatenate([np.arange(rows.start, rows.stop, dtype=int)
                               for c, rows in zip(self.row_constraints, self.row_slices)
                               if c.name in softened] or [np.zeros(0, dtype=int)])

    def _per_row_shortfall_qp(self):
        """The least-shortfall QP with one slack per human row: x = [v, sigma, s_1 .. s_R],
        R more rows s_r >= 0; A's first block has the first passes' pattern, less sigma
        on the human rows."""
        rows = self._softened_rows(SOFTENED_CONSTRAINTS)
        if not len(rows):
            return None
        m, r = self.num_rows, len(rows)
        pattern = np.zeros((m + r, NX + r), dtype=bool)
        pattern[:m, :NX] = self._sparsity_pattern(softened=())
        pattern[rows, NX + np.arange(r)] = True
        pattern[m + np.arange(r), NX + np.arange(r)] = True
        p = np.concatenate([self.p_diagonal, np.full(r, self.p_diagonal[SLACK])])
        self._shortfall_rows = rows
        self._A_shortfall = np.zeros((m + r, NX + r), order="F")
        self._A_shortfall[m + np.arange(r), NX + np.arange(r)] = 1.0
        return SafetyQp(p, m + r, self.config.osqp, pattern)

    def _least_shortfall(self, state: StepState, context: StepContext, last_pass: bool = False):
        """The last-resort QP (module docstring): a slack per human row (or one shared
        by them, ``per_row_shortfall`` false), and in the ``last_pass`` (its own QP
        object) the body's rows too, sharing sigma."""
        softened, qp = (LAST_PASS_SOFTENED, self.last_pass_qp) if last_pass else (SOFTENED_CONSTRAINTS, self.qp)
        context.recover = False
        context.last_resort = True
        context.cache.clear()
        A, lo, hi = self.assemble(state, context, slack=True)
        if not last_pass and self._shortfall_qp is not None:
            return self._per_row_shortfall(A, lo, hi, state)
        for c, rows in zip(self.row_constraints, self.row_slices):
            if c.name in softened:
                used = np.isfinite(lo[rows])
                A[rows][used, SLACK] = 1.0
        return qp.solve(self._shortfall_cost(state, NX), A, lo, hi)

    def _shortfall_cost(self, state: StepState, n: int) -> np.ndarray:
        """c of the last-resort QPs: towards v_prev, SHORTFALL_WEIGHT on every slack."""
        c = np.full(n, SHORTFALL_WEIGHT)
        c[:NV] = -2.0 * (self.weights + self.config.regularization) * state.v_prev
        return c

    def _per_row_shortfall(self, A, lo, hi, state: StepState):
        """Solve with a slack per human row; the result reads like the shared one's:
        x = [v, the largest slack], y of the first passes' rows."""
        rows, m = self._shortfall_rows, self.num_rows
        r = len(rows)
        A_ext = self._A_shortfall
        A_ext[:m, :NX] = A
        A_ext[:m, NX:] = 0.0
        used = np.isfinite(lo[rows])                     # lower-bounded (barrier) rows only
        A_ext[rows[used], NX + np.flatnonzero(used)] = 1.0
        lo_ext, hi_ext = np.r_[lo, np.zeros(r)], np.r_[hi, np.full(r, np.inf)]
        c = self._shortfall_cost(state, NX + r)
        c[NX:][self._present_contacts()] *= PRESENT_CONTACT_PRIORITY
        result = self._shortfall_qp.solve(c, A_ext, lo_ext, hi_ext)
        x = result.x[:NX].copy()
        x[SLACK] = max(x[SLACK], float(np.max(result.x[NX:], initial=0.0)))
        return replace(result, x=x, y=result.y[:m])

    def _present_contacts(self) -> np.ndarray:
        """Mask over the softened rows (in their order): a contact there now."""
        return np.concatenate([c.present for c in self.row_constraints if c.name in SOFTENED_CONSTRAINTS])

    def assemble(self, state: StepState, context: StepContext, slack: bool = False):
        """(A, lo, hi) of the QP: one identity block with the intersected joint
        intervals (parallel rows on the same joint slow ADMM down), every other
        constraint's rows, and sigma >= 0 (sigma = 0 unless ``slack``); rows the
        box implies are pruned (see the module docstring).  The arrays are the
        filter's buffers, valid until the next call."""
        A, lo, hi = self._A, self._lo, self._hi
        nb = self.num_box_rows
        A[nb:-1] = 0.0
        lo.fill(-np.inf)
        hi.fill(np.inf)
        box_lo, box_hi = self._box = self.joint_box(state)
        if nb:
            lo[:nb], hi[:nb] = box_lo, box_hi
        for c, rows in zip(self.row_constraints, self.row_slices):
            c.fill(state, context, A[rows], lo[rows], hi[rows])
        lo[-1], hi[-1] = 0.0, (np.inf if slack else 0.0)
        self.pruned[:] = False
        if self.config.prune_rows:
            self._prune(A, lo, hi, box_lo, box_hi)
        return A, lo, hi

    def _prune(self, A, lo, hi, box_lo, box_hi) -> None:
        """Free the rows that the joint-velocity box already implies."""
        if not (np.isfinite(box_lo).all() and np.isfinite(box_hi).all() and (box_lo <= box_hi).all()):
            return
        rows = slice(self.num_box_rows, self.num_rows - 1)
        g, s, l, h = A[rows, :NV], A[rows, SLACK], lo[rows], hi[rows]
        centre, spread = g @ (0.5 * (box_lo + box_hi)), np.abs(g) @ (0.5 * (box_hi - box_lo))
        no_lower, no_upper = l == -np.inf, h == np.inf
        lower_ok = no_lower | ((centre - spread >= l + PRUNE_MARGIN) & (s >= 0))
        upper_ok = no_upper | ((centre + spread <= h - PRUNE_MARGIN) & (s <= 0))
        prune = lower_ok & upper_ok & ~(no_lower & no_upper)
        if prune.any():
            self.pruned[rows] = prune
            A[self.pruned] = 0.0
            lo[self.pruned], hi[self.pruned] = -np.inf, np.inf

    def joint_box(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        """Intersection of the joint-interval constraints' bounds."""
        self._box_bounds = [c.bounds(state) for c in self.box_constraints]
        if not self._box_bounds:
            return np.full(NV, -np.inf), np.full(NV, np.inf)
        lo, hi = self._box_bounds[0]
        for b_lo, b_hi in self._box_bounds[1:]:
            lo, hi = np.maximum(lo, b_lo), np.minimum(hi, b_hi)
        return lo, hi

    def _diagnostics(self, result, state, context, resynced, blocked) -> SafetyDiagnostics:
        active, relaxed = self._active_box_constraints(result.y[:self.num_box_rows]), []
        bound = np.abs(result.y) > 1e-6
        for c, rows in zip(self.row_constraints, self.row_slices):
            if bound[rows].any():
                active.append(c.name)
            if c.relaxed.any():
                relaxed.append(c.name)
        speed, above = self._speed_separation, self._above_palm
        excess = speed.last_excess if speed else 0.0
        return SafetyDiagnostics(
            active=tuple(active), relaxed=tuple(relaxed), slack=float(max(result.x[SLACK], 0.0) + excess),
            solve_time=result.solve_time, qp_time=result.wall_time, iterations=result.iterations,
            status=result.status, resynced=resynced, holding=context.holding,
            exempt=bool(context.exempt.any()), gripper_blocked=blocked,
            separation=speed.last_separation if speed else float("inf"),
            speed_limit=speed.last_limit if speed else float("inf"),
            above_palm_branch=above.branch if above else "")

    def _active_box_constraints(self, y: np.ndarray) -> list:
        """Joint-interval constraints whose bound is the one the active side uses."""
        upper_side, lower_side = y > 1e-6, y < -1e-6
        if not self._box_bounds or not (upper_side.any() or lower_side.any()):
            return []
        bounds = np.array(self._box_bounds)                     # (k, 2, NV)
        close = _close(bounds, np.array(self._box))             # the merged bounds, (2, NV)
        hit = ((upper_side & close[:, 1]) | (lower_side & close[:, 0])).any(axis=1)
        return [c.name for c, h in zip(self.box_constraints, hit) if h]

    def _safe_stop(self, memory: FilterMemory, reason: str, resynced: bool, start: float):
        step = self.arm.limits.a_max * self.config.dt
        v = memory.v - np.clip(memory.v, -step, step)
        q_next = memory.q + v * self.config.dt
        diag = SafetyDiagnostics(safe_stop_reason=reason, resynced=resynced, status="safe stop",
                                 step_time=time.perf_counter() - start)
        output = SafetyOutput(v, q_next, memory.gripper, diag)
        return output, replace(memory, q=q_next, v=v)
