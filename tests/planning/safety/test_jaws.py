"""The space between the finger pads: it spans the pads' inner faces, it
narrows as the gripper closes, and a finger there is in the jaws."""

import numpy as np
import pytest

from planning.safety.jaws import W_MIN, Jaws

FINGER = 0.006          # m: a fingertip's radius


def test_the_jaws_lie_between_the_pads_inner_faces(arm):
    jaws = Jaws(arm)
    q = arm.q_home
    for travel in (0.05, 0.02, 0.0):
        box = jaws.box(q, travel)
        rotations, centres = jaws.links.poses(q, travel)
        a, b = jaws._pads
        gap = np.linalg.norm(centres[a] - centres[b]) - 2 * jaws.links.half_sizes[a][1]   # between inner faces
        assert 2 * box.half_sizes[0][1] == pytest.approx(max(gap, 2 * W_MIN), abs=1e-6)   # the pads sit 0.24 mm apart in z
        assert box.centres[0] == pytest.approx(0.5 * (centres[a] + centres[b]))


def test_a_finger_between_the_pads_is_in_the_jaws_and_one_beside_them_is_not(arm):
    jaws = Jaws(arm)
    q, travel = arm.q_home, 0.04
    box = jaws.box(q, travel)
    centre, y_axis = box.centres[0], box.rotations[0][:, 1]
    inside = jaws.clearance(q, travel, centre[None], np.array([FINGER]))
    assert inside < 0
    outside = centre + (travel + 0.008 + 0.03) * y_axis            # past the pad, 3 cm out
    assert jaws.clearance(q, travel, outside[None], np.array([FINGER])) > 0.02
    assert jaws.clearance(q, travel, np.zeros((0, 3)), np.zeros(0)) == np.inf
