"""Arm-body clearance: exact forearm/wrist-to-chest gaps (coal), their rate, and
the filter keeping the forearm off the chest."""

import numpy as np
import pytest

from safety_helpers import isolated_filter

from planning.robot_model import GRIPPER_OPEN
from planning.safety import FilterInputs
from planning.safety.constraints.arm_body_clearance import ArmBodyClearance

CHEST = 0          # body box order of self_clearance.BODY_BOXES
FOREARM = 0        # arm_link4, the first frame of the default config


def test_home_is_far_clear_of_the_chest_and_head(arm):
    c = ArmBodyClearance(arm)
    d = c.distances(arm.q_home)
    assert d.shape == (3, 2) and d.min() > 0.06          # 67 mm: the forearm at home


def test_lower_bounds_never_exceed_the_exact_gap_of_separated_pairs(arm):
    c = ArmBodyClearance(arm)
    rng = np.random.default_rng(3)
    for _ in range(100):
        q = rng.uniform(arm.limits.q_min, arm.limits.q_max)
        bounds = c.gaps.lower_bounds(c.gaps.poses(q, 0.0))
        exact = c.distances(q)
        assert np.all(bounds[bounds > 0] <= exact[bounds > 0] + 1e-9)


def closing_direction(c, q):
    """The unit joint velocity closing the forearm-chest gap fastest, and the gap."""
    poses = c.gaps.poses(q, 0.0)
    distance, grad = c.gaps.gradient(poses, FOREARM, CHEST, {})
    return -grad / np.linalg.norm(grad), distance


def test_the_gap_gradient_is_its_rate(arm):
    c = ArmBodyClearance(arm)
    rng = np.random.default_rng(1)
    q = arm.q_home + rng.normal(0, 0.05, 6)
    _, grad = c.gaps.gradient(c.gaps.poses(q, 0.0), FOREARM, CHEST, {})
    v, h = rng.normal(0, 1, 6), 1e-6
    rate = (c.distances(q + h * v) - c.distances(q - h * v))[FOREARM, CHEST] / (2 * h)
    assert grad @ v == pytest.approx(rate, rel=1e-3, abs=1e-6)


def drive_into_chest(arm, filt, steps=200):
    """Command 0.6 rad/s along the forearm-chest closing direction; return the
    smallest exact gap over the run."""
    probe = ArmBodyClearance(arm)
    filt.reset(arm.q_home)
    smallest = np.inf
    for _ in range(steps):
        q = filt.memory.q
        v = 0.6 * closing_direction(probe, q)[0]
        out = filt.step(FilterInputs(np.concatenate([q, v, np.zeros(6)]),
                                     np.concatenate([q, filt.memory.v]), gripper_state=2 * GRIPPER_OPEN))
        smallest = min(smallest, probe.distances(out.q_next)[FOREARM, CHEST])
    return smallest


def test_the_filter_keeps_the_forearm_off_the_chest(arm):
    filt = isolated_filter(arm, keep=("arm_body_clearance",))
    assert drive_into_chest(arm, filt) >= filt.config.arm_body_clearance.margin - 1e-4


def test_without_the_rows_the_same_command_drives_it_in(arm):
    assert drive_into_chest(arm, isolated_filter(arm)) < 0.0
