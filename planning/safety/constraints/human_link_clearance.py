"""Clearance between the shoulder and upper arm's exact boxes and the human.

The sphere cover (``human_clearance``) is conservative in distance but not in
rate: a sphere's distance to a point does not change to first order when its
link turns about the sphere's centre, n^T (omega x r n) = 0, while a box
corner's does.  The shoulder (link 1, its spheres on joint 1's axis) and the
upper arm (link 2, spheres much larger than the box's cross-section) are where
this matters: a hand on the robot's shoulder cannot be backed away from, and
while the sphere rows are already violated (the filter's fallbacks) their rates
let the links sweep into the fingers.

So each box X of ``frames`` (``LinkBoxes``) gets rows against its
``points_per_box`` nearest human spheres j (centre p_j, radius rho_j inflated by
the anticipation of ``human_clearance``, velocity u_j) nearer than
``activation_distance``: with the box-to-sphere
clearance d (``geometry.sphere_box_clearance``), the unit normal n from the
box towards p_j and the witness point w = p_j - (d + rho_j) n on the box,

    d_dot = n^T (u_j - J_X(w) v)

(``LinkBoxes.point_jacobian``: the velocity of the link's material point at w,
the link's rotation included), and the barrier b = d - d_min - margin is kept
as  -n^T J_X(w) v >= -alpha(b) + max(-n^T u_j, 0) (a point moving away does
not let the box close on it: ``human_clearance.approach_drift``).  Rows whose
gradient is below MIN_GRADIENT (a point the joints can hardly move, e.g. on
joint 1's axis) are left out.  ``present`` marks rows inside d_min without the anticipation, as in
``human_clearance``; the filter's least-shortfall QP softens these rows like the
sphere rows (a slack per row, present contacts first).
"""

import numpy as np

from planning.robot_model import ArmModel
from planning.safety.barrier import barrier_rate_lower_bound, relax_to_reachable
from planning.safety.config import HumanClearanceConfig, HumanLinkClearanceConfig
from planning.safety.constraints.base import NV, Constraint, StepContext, StepState
from planning.safety.constraints.human_clearance import anticipated_radii, approach_drift
from planning.safety.geometry import BoxStack, spheres_boxes_clearance
from planning.safety.link_boxes import LinkBoxes

MIN_GRADIENT = 1e-3      # m/s of distance rate per rad/s: rows below are left out


class HumanLinkClearance(Constraint):
    name = "human_link_clearance"

    def __init__(self, arm: ArmModel, config: HumanLinkClearanceConfig | None = None,
                 clearance: HumanClearanceConfig | None = None):
        self.config = config or HumanLinkClearanceConfig()
        self.clearance = clearance or HumanClearanceConfig()
        if self.config.points_per_box < 1:
            raise ValueError(f"{self.name}: points_per_box must be >= 1, got {self.config.points_per_box}")
        self.links = LinkBoxes(arm, tuple(self.config.frames))
        super().__init__(len(self.links) * self.config.points_per_box)
        self.present = np.zeros(self.num_rows, dtype=bool)

    def distances(self, q: np.ndarray, points: np.ndarray, radii: np.ndarray,
                  finger_travel: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Clearances (B, N) and unit normals (B, N, 3, box towards point) of every
        box to every human sphere at ``q`` (the kinematics are then at ``q``)."""
        rotations, centres = self.links.poses(q, finger_travel)
        return spheres_boxes_clearance(points, radii, BoxStack(centres, rotations, self.links.half_sizes))

    def fill(self, state: StepState, context: StepContext, A, lo, hi):
        self.relaxed = np.zeros(self.num_rows, dtype=bool)
        self.present = np.zeros(self.num_rows, dtype=bool)
        if not context.human_present:
            return
        cfg, per_box = self.clearance, self.config.points_per_box
        k = min(per_box, len(context.human.points))
        points, u = context.human.points, context.human_velocities
        radii = anticipated_radii(state, context)
        d, n = self.distances(np.asarray(state.q, dtype=float), points, radii, state.finger_travel)
        if d.min() >= self.config.activation_distance:
            return
        nearest = np.argsort(d, axis=1)[:, :k]                                   # (B, k)
        box, slot = np.nonzero(np.take_along_axis(d, nearest, axis=1) < self.config.activation_distance)
        if not len(box):
            return
        j = nearest[box, slot]
        d, n = d[box, j], n[box, j]                                              # (R,), (R, 3)
        witness = points[j] - (d + radii[j])[:, None] * n
        grads = -np.einsum("ri,rij->rj", n, self.links.point_jacobians(box, witness))
        keep = np.linalg.norm(grads, axis=1) >= MIN_GRADIENT
        if not keep.any():
            return
        box, slot, j, d, n, grads = box[keep], slot[keep], j[keep], d[keep], n[keep], grads[keep]
        rows = box * per_box + slot
        drift = approach_drift(-np.einsum("ri,ri->r", n, u[j]), cfg)        # > 0: approaching
        lower = barrier_rate_lower_bound(d - cfg.d_min - cfg.barrier.margin, cfg.barrier, state.dt,
                                         context.recover) + drift
        self.present[rows] = d + (radii - context.human.radii)[j] < cfg.d_min
        A[rows, :NV] = grads
        lo[rows], self.relaxed[rows] = relax_to_reachable(lower, grads, state.v_prev, state.limits.a_max,
                                                          state.dt, context.relax_fraction)
