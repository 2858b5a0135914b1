"""Collision spheres on the arm, gripper and held fruit, and their kinematics.

Each sphere is fixed in one frame of the Pinocchio ``ArmModel`` (frame names
without the ``right_``/``left_`` prefix).  For a sphere with offset ``o`` in
frame F (world pose R_F, p_F) the centre and its translational Jacobian are

    c = p_F + R_F o,        J_c = J_F,lin - [R_F o]_x J_F,ang

with J_F the frame Jacobian in LOCAL_WORLD_ALIGNED (velocity of F's origin,
world axes), so that c_dot = J_c v.

``evaluate`` computes all of them at once from the joint Jacobians in the
WORLD frame (one ``computeJointJacobians``): each sphere sits at a fixed
offset o_j = jMf o in its parent joint j, so c = p_j + R_j o_j and

    J_c = (J_lin - [c]_x J_ang) S_j

with J = [J_lin; J_ang] the world-frame spatial Jacobian columns of every
joint (velocity of the point at the world origin) and S_j the 0/1 mask of the
joints that support j.  The TCP is one more such point.

Groups: ``arm`` (links), ``gripper`` (gripper body, wrist camera, finger pads)
and ``fruit`` (the held object, centred at the TCP; its radius is set by the
filter's configuration and it only counts while an object is held).
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from planning.robot_model import GRIPPER_OPEN, ArmModel
from planning.safety.sphere_cover import (FINGER_STEP_TRAVEL, SphereSpec, choose_splits, cover_box,  # noqa: F401
                                          urdf_collision_boxes)

GROUPS = ("arm", "gripper", "fruit")


# Generated from the URDF's collision boxes (``planning.safety.sphere_cover``):
# the six arm links' boxes exactly covered by ``ARM_SPHERE_BUDGET`` spheres,
# split greedily; the gripper body split 2 x 2 x 1 (one sphere per side would
# reach 2.2 cm from the chest at the home pose, inside the self-clearance
# margin); the finger pads split 2 x 1 x 2 (tip overshoot 5 mm, so grasps near
# the table stay possible) and sliding with the finger travel.  The wrist
# camera (no collision box in the URDF) and the held fruit are added by hand.
ARM_SPHERE_BUDGET = 18            # spheres for the six arm links
GRIPPER_BODY_SPLITS = (2, 2, 1)
FINGER_PAD_SPLITS = (2, 1, 2)
EXTRA_SPHERES = (
    SphereSpec("wrist_camera", "gripper_link", (-0.015, 0.01, 0.075), 0.035, "gripper"),
    SphereSpec("fruit", "gripper_tcp", (0.0, 0.0, 0.0), 0.035, "fruit"),
)


def generated_sphere_table(side: str = "right", budget: int = ARM_SPHERE_BUDGET) -> tuple:
    """The sphere table covering ``side``'s URDF collision boxes (module docstring
    of ``sphere_cover``), plus ``EXTRA_SPHERES``."""

    boxes = urdf_collision_boxes(side)
    links = [b for b in boxes if not b.frame.startswith("gripper")]
    gripper = [b for b in boxes if b.frame.startswith("gripper") and not b.slide.any()]
    pads = [b for b in boxes if b.slide.any()]
    specs = []
    for box, splits in zip(links, choose_splits(links, budget)):
        specs += cover_box(box, splits, "arm")
    for box in gripper:
        specs += cover_box(box, GRIPPER_BODY_SPLITS, "gripper")
    for box in pads:
        specs += cover_box(box, FINGER_PAD_SPLITS, "gripper", radius_allowance=FINGER_STEP_TRAVEL)
    return tuple(specs) + EXTRA_SPHERES


ARM_SPHERES = generated_sphere_table()

# The hand-sized table used before issue 12 (under-covers the URDF boxes by up
# to 7 cm: ``sphere_cover.coverage_gaps``): the filter enforces ARM_SPHERES; the
# expert's planner keeps this one for its clearance heuristic (with the exact
# cover the open pads sit inside the chest margin at home and plans detour).
HAND_SIZED_SPHERES = (
    SphereSpec("upper_arm_1", "arm_link2", (-0.06, -0.03, 0.0), 0.055, "arm"),
    SphereSpec("upper_arm_2", "arm_link2", (-0.15, -0.03, 0.0), 0.055, "arm"),
    SphereSpec("upper_arm_3", "arm_link2", (-0.24, -0.03, 0.0), 0.055, "arm"),
    SphereSpec("elbow", "arm_link3", (0.0, -0.03, 0.03), 0.055, "arm"),
    SphereSpec("forearm_1", "arm_link3", (0.09, -0.03, 0.05), 0.05, "arm"),
    SphereSpec("forearm_2", "arm_link3", (0.17, -0.03, 0.07), 0.05, "arm"),
    SphereSpec("wrist_1", "arm_link4", (0.05, -0.03, 0.04), 0.05, "arm"),
    SphereSpec("wrist_2", "arm_link5", (0.0, 0.0, -0.04), 0.04, "arm"),
    SphereSpec("gripper_back", "gripper_link", (-0.055, 0.0, 0.0), 0.05, "gripper"),
    SphereSpec("gripper_front", "gripper_link", (-0.012, 0.0, 0.0), 0.05, "gripper"),
    SphereSpec("wrist_camera", "gripper_link", (-0.015, 0.01, 0.075), 0.035, "gripper"),
    SphereSpec("finger_pad_a", "gripper_tcp", (0.0, 0.03, 0.0), 0.025, "gripper"),
    SphereSpec("finger_pad_b", "gripper_tcp", (0.0, -0.03, 0.0), 0.025, "gripper"),
    SphereSpec("fruit", "gripper_tcp", (0.0, 0.0, 0.0), 0.035, "fruit"),
)


@dataclass
class SphereState:
    """Sphere centres (M, 3), radii (M,), Jacobians (M, 3, 6) and the TCP at one q."""

    centres: np.ndarray
    radii: np.ndarray
    jacobians: np.ndarray
    tcp_position: np.ndarray
    tcp_jacobian: np.ndarray        # (3, 6) translational


class RobotSpheres:
    """Evaluates the sphere table on an ``ArmModel`` (own Pinocchio data)."""

    def __init__(self, arm: ArmModel, specs=ARM_SPHERES, fruit_radius: float | None = None):
        self.arm = arm
        self.model = arm.model
        self.data = arm.model.createData()
        self.specs = tuple(specs)
        if not self.specs:
            raise ValueError("RobotSpheres: the sphere table is empty")
        for s in self.specs:
            if s.group not in GROUPS:
                raise ValueError(f"sphere {s.name!r}: unknown group {s.group!r} (expected one of {GROUPS})")
        self.names = tuple(s.name for s in self.specs)
        self.groups = np.array([s.group for s in self.specs])
        self.radii = np.array([fruit_radius if (s.group == "fruit" and fruit_radius is not None)
                               else s.radius for s in self.specs], dtype=float)
        self.offsets = np.array([s.offset for s in self.specs], dtype=float)
        frame_names = sorted({s.frame for s in self.specs}, key=[s.frame for s in self.specs].index)
        self.frame_ids = []
        for f in frame_names:
            full = f"{arm.side}_{f}"
            if not self.model.existFrame(full):
                raise ValueError(f"sphere table names frame {full!r}, which the arm model lacks")
            self.frame_ids.append(self.model.getFrameId(full))
        self.sphere_frame = np.array([frame_names.index(s.frame) for s in self.specs])
        self._point_frames(arm, frame_names)

    def __len__(self) -> int:
        return len(self.specs)

    def mask(self, *groups: str) -> np.ndarray:
        return np.isin(self.groups, groups)

    def evaluate(self, q: np.ndarray, finger_travel: float = GRIPPER_OPEN) -> SphereState:
        """Every sphere and the TCP at ``q``, finger spheres at ``finger_travel``
        (m per finger, half the gripper opening; the model's fingers are open)."""
        pin.computeJointJacobians(self.model, self.data, q)
        oMi = self.data.oMi
        poses = np.array([oMi[j].homogeneous for j in self._joints])             # (K, 4, 4)
        offsets = self._joint_offsets
        if self._slides is not None:
            offsets = offsets + float(finger_travel) * self._slides
        points = np.einsum("mij,mj->mi", poses[self._point_joint, :3], offsets)
        jac = self.data.J                                                        # (6, nv), WORLD
        # [c]_x J_ang for every point c: c (P, 3) times the (3, 3 nv) matrix
        # whose block j is eps_ijk J_ang[k].
        cross = (points @ (_CROSS_ROWS @ jac[3:]).reshape(3, -1)).reshape(len(points), 3, -1)
        jacobians = (jac[:3] - cross) * self._support[:, None, :]
        return SphereState(points[:-1], self.radii, jacobians[:-1], points[-1], jacobians[-1])

    def _point_frames(self, arm: ArmModel, frame_names: list[str]) -> None:
        """The spheres and the TCP as offsets in their parent joints' frames."""
        model = self.model
        frames = [model.frames[fid] for fid in self.frame_ids]
        tcp = model.frames[arm.tcp_frame]
        offsets = [frames[f].placement.act(o) for f, o in zip(self.sphere_frame, self.offsets)]
        offsets.append(tcp.placement.translation)
        slides = [frames[f].placement.rotation @ np.array(s.slide, dtype=float)
                  for f, s in zip(self.sphere_frame, self.specs)] + [np.zeros(3)]
        slides = np.hstack([np.array(slides), np.zeros((len(slides), 1))])
        self._slides = slides if np.any(slides) else None
        parents = [frames[f].parentJoint for f in self.sphere_frame] + [tcp.parentJoint]
        self._joints = sorted(set(parents))
        self._point_joint = np.array([self._joints.index(j) for j in parents])
        self._joint_offsets = np.hstack([np.array(offsets, dtype=float), np.ones((len(offsets), 1))])   # homogeneous
        support = np.zeros((len(parents), model.nv))
        for row, joint in enumerate(parents):
            for ancestor in model.supports[joint]:
                if ancestor > 0:
                    jmodel = model.joints[ancestor]
                    support[row, jmodel.idx_v:jmodel.idx_v + jmodel.nv] = 1.0
        self._support = support


# eps[i, j, k]: (a x b)_i = eps_ijk a_j b_k;  _CROSS_ROWS[(j, i), k] = eps[i, j, k]
_LEVI_CIVITA = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[_i, _j, _k], _LEVI_CIVITA[_i, _k, _j] = 1.0, -1.0
_CROSS_ROWS = np.ascontiguousarray(np.einsum("ijk->jik", _LEVI_CIVITA).reshape(9, 3))


def resampled_spheres(count: int, specs=ARM_SPHERES) -> tuple[SphereSpec, ...]:
    """A table of ``count`` spheres spread over the same frames (benchmarks only).

    Keeps the gripper and fruit spheres and fills the rest with copies of the
    arm spheres, shrunk and shifted slightly, cycling over the arm spheres.
    """
    fixed = [s for s in specs if s.group != "arm"]
    arm = [s for s in specs if s.group == "arm"]
    if count < len(fixed) + 1:
        raise ValueError(f"resampled_spheres: need at least {len(fixed) + 1} spheres, got {count}")
    extra = []
    for i in range(count - len(fixed)):
        base = arm[i % len(arm)]
        shift = 0.01 * (i // len(arm))
        extra.append(SphereSpec(f"{base.name}_{i}", base.frame,
                                (base.offset[0] + shift, base.offset[1], base.offset[2]),
                                base.radius * 0.9, "arm"))
    return tuple(extra + fixed)
