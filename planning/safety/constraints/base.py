"""The common interface of the filter's constraints.

The QP's decision vector is x = [v (6 joint velocities for the next step), sigma]
where sigma >= 0 is the one slack variable (used only by SpeedSeparation).
Every constraint contributes a FIXED number of rows ``lo <= A x <= hi`` to one
QP -- rows it does not need this step are returned free (A = 0, +-inf) -- so
the QP's sparsity pattern never changes and OSQP can be warm-started.
"""

from dataclasses import dataclass, field

import numpy as np

from planning.robot_model import GRIPPER_OPEN, ArmLimits
from planning.safety.barrier import RELAX_FRACTION, barrier_rate_lower_bound, relax_to_reachable
from planning.safety.inputs import HumanPoints, PalmState
from planning.safety.palm_funnel import ReleaseFunnel
from planning.safety.spheres import SphereState

NV = 6
NX = NV + 1          # joint velocities + the slack
SLACK = NV           # column of the slack


@dataclass
class StepState:
    """The robot side of one control step."""

    q: np.ndarray                 # (6,) the filter's own command position
    v_prev: np.ndarray            # (6,) the velocity commanded last step
    dt: float
    limits: ArmLimits
    spheres: SphereState
    sphere_groups: np.ndarray     # (M,) group names
    reachable: tuple | None = None    # cache of ``reachable_interval``
    finger_travel: float = GRIPPER_OPEN   # m per finger (the pads' boxes slide with it)


@dataclass
class StepContext:
    """The world side of one control step (already validated, finite)."""

    human: HumanPoints
    human_velocities: np.ndarray           # (N, 3)
    palm: PalmState
    delivering: bool = False
    holding: bool = False
    funnel: ReleaseFunnel | None = None    # over a valid palm (open or not)
    exempt: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))   # (M,) spheres exempt from human clearance
    sphere_active: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (M,) False for the fruit when nothing is held
    recover: bool = True                   # False: violated barriers only must not get worse
    relax_fraction: float = RELAX_FRACTION  # of its reachable change a relaxed row asks for (barrier)
    anticipate: bool = False               # human spheres inflated by speed x look-ahead (human_clearance)
    last_resort: bool = False              # the filter's least-shortfall QP (self clearance adds the arm's links)
    cache: dict = field(default_factory=dict)   # per-step values shared between constraints

    @property
    def human_present(self) -> bool:
        return bool(self.human.valid and len(self.human.points) > 0)


class Constraint:
    """Base class: ``name``, ``num_rows`` and ``fill(state, context, A, lo, hi)``.

    ``fill`` writes this step's rows into the given blocks (views of the
    filter's QP buffers), which arrive free (A = 0, lo = -inf, hi = +inf); it
    touches only the rows it uses.  ``rows(state, context) -> (A, lo, hi)``
    returns them as new arrays.  ``column_pattern`` says which columns of x a
    row may ever use (the QP's fixed sparsity pattern): the joint velocities.

    ``relaxed`` (bool array over the rows) is set by barrier constraints when
    a row had to be relaxed to what the acceleration limit can reach.
    """

    name = "constraint"

    def __init__(self, num_rows: int):
        self.num_rows = int(num_rows)
        self.relaxed = np.zeros(self.num_rows, dtype=bool)

    def fill(self, state: StepState, context: StepContext, A: np.ndarray, lo: np.ndarray,
             hi: np.ndarray) -> None:
        raise NotImplementedError

    def rows(self, state: StepState, context: StepContext) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        A, lo, hi = self.free_rows()
        self.fill(state, context, A, lo, hi)
        return A, lo, hi

    def free_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All rows free."""
        return (np.zeros((self.num_rows, NX)), np.full(self.num_rows, -np.inf),
                np.full(self.num_rows, np.inf))

    def column_pattern(self) -> np.ndarray:
        pattern = np.zeros((self.num_rows, NX), dtype=bool)
        pattern[:, :NV] = True
        return pattern


def fill_unit_barrier_rows(constraint: Constraint, rows: np.ndarray, grads: np.ndarray,
                           distances: np.ndarray, margin: float, barrier, state: StepState,
                           context: StepContext, A: np.ndarray, lo: np.ndarray) -> None:
    """Barrier rows grad^T v >= -alpha(d - margin - barrier.margin) of the pairs
    ``rows`` (``barrier.py``), relaxed to what the acceleration limit reaches
    (``constraint.relaxed``), written as unit rows: the same half-spaces, with
    long and short lever arms weighing alike in OSQP's scaling."""
    norms = np.linalg.norm(grads, axis=1)
    bound = barrier_rate_lower_bound(distances - margin - barrier.margin, barrier, state.dt, context.recover)
    lower, constraint.relaxed[rows] = relax_to_reachable(bound, grads, state.v_prev, state.limits.a_max,
                                                         state.dt, context.relax_fraction)
    A[rows, :NV] = grads / norms[:, None]
    lo[rows] = lower / norms


class JointBoxConstraint(Constraint):
    """A constraint that is a per-joint velocity interval (identity rows)."""

    def __init__(self):
        super().__init__(NV)

    def bounds(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def fill(self, state, context, A, lo, hi):
        lo[:], hi[:] = self.bounds(state)
        A[:, :NV] = np.eye(NV)

    def column_pattern(self) -> np.ndarray:
        return np.eye(NV, NX, dtype=bool)


def reachable_interval(state: StepState) -> tuple[np.ndarray, np.ndarray]:
    """Velocities reachable in one step under the acceleration limit (computed once per state)."""
    if state.reachable is None:
        step = state.limits.a_max * state.dt
        state.reachable = (state.v_prev - step, state.v_prev + step)
    return state.reachable


def widen_to_reachable(lo: np.ndarray, hi: np.ndarray, state: StepState) -> tuple[np.ndarray, np.ndarray]:
    """Widen [lo, hi] so it meets the reachable interval (the state already
    violates the bound, e.g. after a re-sync): the arm then brakes hardest."""
    reach_lo, reach_hi = reachable_interval(state)
    return np.minimum(lo, reach_hi), np.maximum(hi, reach_lo)
