"""The discrete-time control-barrier rule shared by every distance-like constraint.

A barrier b(q, t) >= 0 is kept by bounding its rate from below,

    b_dot >= -alpha(b),   alpha(b) = min(gamma b, s_brake(b))        (b >= 0)
    b_dot >=  min(-gamma b, v_recover)                               (b < 0)

``gamma b`` is the classical exponential CBF.  ``s_brake`` is the largest
approach speed from which a constant deceleration ``a`` still stops within
the remaining distance b when the speed is held for one step of length dt
first:  s dt + s^2 / (2 a) <= b,  i.e.

    s_brake(b) = a (sqrt(dt^2 + 2 b / a) - dt)      (< sqrt(2 a b), < b / dt).

Capping by s_brake keeps the required deceleration within ``a`` far from the
boundary, where gamma b alone would ask the arm to brake harder than it can.
With gamma dt < 1 the linearised one-step update b+ = b + dt b_dot stays >= 0.
Below the boundary (b < 0, e.g. the human stepped in) the barrier asks for a
recovery at no more than ``v_recover`` so the request stays reachable; the
filter's fallback QP drops the recovery (b_dot >= 0: do not get worse) when
recoveries of several barriers conflict.

``relax_to_reachable`` lowers a bound that no velocity within the acceleration
limit can meet to (most of) the best reachable value, so a barrier that cannot be met in
one step makes the arm brake as hard as allowed instead of making the QP
infeasible; the filter reports such rows as relaxed.
"""

from dataclasses import dataclass

import numpy as np
from planning.safety.config import BarrierConfig




def braking_speed(distance, decel: float, dt: float):
    """Largest speed that stops within ``distance`` (array-friendly, 0 if distance <= 0)."""
    distance = np.maximum(distance, 0.0)
    return decel * (np.sqrt(dt * dt + 2.0 * distance / decel) - dt)


def barrier_rate_lower_bound(value, config: BarrierConfig, dt: float, recover: bool = True):
    """Lower bound on b_dot for barrier values ``value`` (array).  With
    ``recover=False`` a violated barrier only must not get worse (b_dot >= 0)."""
    value = np.asarray(value, dtype=float)
    keep = -np.minimum(config.gamma * value, braking_speed(value, config.brake_decel, dt))
    satisfied = value >= 0.0
    if satisfied.all():
        return keep
    recover_rate = np.minimum(-config.gamma * value, config.recover_speed) if recover else 0.0
    return np.where(satisfied, keep, recover_rate)


def reachable_rate_max(gradients: np.ndarray, v_prev: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Largest g . v over |v - v_prev| <= a_max dt, per row of ``gradients`` (k, 6)."""
    return gradients @ v_prev + np.abs(gradients) @ (a_max * dt)


RELAX_FRACTION = 0.8


def relax_to_reachable(lower: np.ndarray, gradients: np.ndarray, v_prev: np.ndarray,
                       a_max: np.ndarray, dt: float,
                       fraction: float = RELAX_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """Return (lower', relaxed mask): a row asking for more than the acceleration
    limit reaches asks for ``fraction`` of the reachable change instead (not
    all of it, which would leave the solver a single point).  Each row's
    reachable change is its own: rows that pull different joints can each be
    met alone and not together, which a smaller fraction makes rarer."""
    now, reach = gradients @ v_prev, np.abs(gradients) @ (a_max * dt)
    relaxed = lower > now + reach                        # now + reach = reachable_rate_max
    if not relaxed.any():
        return lower, relaxed
    return np.where(relaxed, now + fraction * reach, lower), relaxed


def validate_barrier_config(config: BarrierConfig, dt: float, owner: str) -> None:
    if not (0 < config.gamma * dt < 1):
        raise ValueError(f"{owner}: gamma * dt must be in (0, 1), got {config.gamma} * {dt}")
    if config.brake_decel <= 0 or config.recover_speed < 0 or config.margin < 0:
        raise ValueError(f"{owner}: brake_decel must be > 0 and recover_speed, margin >= 0")
