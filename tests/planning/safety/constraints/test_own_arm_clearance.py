"""Own-arm clearance: exact box distances (coal), their gradient, and the filter
keeping the gripper off its own shoulder and upper arm."""

import numpy as np
import pytest

from safety_helpers import isolated_filter

from planning.robot_model import GRIPPER_OPEN
from planning.safety import FilterInputs
from planning.safety.constraints.own_arm_clearance import OwnArmClearance, own_arm_pairs
from planning.safety.sphere_cover import urdf_collision_boxes

GRIPPER_SHOULDER = "right_gripper_link|right_arm_link1"


def pair_names(c):
    return [f"{c.boxes[i].name}|{c.boxes[j].name}" for i, j in c.pairs]


def only_own_arm(arm, enabled=True):
    return isolated_filter(arm, keep=("own_arm_clearance",) if enabled else ())


def test_pairs_are_wrist_and_gripper_against_shoulder_and_upper_arm():
    boxes = urdf_collision_boxes("right")
    pairs = {(boxes[i].frame, boxes[j].frame) for i, j in own_arm_pairs(boxes)}
    assert ("gripper_link", "arm_link1") in pairs and ("arm_link5", "arm_link2") in pairs
    assert not any(p in ("arm_link3", "arm_link4") for _, p in pairs)      # the elbow is not paired
    assert not any(d in ("arm_link1", "arm_link2", "arm_link3", "arm_link4") for d, _ in pairs)


def test_home_is_clear_by_more_than_the_margin(arm):
    c = OwnArmClearance(arm)
    d = c.distances(arm.q_home, GRIPPER_OPEN)
    assert d.min() > c.config.margin + c.config.barrier.margin
    assert d[pair_names(c).index(GRIPPER_SHOULDER)] == pytest.approx(0.0062, abs=1e-3)


def test_lower_bounds_never_exceed_the_exact_distance_of_separated_pairs(arm):
    c = OwnArmClearance(arm)
    rng = np.random.default_rng(3)
    for _ in range(100):
        q = rng.uniform(arm.limits.q_min, arm.limits.q_max)
        bounds = c.distance_lower_bounds(c.box_poses(q, 0.02))
        exact = c.distances(q, 0.02)
        assert np.all(bounds[bounds > 0] <= exact[bounds > 0] + 1e-9)


def test_row_gradient_is_the_distance_rate(arm):
    c = OwnArmClearance(arm)
    rng = np.random.default_rng(1)
    q = arm.q_home + rng.normal(0, 0.05, 6)
    rows, grads, distances = c._rows(q, GRIPPER_OPEN)
    assert len(rows) > 0
    v = rng.normal(0, 1, 6)
    h = 1e-6
    plus, minus = c.distances(q + h * v, GRIPPER_OPEN), c.distances(q - h * v, GRIPPER_OPEN)
    rate = (plus - minus)[rows] / (2 * h)
    assert grads @ v == pytest.approx(rate, rel=1e-3, abs=1e-6)
    assert distances == pytest.approx(c.distances(q, GRIPPER_OPEN)[rows])


def fold_into_shoulder(arm, filt, steps=150):
    """Command the joint velocity that closes the gripper-shoulder gap fastest;
    return the smallest exact distance of that pair over the run."""
    probe = OwnArmClearance(arm)
    row = pair_names(probe).index(GRIPPER_SHOULDER)
    filt.reset(arm.q_home)
    smallest = np.inf
    for _ in range(steps):
        q = filt.memory.q
        poses = probe.box_poses(q, GRIPPER_OPEN)
        pair = probe.pair_distance(poses, row)
        i, j = probe.pairs[row]
        jacobians = {}
        grad = pair.normal @ (probe.links.point_jacobian(i, pair.point_distal, jacobians)
                              - probe.links.point_jacobian(j, pair.point_proximal, jacobians))
        v = -0.6 * grad / np.linalg.norm(grad)
        out = filt.step(FilterInputs(np.concatenate([q, v, np.zeros(6)]),
                                     np.concatenate([q, filt.memory.v]), gripper_state=2 * GRIPPER_OPEN))
        smallest = min(smallest, probe.distances(out.q_next, GRIPPER_OPEN)[row])
    return smallest


def test_the_filter_keeps_the_gripper_off_its_own_shoulder(arm):
    filt = only_own_arm(arm)
    cfg = filt.config.own_arm_clearance
    assert fold_into_shoulder(arm, filt) >= cfg.margin - 1e-4


def test_without_the_rows_the_same_command_drives_it_in(arm):
    assert fold_into_shoulder(arm, only_own_arm(arm, enabled=False)) < 0.0
