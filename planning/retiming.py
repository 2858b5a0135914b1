"""Time-optimal retiming of a joint path (TOPP-RA) under velocity/acceleration limits.

The waypoints q_0..q_{N-1} (N x 6) are joined by a cubic spline q(s) in the
cumulative chord length s (s_0 = 0, s_{i+1} = s_i + |q_{i+1} - q_i|).  TOPP-RA
(Pham & Pham 2018, the ``toppra`` package) finds the fastest s(t) from rest to
rest such that, with q' = dq/ds and q'' = d2q/ds2,

    |q'(s) sdot|                    <= v_max   (per joint)
    |q'(s) sddot + q''(s) sdot^2|   <= a_max   (per joint)

TOPP-RA imposes these at grid points only, so in between the acceleration can
exceed a_max by a few percent.  The result is therefore checked on a fine time
grid (0.5 ms, at least 2000 samples), and if some ratio r = max(|v|/v_max, sqrt(|a|/a_max)) exceeds 1 the
whole trajectory is slowed uniformly by r (time t -> r t scales velocity by 1/r
and acceleration by 1/r^2), which makes the sampled limits hold; a further
0.25% stretch (0.5% less acceleration) covers peaks between the samples, so
the result is within 0.25% of the time-optimal duration.

Degenerate paths: consecutive duplicate waypoints are dropped first; a path
that collapses to a single configuration has duration 0 and stays there.
"""

from __future__ import annotations

import logging

import numpy as np

import toppra
import toppra.algorithm
import toppra.constraint

DUPLICATE_TOLERANCE = 1e-9          # rad (joint-space distance)
CHECK_PERIOD = 5e-4                 # s between samples of the limit check
CHECK_SAMPLES_MIN = 2000
TIME_MARGIN = 1.0025                # extra stretch: 0.5% acceleration margin for between-sample peaks

logging.getLogger("toppra").setLevel(logging.WARNING)


class RetimedTrajectory:
    """q(t), qdot(t), qddot(t) for t in [0, duration]; held constant outside."""

    def __init__(self, duration: float, spline=None, time_scale: float = 1.0,
                 constant: np.ndarray | None = None):
        self.duration = float(duration)
        self._spline = spline               # toppra trajectory in its own time
        self._scale = float(time_scale)     # our time = scale * toppra time
        self._constant = constant

    def _eval(self, t, order: int) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        if self._spline is None:
            shape = t.shape + self._constant.shape
            return (np.broadcast_to(self._constant, shape).copy() if order == 0
                    else np.zeros(shape))
        return self._spline(t / self._scale, order) / self._scale ** order

    def position(self, t) -> np.ndarray:
        return self._eval(t, 0)

    def velocity(self, t) -> np.ndarray:
        return self._eval(t, 1)

    def acceleration(self, t) -> np.ndarray:
        return self._eval(t, 2)

    __call__ = position

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, q, v, a) at t = 0, dt, ..., duration (the end always included)."""
        if not dt > 0:
            raise ValueError(f"sample period must be positive, got {dt}")
        t = np.arange(0.0, self.duration, dt)
        t = np.append(t, self.duration) if self.duration > 0 else np.zeros(1)
        return t, self.position(t), self.velocity(t), self.acceleration(t)


def retime(path: np.ndarray, limits) -> RetimedTrajectory:
    """Fastest rest-to-rest trajectory along ``path`` (N x dof) within limits.v_max, limits.a_max."""
    waypoints = _distinct_waypoints(path)
    v_max, a_max = _limit_vectors(limits, waypoints.shape[1])
    if waypoints.shape[0] == 1:
        return RetimedTrajectory(0.0, constant=waypoints[0])
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))))
    spline = toppra.SplineInterpolator(s, waypoints)
    constraints = [toppra.constraint.JointVelocityConstraint(np.stack([-v_max, v_max], axis=1)),
                   toppra.constraint.JointAccelerationConstraint(np.stack([-a_max, a_max], axis=1))]
    solver = toppra.algorithm.TOPPRA(constraints, spline, parametrizer="ParametrizeConstAccel")
    trajectory = solver.compute_trajectory(0.0, 0.0)
    if trajectory is None:
        raise RuntimeError("TOPP-RA found no feasible time parameterisation of the joint path")
    samples = max(CHECK_SAMPLES_MIN, int(np.ceil(trajectory.duration / CHECK_PERIOD)) + 1)
    t = np.linspace(0.0, trajectory.duration, samples)
    ratio = TIME_MARGIN * max(1.0,
                              float(np.max(np.abs(trajectory(t, 1)) / v_max)),
                              float(np.sqrt(np.max(np.abs(trajectory(t, 2)) / a_max))))
    return RetimedTrajectory(trajectory.duration * ratio, trajectory, ratio)


def minimum_duration(path: np.ndarray, limits) -> float:
    """Shortest time (s) to traverse ``path`` from rest to rest within the limits."""
    return retime(path, limits).duration


def _distinct_waypoints(path: np.ndarray) -> np.ndarray:
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[0] < 1:
        raise ValueError(f"joint path must have shape (N >= 1, dof), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("joint path contains NaN/inf")
    keep = np.concatenate(([True], np.linalg.norm(np.diff(p, axis=0), axis=1) > DUPLICATE_TOLERANCE))
    return p[keep]


def _limit_vectors(limits, dof: int) -> tuple[np.ndarray, np.ndarray]:
    v = np.broadcast_to(np.asarray(limits.v_max, dtype=float), (dof,)).copy()
    a = np.broadcast_to(np.asarray(limits.a_max, dtype=float), (dof,)).copy()
    if not (np.all(v > 0) and np.all(a > 0)):
        raise ValueError(f"velocity and acceleration limits must be positive, got {v}, {a}")
    return v, a
