"""The generated sphere table covers the URDF's collision boxes (what the
independent closed-loop checker measures), and the coverage measure sees a
gap in the hand-sized table it replaced."""

import numpy as np
import pytest

from planning.robot_model import ArmModel
from planning.safety.sphere_cover import (box_surface_points, choose_splits, cover_box, coverage_gaps,
                                          urdf_collision_boxes)
from planning.safety.spheres import ARM_SPHERES, HAND_SIZED_SPHERES, RobotSpheres


@pytest.fixture(scope="module")
def arm():
    return ArmModel("right")


@pytest.fixture(scope="module")
def boxes():
    return urdf_collision_boxes("right")


def _configurations(arm, count=4, seed=0):
    rng = np.random.default_rng(seed)
    return [arm.q_home] + [rng.uniform(arm.limits.q_min, arm.limits.q_max) for _ in range(count)]


def test_urdf_boxes_are_the_arm_gripper_and_sliding_pads(boxes):
    names = {b.name for b in boxes}
    assert {f"right_arm_link{i}" for i in range(1, 7)} | {"right_gripper_link"} <= names
    pads = [b for b in boxes if b.slide.any()]
    assert len(pads) == 2 and all(b.frame == "gripper_link" for b in pads)
    assert pads[0].slide @ pads[1].slide == pytest.approx(-1.0)      # the fingers open apart


@pytest.mark.parametrize("travel", [0.0, 0.025, 0.05])
def test_generated_table_covers_every_box_at_any_finger_travel(arm, boxes, travel):
    body = RobotSpheres(arm, [s for s in ARM_SPHERES if s.group != "fruit"])
    gaps = coverage_gaps(body, boxes, _configurations(arm), travel, spacing=0.01)
    assert max(gaps.values()) <= 1e-9, gaps


def test_coverage_measure_finds_the_hand_sized_tables_gap(arm, boxes):
    body = RobotSpheres(arm, [s for s in HAND_SIZED_SPHERES if s.group != "fruit"])
    gaps = coverage_gaps(body, boxes, _configurations(arm, 1), 0.05, spacing=0.01)
    assert gaps["right_arm_link3"] > 0.03 and gaps["right_arm_link1"] > 0.05


def test_cover_box_spheres_contain_every_surface_point(boxes):
    box = boxes[2]
    specs = cover_box(box, (3, 1, 2), "arm")
    centres = np.array([s.offset for s in specs])
    points = box_surface_points(box, 0.004)
    gap = np.min(np.linalg.norm(points[:, None] - centres[None], axis=2) - specs[0].radius, axis=1)
    assert len(specs) == 6 and gap.max() <= 1e-12
    # and they are tight: some corner lies on a sphere
    assert gap.max() > -1e-9


def test_choose_splits_keeps_the_budget_and_refuses_too_small_a_one(boxes):
    fixed = [b for b in boxes if not b.slide.any()]
    splits = choose_splits(fixed, 20)
    assert sum(int(np.prod(s)) for s in splits) <= 20
    with pytest.raises(ValueError, match="budget"):
        choose_splits(fixed, 3)
