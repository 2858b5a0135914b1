"""Clearance between the robot's collision spheres and the human (a CBF).

For robot sphere i (centre c_i, radius r_i, Jacobian J_i) and human point j
(p_j, radius rho_j, velocity u_j):

    d_ij = ||c_i - p_j|| - r_i - rho_j,   n_ij = (c_i - p_j) / ||c_i - p_j||
    d_ij_dot = n_ij^T (J_i v - u_j)

and the barrier b = d_ij - d_min - margin is kept with the rule of
``planning.safety.barrier``:  n_ij^T J_i v >= -alpha(b) + max(n_ij^T u_j, 0).
d is convex in c_i, so the linearised step never over-estimates the clearance.

The drift term counts only when the point approaches (n^T u > 0): then the arm
must back away.  A point moving away does not license the arm to close on it at
its speed (``credit_retreat`` true restores the whole term, d_dot >= -alpha(b)):
the robot's own motion towards the person is what speed and separation
monitoring bounds, whatever the person does.  Traced in session 15: a hand
clamped between the upper arm and the chest that eased off let the filter drive
the upper arm after it at 1 m/s, 900 N of contact force on the hand.

Anticipation (``anticipate``).  A moving human point can cover ground faster
than the arm can stop.  If the arm starts braking now at its deceleration
limit a_max, joint k stops after |v_k| / a_max,k, so the arm is at rest after

    T_stop = max_k |v_k| / a_max,k,      look-ahead  T = T_stop + dt

(dt: one control period before the brake takes effect).  Meanwhile a point
moving at speed |u_j| travels at most |u_j| T.  Each human sphere is
therefore inflated to rho_j + |u_j| T: keeping the arm's spheres d_min from
the inflated sphere keeps them clear of every place the point can reach
before the arm is at rest, so a contact that still happens is the human
running into a stopped arm (not avoidable by stopping).  T is taken at the
step's v_prev and held fixed over the step (its change is at most dt per step
and is absorbed by the barrier margin).  The rate row keeps the drift term
n^T u_j, so the arm is also asked to back away from an approaching point.

Rows: ``points_per_sphere`` rows per sphere, for its nearest human points,
used only within ``activation_distance``; ``present`` marks the rows whose pair
is inside d_min without the anticipation (a contact now, not a possible one) (set it so the largest sphere speed
meets the braking cap there, so rows never switch on already binding).

Release funnel: while the held fruit (the TCP) is inside the release funnel
over an OPEN palm, the gripper and fruit spheres are exempt (they must come
close to the palm).  The exemption is only safe if they cannot leave the
funnel sideways near the hand, so two more rows then keep the fruit point
above the funnel floor and inside its wall; it can leave through the top.
"""

from dataclasses import dataclass, field

import numpy as np

from planning.safety.barrier import barrier_rate_lower_bound, relax_to_reachable
from planning.safety.constraints.base import NV, Constraint, StepContext, StepState
from planning.safety.config import HumanClearanceConfig




@dataclass
class HumanDistances:
    """Surface distances (M, N) and unit normals (M, N, 3) from human to spheres."""

    distances: np.ndarray
    normals: np.ndarray


def look_ahead_time(state: StepState) -> float:
    """T = max_k |v_k| / a_max,k + dt: the arm's stopping time plus one period (module docstring)."""
    return float(np.max(np.abs(state.v_prev) / state.limits.a_max)) + state.dt


def anticipated_radii(state: StepState, context: StepContext) -> np.ndarray:
    """rho_j + |u_j| T when ``context.anticipate``, else rho_j (module docstring)."""
    radii = context.human.radii
    if not context.anticipate:
        return radii
    if "anticipated_radii" not in context.cache:       # shared by the sphere and link-box rows
        u = context.human_velocities
        context.cache["anticipated_radii"] = radii + np.sqrt(np.einsum("nk,nk->n", u, u)) * look_ahead_time(state)
    return context.cache["anticipated_radii"]


def approach_drift(rate: np.ndarray, config: HumanClearanceConfig) -> np.ndarray:
    """The drift term of a human row, ``rate`` > 0 where the point approaches: taken
    only where it does, unless ``credit_retreat`` (module docstring)."""
    return rate if config.credit_retreat else np.maximum(rate, 0.0)


def human_distances(state: StepState, context: StepContext) -> HumanDistances:
    """Sphere-to-human distances (to the anticipated human spheres), computed
    once per step and cached on the context."""
    if "human_distances" not in context.cache:
        s, h = state.spheres, context.human
        diff = s.centres[:, None, :] - h.points[None, :, :]
        centre_dist = np.maximum(np.sqrt(np.einsum("mnk,mnk->mn", diff, diff)), 1e-9)
        context.cache["human_distances"] = HumanDistances(
            centre_dist - s.radii[:, None] - anticipated_radii(state, context)[None, :],
            diff / centre_dist[..., None])
    return context.cache["human_distances"]


def exempt_spheres(groups: np.ndarray, tcp: np.ndarray, context: StepContext,
                   config: HumanClearanceConfig) -> np.ndarray:
    """Mask of the gripper/fruit spheres exempt because the fruit is in the
    release funnel over an open palm."""
    funnel, palm = context.funnel, context.palm
    inside = (config.exempt_in_release_funnel and funnel is not None and palm.valid
              and palm.is_open and funnel.contains(tcp))
    if not inside:
        return np.zeros(len(groups), dtype=bool)
    return np.isin(groups, ("gripper", "fruit"))


class HumanClearance(Constraint):
    name = "human_clearance"

    def __init__(self, num_spheres: int, config: HumanClearanceConfig | None = None):
        self.config = config or HumanClearanceConfig()
        if self.config.points_per_sphere < 1 or self.config.d_min < 0:
            raise ValueError("HumanClearance: points_per_sphere must be >= 1 and d_min >= 0")
        self.num_spheres = num_spheres
        self._pairs = {}
        super().__init__(num_spheres * self.config.points_per_sphere + 2)

    def fill(self, state: StepState, context: StepContext, A, lo, hi):
        self.relaxed = np.zeros(self.num_rows, dtype=bool)
        # Rows whose pair is inside d_min WITHOUT anticipation: a contact that is
        # there now, not one the moving hand might make (the least-shortfall QP
        # gives their shortfall priority).
        self.present = np.zeros(self.num_rows, dtype=bool)
        if context.human_present:
            self._clearance_rows(state, context, A, lo)
        if context.funnel is not None and context.exempt.any():
            self._funnel_rows(state, context, A, lo)

    def _set_rows(self, state, context, rows, grads, bounds, A, lo) -> None:
        """Write barrier rows, each bound relaxed to what the arm can reach."""
        A[rows, :NV] = grads
        lo[rows], self.relaxed[rows] = relax_to_reachable(bounds, grads, state.v_prev, state.limits.a_max,
                                                          state.dt, context.relax_fraction)

    def _clearance_rows(self, state, context, A, lo):
        cfg = self.config
        hd = human_distances(state, context)
        k = min(cfg.points_per_sphere, hd.distances.shape[1])
        sphere_idx, row_idx = self._pair_rows(k)
        point_idx = np.argsort(hd.distances, axis=1)[:, :k].reshape(-1)  # the k nearest points of each sphere
        d = hd.distances[sphere_idx, point_idx]
        counted = context.sphere_active & ~context.exempt
        use = (d < cfg.activation_distance) & counted[sphere_idx]
        if not use.any():
            return
        sphere_idx, point_idx, rows = sphere_idx[use], point_idx[use], row_idx[use]
        inflation = anticipated_radii(state, context) - context.human.radii
        self.present[rows] = d[use] + inflation[point_idx] < cfg.d_min
        n = hd.normals[sphere_idx, point_idx]                             # (rows, 3)
        grad = np.einsum("ri,rij->rj", n, state.spheres.jacobians[sphere_idx])
        drift = approach_drift(np.einsum("ri,ri->r", n, context.human_velocities[point_idx]), cfg)
        bounds = barrier_rate_lower_bound(d[use] - cfg.d_min - cfg.barrier.margin,
                                          cfg.barrier, state.dt, context.recover) + drift
        self._set_rows(state, context, rows, grad, bounds, A, lo)

    def _pair_rows(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Sphere and row of each (sphere, j-th nearest point) pair, j < k, sphere-major."""
        if k not in self._pairs:
            spheres = np.repeat(np.arange(self.num_spheres), k)
            self._pairs[k] = spheres, spheres * self.config.points_per_sphere + np.tile(np.arange(k), self.num_spheres)
        return self._pairs[k]

    def _funnel_rows(self, state, context, A, lo):
        tcp, jac = state.spheres.tcp_position, state.spheres.tcp_jacobian
        (floor, floor_grad), (wall, wall_grad) = context.funnel.floor_barrier(tcp), context.funnel.wall_barrier(tcp)
        bounds = barrier_rate_lower_bound(np.array([floor, wall]) - self.config.barrier.margin,
                                          self.config.barrier, state.dt, context.recover)
        rows = np.array([self.num_rows - 2, self.num_rows - 1])
        self._set_rows(state, context, rows, np.array([floor_grad, wall_grad]) @ jac, bounds, A, lo)
