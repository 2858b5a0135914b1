"""No clamping: a gap between an arm link and the robot's chest or head that
has part of the person in it must not close.

ISO/TS 15066 tells a transient contact (the person can pull away) from a
quasi-static one (a body part clamped between the robot and something that
does not give way); the second is where contact forces grow without bound.
The closed-loop checker found most of the remaining closing contacts to be
that: a hand between the upper arm and the chest, at up to 1.1 kN, while the
filter's own human rows (spheres on the phalanx axes) were met.  At a
penetrating contact the sphere-to-box normal is not the capsule's, so those
rows can open by their own measure while the link squeezes the hand.  The gap
between two rigid boxes, though, is exact, and closing it is what squeezes.

For each pair (box X of an arm link in ``frames``, body box C of
``self_clearance.BODY_BOXES``, fixed with the torso) the pair is *occupied*
when some human sphere j (centre p_j, radius rho_j, as measured) is nearer
than ``occupancy`` to both:

    d(j, X) < occupancy   and   d(j, C) < occupancy

(``geometry.spheres_boxes_clearance``).  An occupied pair gets the row

    n^T J_X(p_X) v >= 0

with the exact gap's witness point p_X on X and unit normal n from C towards X
(``link_body_gaps``): the link's nearest
point does not move towards the body, whatever the person does.  It allows
moving along the gap or opening it.  A link already closing the gap brakes as
hard as the acceleration limit allows (``relax_to_reachable``).  The rows are
hard in every pass but the least-shortfall QP's last one, which softens them
with the body's other rows: that pass is where the joint box itself cannot be
met otherwise.  A push that drives the link towards the body is the person's
motion: the filter yields to it (``yield_to_push``) and these rows only stop
the arm adding to it.
"""

import numpy as np

from planning.robot_model import ArmModel
from planning.safety.barrier import relax_to_reachable
from planning.safety.config import PinchGuardConfig
from planning.safety.constraints.base import NV, Constraint, StepContext, StepState
from planning.safety.geometry import BoxStack, spheres_boxes_clearance
from planning.safety.link_body_gaps import LinkBodyGaps

MIN_GRADIENT = 1e-3      # m/s of gap rate per rad/s: rows below are left out


class PinchGuard(Constraint):
    name = "pinch_guard"

    def __init__(self, arm: ArmModel, config: PinchGuardConfig | None = None):
        self.config = config or PinchGuardConfig()
        if self.config.occupancy <= 0:
            raise ValueError(f"{self.name}: occupancy must be > 0, got {self.config.occupancy}")
        self.gaps = LinkBodyGaps(arm, self.config.frames)
        self.links, self.bodies = self.gaps.links, self.gaps.bodies
        self._num_bodies = self.gaps.num_bodies
        super().__init__(self.gaps.num_pairs)
        self.occupied = np.zeros(self.num_rows, dtype=bool)

    def near_body(self, points: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(C, N) bool: human sphere n is within ``occupancy`` of body box c (fixed:
        no kinematics, so a person away from the chest costs one distance query)."""
        return spheres_boxes_clearance(points, radii, self.bodies)[0] < self.config.occupancy

    def occupied_pairs(self, poses, points: np.ndarray, radii: np.ndarray,
                       near_body: np.ndarray | None = None) -> np.ndarray:
        """(B, C) bool: some human sphere is within ``occupancy`` of link box b and body box c."""
        rotations, centres = poses
        near_body = self.near_body(points, radii) if near_body is None else near_body
        near_link = spheres_boxes_clearance(points, radii, BoxStack(centres, rotations, self.links.half_sizes))[0]
        near_link = near_link < self.config.occupancy
        return (near_link[:, None, :] & near_body[None, :, :]).any(axis=2)

    def fill(self, state: StepState, context: StepContext, A, lo, hi):
        self.relaxed = np.zeros(self.num_rows, dtype=bool)
        self.occupied = np.zeros(self.num_rows, dtype=bool)
        if not context.human_present:
            return
        points, radii = context.human.points, context.human.radii
        near_body = self.near_body(points, radii)
        if not near_body.any():
            return
        keep = near_body.any(axis=0)                    # only the spheres at the body can occupy a gap
        poses = self.gaps.poses(state.q, state.finger_travel)
        links, bodies = np.nonzero(self.occupied_pairs(poses, points[keep], radii[keep], near_body[:, keep]))
        if not len(links):
            return
        grads = np.zeros((len(links), NV))
        frame_jacobians = {}
        for k, (b, c) in enumerate(zip(links.tolist(), bodies.tolist())):
            grads[k] = self.gaps.gradient(poses, b, c, frame_jacobians)[1]
        norms = np.linalg.norm(grads, axis=1)
        keep = norms >= MIN_GRADIENT
        if not keep.any():
            return
        rows = links[keep] * self._num_bodies + bodies[keep]
        grads, norms = grads[keep], norms[keep]
        lower, self.relaxed[rows] = relax_to_reachable(np.zeros(len(rows)), grads, state.v_prev,
                                                       state.limits.a_max, state.dt, context.relax_fraction)
        self.occupied[rows] = True
        A[rows, :NV] = grads / norms[:, None]          # unit rows, as own_arm_clearance
        lo[rows] = lower / norms
