"""Shared machinery of the sphere-versus-box clearance constraints.

For each chosen sphere and box, with clearance d (``geometry.sphere_box_clearance``)
and unit normal n, the barrier b = d - margin - barrier.margin is kept as
n^T J_i v >= -alpha(b) (boxes are static).  One row per (sphere, box) pair.
"""

import numpy as np

from planning.safety.barrier import BarrierConfig, barrier_rate_lower_bound, relax_to_reachable
from planning.safety.constraints.base import NV, Constraint, StepContext, StepState
from planning.safety.geometry import Box, sphere_box_clearance


class SphereBoxClearance(Constraint):
    """Keeps the spheres of ``groups`` at least ``margin`` from every box."""

    def __init__(self, boxes: list[Box], sphere_groups: np.ndarray, groups, margin: float,
                 barrier: BarrierConfig):
        self.boxes = list(boxes)
        self.sphere_idx = np.nonzero(np.isin(sphere_groups, list(groups)))[0]
        if len(self.sphere_idx) == 0:
            raise ValueError(f"{self.name}: no spheres in groups {list(groups)}")
        self.margin = float(margin)
        self.barrier = barrier
        super().__init__(len(self.sphere_idx) * len(self.boxes))

    def clearances(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        """(pairs,) clearances and (pairs, 3) normals, box-major."""
        s = state.spheres
        out = [sphere_box_clearance(s.centres[self.sphere_idx], s.radii[self.sphere_idx], box)
               for box in self.boxes]
        return np.concatenate([d for d, _ in out]), np.concatenate([n for _, n in out])

    def rows(self, state: StepState, context: StepContext):
        A, lo, hi = self.free_rows()
        d, n = self.clearances(state)
        idx = np.tile(self.sphere_idx, len(self.boxes))
        use = context.sphere_active[idx]
        A[use, :NV] = np.einsum("ri,rij->rj", n[use], state.spheres.jacobians[idx[use]])
        lo[use] = barrier_rate_lower_bound(d[use] - self.margin - self.barrier.margin, self.barrier, state.dt, context.recover)
        lo[use], self.relaxed[use] = relax_to_reachable(
            lo[use], A[use, :NV], state.v_prev, state.limits.a_max, state.dt)
        return A, lo, hi
