"""Own-arm clearance: the wrist and gripper keep clear of the same arm's
shoulder and upper arm, on the URDF's exact collision boxes.

The sphere table cannot do this: R1-Lite's home pose is tucked (the gripper
box 6.2 mm from the shoulder box), so spheres that cover the boxes already
overlap there.  Instead each pair (distal box D, proximal box P) of
``own_arm_pairs`` gets its exact signed distance d with witness points p_D,
p_P and unit normal n (from P towards D) from coal (GJK/EPA; the collision
library Pinocchio ships with).  The distance changes at

    d_dot = n^T (J_D(p_D) - J_P(p_P)) v,
    J_X(p) = J_X,lin - [p - o_X]_x J_X,ang

with J_X the LOCAL_WORLD_ALIGNED Jacobian of box X's link frame (origin o_X):
the velocity of the link's material point at p.  The row is the barrier of
``barrier.py`` on b = d - margin - barrier.margin:

    n^T (J_D - J_P) v >= -alpha(b),

relaxed to what the acceleration limit can reach, and scaled to a unit
gradient (the same half-space; OSQP converges on it as on the others).  A
pair whose distance the joints can hardly change (|gradient| < 1 mm/s per
rad/s) gets no row.  One row per pair, always (the QP's pattern is fixed); a
pair surely farther apart than ``influence`` is a free row this step and costs
no distance query.  "Surely": a lower bound on the distance, from D's centre to
box P less D's half-diagonal (tight for the long upper-arm box).  The finger pads slide with the
measured gripper opening (``StepState.finger_travel``).

The elbow link (``arm_link3``) is not paired: its box and the wrist boxes
(links 5, 6, the gripper) intersect by up to 3 cm in the expert's own grasp
poses, i.e. the URDF's boxes do not describe the elbow-wrist region, and a row
there would forbid the grasps the arm really makes.
"""

from dataclasses import dataclass

import coal
import numpy as np

from planning.robot_model import ArmModel
from planning.safety.config import OwnArmClearanceConfig
from planning.safety.constraints.base import NV, Constraint, StepContext, StepState, fill_unit_barrier_rows
from planning.safety.link_boxes import LinkBoxes, exact_box_distance
from planning.safety.sphere_cover import CollisionBox

# Box frames: the pads are expressed in the gripper frame (``urdf_collision_boxes``).
DISTAL_FRAMES = ("arm_link5", "arm_link6", "gripper_link")
PROXIMAL_FRAMES = ("arm_link1", "arm_link2")
MIN_GRADIENT = 1e-3      # m/s of distance rate per rad/s: rows below are left out


def own_arm_pairs(boxes: list[CollisionBox]) -> list[tuple[int, int]]:
    """(distal, proximal) indices into ``boxes``: every distal box with every proximal one."""
    return [(i, j) for i, d in enumerate(boxes) if d.frame in DISTAL_FRAMES
            for j, p in enumerate(boxes) if p.frame in PROXIMAL_FRAMES]


@dataclass
class PairDistance:
    distance: float
    point_distal: np.ndarray       # (3,) world
    point_proximal: np.ndarray     # (3,) world
    normal: np.ndarray             # (3,) unit, from the proximal box towards the distal one


class OwnArmClearance(Constraint):
    name = "own_arm_clearance"

    def __init__(self, arm: ArmModel, config: OwnArmClearanceConfig | None = None):
        self.config = config or OwnArmClearanceConfig()
        self.links = LinkBoxes(arm)
        self.boxes = self.links.boxes
        self.pairs = own_arm_pairs(self.boxes)
        if not self.pairs:
            raise ValueError(f"{self.name}: no distal/proximal box pairs in the {arm.side} arm's URDF")
        # The functors keep raw pointers to the shapes: the shapes must live as long.
        self._shapes = [coal.Box(*b.size) for b in self.boxes]
        self._functors = [coal.ComputeDistance(self._shapes[j], self._shapes[i]) for i, j in self.pairs]
        self._bounding_radius = np.array([0.5 * float(np.linalg.norm(b.size)) for b in self.boxes])
        self._distal = np.array([i for i, _ in self.pairs])
        self._proximal = np.array([j for _, j in self.pairs])
        self._half = self.links.half_sizes
        self._request = coal.DistanceRequest()
        self._cache = None
        super().__init__(len(self.pairs))

    def box_poses(self, q: np.ndarray, finger_travel: float) -> tuple[np.ndarray, np.ndarray]:
        """World rotations (B, 3, 3) and centres (B, 3) of every box at ``q`` (``LinkBoxes.poses``)."""
        return self.links.poses(q, finger_travel)

    def _transform(self, poses, box: int, cache: dict):
        if box not in cache:
            cache[box] = coal.Transform3s(np.array(poses[0][box]), np.array(poses[1][box]))
        return cache[box]

    def pair_distance(self, poses, row: int, transforms: dict | None = None) -> PairDistance:
        """Exact distance of pair ``row`` (coal: proximal box first, so its
        normal points from the proximal box towards the distal one)."""
        distal, proximal = self.pairs[row]
        transforms = {} if transforms is None else transforms
        distance, on_proximal, on_distal, normal = exact_box_distance(
            self._functors[row], self._transform(poses, proximal, transforms),
            self._transform(poses, distal, transforms), self._request, poses[1][proximal], poses[1][distal])
        return PairDistance(distance, on_distal, on_proximal, normal)

    def distances(self, q: np.ndarray, finger_travel: float) -> np.ndarray:
        """Exact signed distance of every pair (checks and tests)."""
        poses, transforms = self.box_poses(q, finger_travel), {}
        return np.array([self.pair_distance(poses, row, transforms).distance
                         for row in range(len(self.pairs))])

    def _rows(self, q: np.ndarray, finger_travel: float):
        """(rows, gradients (k, 6), distances) of the pairs near enough this step;
        the last answer is reused while q and the opening stay the same (an arm at rest)."""
        key = (q.tobytes(), float(finger_travel))
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        poses = self.box_poses(q, finger_travel)
        rows = np.flatnonzero(self.distance_lower_bounds(poses) <= self.config.influence)
        grads, distances, frame_jacobians, transforms = np.zeros((len(rows), NV)), np.zeros(len(rows)), {}, {}
        for k, row in enumerate(rows):
            i, j = self.pairs[row]
            pair = self.pair_distance(poses, row, transforms)
            grads[k] = pair.normal @ (self.links.point_jacobian(i, pair.point_distal, frame_jacobians)
                                      - self.links.point_jacobian(j, pair.point_proximal, frame_jacobians))
            distances[k] = pair.distance
        self._cache = (key, (rows, grads, distances))
        return rows, grads, distances

    def distance_lower_bounds(self, poses) -> np.ndarray:
        """Per pair: distance from the distal box's centre to the proximal box,
        less the distal box's half-diagonal (<= the boxes' distance)."""
        rotations, centres = poses
        offsets = centres[self._distal] - centres[self._proximal]
        local = np.einsum("kji,kj->ki", rotations[self._proximal], offsets)
        outside = np.abs(local) - self._half[self._proximal]
        return np.linalg.norm(np.maximum(outside, 0.0), axis=1) - self._bounding_radius[self._distal]

    def fill(self, state: StepState, context: StepContext, A, lo, hi):
        cfg = self.config
        self.relaxed = np.zeros(self.num_rows, dtype=bool)
        rows, grads, distances = self._rows(np.asarray(state.q, dtype=float), state.finger_travel)
        if not len(rows):
            return
        # A pair the joints can hardly move (a folded wrist at a singular pose)
        # would become a near-equality row that OSQP converges on slowly: left out.
        norms = np.linalg.norm(grads, axis=1)
        keep = norms >= MIN_GRADIENT
        if not keep.any():
            return
        fill_unit_barrier_rows(self, rows[keep], grads[keep], distances[keep], cfg.margin, cfg.barrier,
                               state, context, A, lo)
