"""The arm's exact URDF collision boxes at a joint configuration: their world
poses and the velocity Jacobian of any material point of a box's link.

For box X on link frame F (world origin o_F, LOCAL_WORLD_ALIGNED Jacobian
J_F = [J_lin; J_ang]) the material point at world position p moves at

    p_dot = J_X(p) v,    J_X(p) = J_lin - [p - o_F]_x J_ang,

which includes the link's rotation about the frame origin: a box corner sweeps
as the link turns, where a sphere's distance to a point would not change.
Used by ``own_arm_clearance`` (box against box) and ``human_link_clearance``
(box against the human's spheres).
"""

import coal
import numpy as np
import pinocchio as pin

from planning.robot_model import ArmModel
from planning.safety.sphere_cover import urdf_collision_boxes


class LinkBoxes:
    """The boxes of ``arm`` whose frame is in ``frames`` (all when None), own Pinocchio data."""

    def __init__(self, arm: ArmModel, frames: tuple[str, ...] | None = None):
        self.model = arm.model
        self.data = arm.model.createData()
        self.boxes = [b for b in urdf_collision_boxes(arm.side) if frames is None or b.frame in frames]
        if not self.boxes:
            raise ValueError(f"LinkBoxes: no collision box of the {arm.side} arm on frames {frames}")
        self.frame_ids = [self.model.getFrameId(f"{arm.side}_{b.frame}") for b in self.boxes]
        self._unique_frames = sorted(set(self.frame_ids))
        self._box_frame = np.array([self._unique_frames.index(f) for f in self.frame_ids])
        self._rotations = np.array([b.rotation for b in self.boxes])
        self._centres = np.array([b.centre for b in self.boxes])
        self._slides = np.array([b.slide for b in self.boxes])
        self.half_sizes = np.array([0.5 * b.size for b in self.boxes])

    def __len__(self) -> int:
        return len(self.boxes)

    def poses(self, q: np.ndarray, finger_travel: float) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (B, 3, 3) and centres (B, 3) of every box at ``q``
        (the kinematics and frame Jacobians of this data are then at ``q``)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        frames = np.array([self.data.oMf[f].homogeneous for f in self._unique_frames])[self._box_frame]
        rotations = frames[:, :3, :3] @ self._rotations
        centres = np.einsum("bij,bj->bi", frames[:, :3, :3],
                            self._centres + finger_travel * self._slides) + frames[:, :3, 3]
        return rotations, centres

    def point_jacobian(self, box: int, point: np.ndarray, frame_jacobians: dict) -> np.ndarray:
        """(3, 6): velocity of the material point ``point`` (world) of ``box``'s
        link (``point_jacobians`` for one point)."""
        return self.point_jacobians(np.array([box]), np.asarray(point)[None], frame_jacobians)[0]

    def point_jacobians(self, boxes: np.ndarray, points: np.ndarray,
                        frame_jacobians: dict | None = None) -> np.ndarray:
        """(R, 3, 6): J_X(p) of every (box, world point) pair, at the configuration
        of the last ``poses`` call; ``frame_jacobians`` may cache the frame
        Jacobians within one step."""
        cache = {} if frame_jacobians is None else frame_jacobians
        frames = [self.frame_ids[b] for b in np.asarray(boxes).tolist()]   # Pinocchio wants int indices
        for fid in set(frames) - cache.keys():
            cache[fid] = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
        jac = np.array([cache[f] for f in frames])                               # (R, 6, 6)
        r = points - np.array([self.data.oMf[f].translation for f in frames])    # (R, 3)
        return jac[:, :3] - np.cross(r[:, :, None], jac[:, 3:], axis=1)         # [r]_x J_ang, column by column


def exact_box_distance(functor, pose_1, pose_2, request, centre_1, centre_2):
    """coal's distance between two boxes (``functor`` = coal.ComputeDistance(box_1, box_2),
    poses coal.Transform3s): (distance, nearest point on box 1, on box 2, unit normal from
    box 1 towards box 2); a degenerate normal falls back to the centre line."""
    result = coal.DistanceResult()
    functor(pose_1, pose_2, request, result)
    normal = np.asarray(result.normal, dtype=float)
    norm = np.linalg.norm(normal)
    if not np.isfinite(norm) or norm < 1e-12:
        normal = np.asarray(centre_2, dtype=float) - np.asarray(centre_1, dtype=float)
        norm = np.linalg.norm(normal) or 1.0
    return (float(result.min_distance), np.asarray(result.getNearestPoint1(), dtype=float),
            np.asarray(result.getNearestPoint2(), dtype=float), normal / norm)

