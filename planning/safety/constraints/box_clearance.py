"""Shared machinery of the sphere-versus-box clearance constraints.

For each chosen sphere and box, with clearance d (``geometry.sphere_box_clearance``)
and unit normal n, the barrier b = d - margin - barrier.margin is kept as
n^T J_i v >= -alpha(b) (boxes are static).  One row per (sphere, box) pair.
"""

import numpy as np

from planning.safety.barrier import BarrierConfig, barrier_rate_lower_bound, relax_to_reachable
from planning.safety.constraints.base import NV, Constraint, StepContext, StepState
from planning.safety.geometry import Box, BoxStack, spheres_boxes_clearance


class SphereBoxClearance(Constraint):
    """Keeps the spheres of ``groups`` at least ``margin`` from every box
    (``group_margins`` may give a sphere group its own margin)."""

    def __init__(self, boxes: list[Box], sphere_groups: np.ndarray, groups, margin: float,
                 barrier: BarrierConfig, group_margins: dict | None = None):
        self.boxes = list(boxes)
        self.box_stack = BoxStack.of(self.boxes)
        self.sphere_idx = np.nonzero(np.isin(sphere_groups, list(groups)))[0]
        if len(self.sphere_idx) == 0:
            raise ValueError(f"{self.name}: no spheres in groups {list(groups)}")
        self.margin = float(margin)
        per_sphere = np.array([(group_margins or {}).get(g, self.margin) for g in sphere_groups], dtype=float)
        self._row_margin = np.tile(per_sphere[self.sphere_idx], len(self.boxes))   # box-major, as the rows
        self.barrier = barrier
        super().__init__(len(self.sphere_idx) * len(self.boxes))
        self._pair_sphere = np.tile(self.sphere_idx, len(self.boxes))      # sphere of each row, box-major

    def rows_in_use(self, context: StepContext) -> np.ndarray | bool:
        """Which rows count this step (all; subclasses may leave some out)."""
        return True

    def clearances(self, state: StepState) -> tuple[np.ndarray, np.ndarray]:
        """(pairs,) clearances and (pairs, 3) normals, box-major."""
        s = state.spheres
        d, n = spheres_boxes_clearance(s.centres[self.sphere_idx], s.radii[self.sphere_idx], self.box_stack)
        return d.reshape(-1), n.reshape(-1, 3)

    def fill(self, state: StepState, context: StepContext, A, lo, hi):
        d, n = self.clearances(state)
        use = context.sphere_active[self._pair_sphere] & self.rows_in_use(context)
        margin = self._row_margin
        if use.all():
            use, jacobians = slice(None), state.spheres.jacobians[self._pair_sphere]
        else:
            d, n, jacobians = d[use], n[use], state.spheres.jacobians[self._pair_sphere[use]]
            margin = margin[use]
        grads = np.einsum("ri,rij->rj", n, jacobians)
        bound = barrier_rate_lower_bound(d - margin - self.barrier.margin, self.barrier, state.dt,
                                         context.recover)
        self.relaxed = np.zeros(self.num_rows, dtype=bool)
        A[use, :NV] = grads
        lo[use], self.relaxed[use] = relax_to_reachable(bound, grads, state.v_prev, state.limits.a_max, state.dt,
                                                        context.relax_fraction)
