"""Collision spheres on the arm, gripper and held fruit, and their kinematics.

Each sphere is fixed in one frame of the Pinocchio ``ArmModel`` (frame names
without the ``right_``/``left_`` prefix).  For a sphere with offset ``o`` in
frame F (world pose R_F, p_F) the centre and its translational Jacobian are

    c = p_F + R_F o,        J_c = J_F,lin - [R_F o]_x J_F,ang

with J_F the frame Jacobian in LOCAL_WORLD_ALIGNED (velocity of F's origin,
world axes), so that c_dot = J_c v.

Groups: ``arm`` (links), ``gripper`` (gripper body, wrist camera, finger pads)
and ``fruit`` (the held object, centred at the TCP; its radius is set by the
filter's configuration and it only counts while an object is held).
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from planning.robot_model import ArmModel

GROUPS = ("arm", "gripper", "fruit")


@dataclass(frozen=True)
class SphereSpec:
    name: str
    frame: str                                 # e.g. "arm_link2", "gripper_tcp"
    offset: tuple[float, float, float]         # in the frame, m
    radius: float                              # m
    group: str


# Sized from the link extents in r1_lite_facts.yaml (the links' y extent is
# centred near -0.03 m in their frames).
ARM_SPHERES = (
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


def _skew(v: np.ndarray) -> np.ndarray:
    """Stacked skew matrices [v]_x for v of shape (M, 3) -> (M, 3, 3)."""
    s = np.zeros(v.shape[:-1] + (3, 3))
    s[..., 0, 1], s[..., 0, 2] = -v[..., 2], v[..., 1]
    s[..., 1, 0], s[..., 1, 2] = v[..., 2], -v[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -v[..., 1], v[..., 0]
    return s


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

    def __len__(self) -> int:
        return len(self.specs)

    def mask(self, *groups: str) -> np.ndarray:
        return np.isin(self.groups, groups)

    def evaluate(self, q: np.ndarray) -> SphereState:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        positions, rotations, jacs = [], [], []
        for fid in self.frame_ids:
            placement = self.data.oMf[fid]
            positions.append(placement.translation)
            rotations.append(placement.rotation)
            jacs.append(pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED))
        positions, rotations, jacs = np.array(positions), np.array(rotations), np.array(jacs)
        idx = self.sphere_frame
        arm_vectors = np.einsum("mij,mj->mi", rotations[idx], self.offsets)
        centres = positions[idx] + arm_vectors
        jacobians = jacs[idx, :3, :] - _skew(arm_vectors) @ jacs[idx, 3:, :]
        tcp = self.data.oMf[self.arm.tcp_frame]
        tcp_jac = pin.getFrameJacobian(self.model, self.data, self.arm.tcp_frame, pin.LOCAL_WORLD_ALIGNED)[:3]
        return SphereState(centres, self.radii, jacobians, tcp.translation.copy(), tcp_jac)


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
