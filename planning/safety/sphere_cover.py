"""Collision spheres generated from the URDF's collision boxes, and their coverage.

The independent safety checker judges the robot by the URDF's collision boxes;
the filter keeps its spheres clear.  The filter's promise carries over to the
boxes only if every box lies inside the union of the spheres, so the arm's
sphere table is generated from the boxes:

Exact cover of one box.  Split the box (size e = (e_x, e_y, e_z)) into
n_x x n_y x n_z equal cells of size e / n.  A point p of a cell with centre c
satisfies |p - c| <= |e / n| / 2 (the cell's half-diagonal), so the sphere at
c with radius r = |e / n| / 2 contains the cell, and the spheres of all cells
contain the box.  The cover's overshoot, how far a sphere reaches beyond the
box's thinnest half-extent, is r - min(e) / 2.

Splits.  ``choose_splits`` starts from one cell per box and, while the sphere
budget lasts, splits the box with the largest overshoot along the axis that
lowers its radius most per added sphere (a greedy trade of rows in the QP
for a tighter model).

Fingers.  A finger pad slides along its prismatic joint's axis a with the
finger's travel w (half the gripper opening, 0 closed): its box centre in the
gripper frame is o_joint + w a + R_joint o_box.  Its spheres are written at
w = 0 with ``slide = a`` (``SphereSpec.slide``), and ``RobotSpheres`` places
them at o + w a for the travel it is given; the radius carries
``FINGER_STEP_TRAVEL``, the most a finger moves in one control step.

Coverage measure (``coverage_gaps``).  Points sampled on every box's surface
(a grid on each face) are placed in the world with the box's link pose at
configuration q; a point's gap is min_i (|p - c_i| - r_i) over the spheres
at q (> 0: outside every sphere).  The box's gap is the largest over its
points and over the configurations tried.

Drake-free: the URDF is read with the standard library's XML parser.
"""

from __future__ import annotations

import itertools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planning.robot_model import URDF_PATH

FINGER_STEP_TRAVEL = 0.003      # m: a finger moves at most 0.25 m/s (URDF) x 0.01 s per step, rounded up
FINGER_JOINTS = ("gripper_finger_joint1", "gripper_finger_joint2")


@dataclass(frozen=True)
class SphereSpec:
    name: str
    frame: str                                 # e.g. "arm_link2", "gripper_tcp"
    offset: tuple[float, float, float]         # in the frame, m
    radius: float                              # m
    group: str
    slide: tuple[float, float, float] = (0.0, 0.0, 0.0)   # in the frame: the centre is offset + w slide


@dataclass(frozen=True)
class CollisionBox:
    """One URDF collision box in the frame ``frame`` (without the side prefix)."""

    name: str
    frame: str
    centre: np.ndarray        # (3,) in the frame
    rotation: np.ndarray      # (3, 3) box axes in the frame
    size: np.ndarray          # (3,) full extents
    slide: np.ndarray         # (3,) direction the box moves with the finger travel (zero if fixed)


def rpy_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(element) -> tuple[np.ndarray, np.ndarray]:
    origin = element.find("origin") if element is not None else None
    if origin is None:
        return np.zeros(3), np.eye(3)
    xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
    return xyz, rpy_matrix([float(v) for v in origin.get("rpy", "0 0 0").split()])


def urdf_collision_boxes(side: str = "right", urdf_path: Path = URDF_PATH) -> list[CollisionBox]:
    """The collision boxes of the arm's links (``{side}_arm_link1..6``), the
    gripper body, and the finger pads (re-expressed in the gripper frame at
    travel 0, with their slide direction).  Other shapes are refused."""
    root = ET.parse(urdf_path).getroot()
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}
    prefix = f"{side}_"
    boxes = []
    for link in root.findall("link"):
        name = link.get("name")
        if not (name.startswith(prefix + "arm_link") or name.startswith(prefix + "gripper")):
            continue
        frame, to_frame, slide = _box_frame(name[len(prefix):], joints.get(name), prefix)
        for k, collision in enumerate(link.findall("collision")):
            geometry = collision.find("geometry")[0]
            if geometry.tag != "box":
                raise ValueError(f"{urdf_path}: link {name} collision {k} is a {geometry.tag}, "
                                 f"expected a box")
            xyz, rot = _origin(collision)
            centre = to_frame[0] @ xyz + to_frame[1]
            boxes.append(CollisionBox(collision.get("name") or f"{name}_{k}", frame, centre,
                                      to_frame[0] @ rot,
                                      np.array([float(v) for v in geometry.get("size").split()]), slide))
    return boxes


def _box_frame(link: str, joint, prefix: str):
    """(frame, (R, p) from the link to that frame, slide): a finger link is
    expressed in its parent (the gripper), at travel 0."""
    if joint is None or joint.get("name")[len(prefix):] not in FINGER_JOINTS:
        return link, (np.eye(3), np.zeros(3)), np.zeros(3)
    xyz, rot = _origin(joint)
    axis = np.array([float(v) for v in joint.find("axis").get("xyz").split()])
    sign = 1.0 if float(joint.find("limit").get("upper")) > 0 else -1.0   # joint2 opens towards -axis
    return joint.find("parent").get("link")[len(prefix):], (rot, xyz), sign * (rot @ axis)


def cover_box(box: CollisionBox, splits, group: str, radius_allowance: float = 0.0) -> list:
    """The exact cover of ``box`` by ``splits`` = (n_x, n_y, n_z) cells (module docstring)."""
    splits = np.asarray(splits, dtype=int)
    cell = box.size / splits
    radius = 0.5 * float(np.linalg.norm(cell)) + radius_allowance
    specs = []
    for k, index in enumerate(itertools.product(*(range(n) for n in splits))):
        local = (np.array(index) + 0.5) * cell - box.size / 2
        centre = box.centre + box.rotation @ local
        specs.append(SphereSpec(f"{box.name}_{k}", box.frame, tuple(float(v) for v in centre),
                                radius, group, tuple(float(v) for v in box.slide)))
    return specs


def cover_radius(size, splits) -> float:
    return 0.5 * float(np.linalg.norm(np.asarray(size) / np.asarray(splits)))


def choose_splits(boxes: list[CollisionBox], budget: int) -> list[tuple[int, int, int]]:
    """Greedy splits, at most ``budget`` spheres in all (module docstring)."""
    splits = [[1, 1, 1] for _ in boxes]
    if budget < len(boxes):
        raise ValueError(f"choose_splits: a budget of {budget} spheres cannot cover {len(boxes)} boxes")

    def overshoot(i):
        return cover_radius(boxes[i].size, splits[i]) - boxes[i].size.min() / 2

    while True:
        worst = max(range(len(boxes)), key=overshoot)
        size, now = boxes[worst].size, splits[worst]
        options = []
        for axis in range(3):
            more = list(now)
            more[axis] += 1
            added = np.prod(more) - np.prod(now)
            options.append(((cover_radius(size, now) - cover_radius(size, more)) / added, added, more))
        _, added, more = max(options, key=lambda o: o[0])
        if sum(int(np.prod(s)) for s in splits) + added > budget:
            return [tuple(s) for s in splits]
        splits[worst] = more


def box_surface_points(box: CollisionBox, spacing: float = 0.005) -> np.ndarray:
    """A grid of points on the box's six faces (box frame -> the box's frame), (P, 3)."""
    half = box.size / 2
    points = []
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        grids = [np.linspace(-half[a], half[a], max(2, int(np.ceil(box.size[a] / spacing)) + 1))
                 for a in others]
        u, v = np.meshgrid(*grids, indexing="ij")
        for sign in (-1.0, 1.0):
            face = np.zeros((u.size, 3))
            face[:, axis] = sign * half[axis]
            face[:, others[0]], face[:, others[1]] = u.ravel(), v.ravel()
            points.append(face)
    return box.centre + np.vstack(points) @ box.rotation.T


def coverage_gaps(spheres, boxes: list[CollisionBox], configurations, finger_travel: float,
                  spacing: float = 0.005) -> dict:
    """{box name: largest gap in m} of ``spheres`` (a ``RobotSpheres``) over the
    configurations (module docstring); the pads sit at ``finger_travel``."""
    model, data = spheres.model, spheres.model.createData()
    import pinocchio as pin

    frame_ids = {b.frame: model.getFrameId(f"{spheres.arm.side}_{b.frame}") for b in boxes}
    local = {b.name: box_surface_points(b, spacing) + finger_travel * b.slide for b in boxes}
    gaps = dict.fromkeys(local, -np.inf)
    for q in configurations:
        state = spheres.evaluate(q, finger_travel)
        pin.framesForwardKinematics(model, data, q)
        for b in boxes:
            pose = data.oMf[frame_ids[b.frame]]
            world = local[b.name] @ pose.rotation.T + pose.translation
            diff = world[:, None, :] - state.centres[None]
            gap = np.min(np.linalg.norm(diff, axis=2) - state.radii[None], axis=1)
            gaps[b.name] = max(gaps[b.name], float(gap.max()))
    return gaps
