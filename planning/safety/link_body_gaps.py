"""Exact gaps between the arm's link boxes and the robot's fixed body boxes.

Every pair (box X of an arm link, body box C of ``self_clearance.BODY_BOXES``:
the chest and the head, fixed with the locked torso) has the exact signed
distance d from coal, with the witness point p_X on X and the unit normal n
from C towards X.  C does not move, so the gap changes at

    d_dot = n^T J_X(p_X) v

(J_X: ``LinkBoxes.point_jacobian``, the velocity of the link's material point
at p_X).  Used by ``constraints.pinch_guard`` (gaps a person is in must not
close) and ``constraints.arm_body_clearance`` (the forearm keeps off the chest).
"""

import coal
import numpy as np

from planning.robot_model import ArmModel
from planning.safety.constraints.self_clearance import body_boxes
from planning.safety.geometry import BoxStack, spheres_boxes_clearance
from planning.safety.link_boxes import LinkBoxes, exact_box_distance


class LinkBodyGaps:
    """The boxes of ``arm`` on ``frames`` against the chest and head boxes."""

    def __init__(self, arm: ArmModel, frames):
        self.links = LinkBoxes(arm, tuple(frames))
        self.bodies = BoxStack.of(body_boxes(arm))
        self.num_bodies = len(self.bodies.centres)
        # The functors keep raw pointers to the shapes: the shapes must live as long.
        self._link_shapes = [coal.Box(*(2.0 * h)) for h in self.links.half_sizes]
        self._body_shapes = [coal.Box(*(2.0 * h)) for h in self.bodies.half_sizes]
        self._body_poses = [coal.Transform3s(R, c) for R, c in zip(self.bodies.rotations, self.bodies.centres)]
        self._functors = [[coal.ComputeDistance(body, link) for body in self._body_shapes]
                          for link in self._link_shapes]
        self._half_diagonals = np.linalg.norm(self.links.half_sizes, axis=1)
        self._request = coal.DistanceRequest()

    @property
    def num_pairs(self) -> int:
        return len(self.links) * self.num_bodies

    def poses(self, q: np.ndarray, finger_travel: float):
        """World rotations and centres of the link boxes at ``q`` (``LinkBoxes.poses``)."""
        return self.links.poses(np.asarray(q, dtype=float), finger_travel)

    def gap(self, poses, link: int, body: int) -> tuple[float, np.ndarray, np.ndarray]:
        """(distance, witness point on the link box, unit normal from the body box to the link box)."""
        rotations, centres = poses
        distance, _, on_link, normal = exact_box_distance(
            self._functors[link][body], self._body_poses[body],
            coal.Transform3s(np.array(rotations[link]), np.array(centres[link])), self._request,
            self.bodies.centres[body], centres[link])
        return distance, on_link, normal

    def gradient(self, poses, link: int, body: int, frame_jacobians: dict) -> tuple[float, np.ndarray]:
        """(d, g) with d_dot = g . v (module docstring)."""
        distance, witness, normal = self.gap(poses, link, body)
        return distance, normal @ self.links.point_jacobian(link, witness, frame_jacobians)

    def lower_bounds(self, poses) -> np.ndarray:
        """(links, bodies): the distance from each link box's centre to each body box
        less the link box's half-diagonal, a bound below the exact gap (no coal query)."""
        _, centres = poses
        return spheres_boxes_clearance(centres, self._half_diagonals, self.bodies)[0].T
