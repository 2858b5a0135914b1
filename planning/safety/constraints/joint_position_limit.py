"""Joint position limits as velocity bounds with a braking-distance term.

For the upper limit, with r = q_max - q the room left and a = a_max, the next
velocity v must allow one step at v and then a stop at deceleration a:

    v dt + v^2 / (2 a) <= r   <=>   v <= a (sqrt(dt^2 + 2 r / a) - dt)

which implies q + v dt <= q_max and v <= sqrt(2 a r) (the braking-distance
bound).  It is recursively feasible with the acceleration limit: if v meets it
at r, then v - a dt meets it at r - v dt.  The lower limit is symmetric.  If
the state is already outside (after a re-sync), the bound is widened to what
the acceleration limit reaches so the arm brakes towards the limit at a_max.
"""

from dataclasses import dataclass

import numpy as np

from planning.safety.barrier import braking_speed
from planning.safety.constraints.base import JointBoxConstraint, StepState, widen_to_reachable
from planning.safety.config import JointPositionLimitConfig




def braking_speeds(q: np.ndarray, limits, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(down, up): per joint, the largest speed towards q_min and towards q_max
    from which one step and then a stop at a_max stay within the limits (0 at or
    outside a limit)."""
    room = np.concatenate([q - limits.q_min, limits.q_max - q])             # down, up
    return tuple(np.split(braking_speed(room, np.concatenate([limits.a_max, limits.a_max]), dt), 2))


class JointPositionLimit(JointBoxConstraint):
    name = "joint_position_limit"

    def __init__(self, config: JointPositionLimitConfig | None = None):
        super().__init__()
        self.config = config or JointPositionLimitConfig()

    def bounds(self, state: StepState):
        lim = state.limits
        down, up = braking_speeds(state.q, lim, state.dt)
        # Outside a limit the room is 0: the bound asks to move back in.
        hi = np.where(state.q <= lim.q_max, up, (lim.q_max - state.q) / state.dt)
        lo = np.where(state.q >= lim.q_min, -down, (lim.q_min - state.q) / state.dt)
        return widen_to_reachable(lo, hi, state)
