"""The arm's exact boxes at q: poses that follow the kinematics, and material-point
Jacobians that predict how a point fixed on the link moves."""

import numpy as np
import pytest

from planning.safety.link_boxes import LinkBoxes


def material_point(boxes, q, box, local):
    """World position of the point at ``local`` (box axes, m) of ``box`` at ``q``."""
    rotations, centres = boxes.poses(q, 0.0)
    return centres[box] + rotations[box] @ local


def test_frames_select_the_boxes(arm):
    assert [b.frame for b in LinkBoxes(arm, ("arm_link1", "arm_link2")).boxes] == ["arm_link1", "arm_link2"]
    assert len(LinkBoxes(arm)) > 2
    with pytest.raises(ValueError, match="no collision box"):
        LinkBoxes(arm, ("no_such_link",))


def test_point_jacobians_predict_a_material_points_motion(arm):
    boxes = LinkBoxes(arm)
    rng, eps = np.random.default_rng(7), 1e-6
    q = arm.q_home + rng.uniform(-0.3, 0.3, size=6)
    locals_ = [boxes.half_sizes[b] * rng.uniform(-1, 1, size=3) for b in range(len(boxes))]
    points = np.array([material_point(boxes, q, b, locals_[b]) for b in range(len(boxes))])
    jacobians = boxes.point_jacobians(np.arange(len(boxes)), points)
    single = [boxes.point_jacobian(b, points[b], {}) for b in range(len(boxes))]
    assert jacobians == pytest.approx(np.array(single))
    for v in rng.normal(size=(3, 6)):
        moved = np.array([material_point(boxes, q + eps * v, b, locals_[b]) for b in range(len(boxes))])
        boxes.poses(q, 0.0)
        assert np.einsum("bij,j->bi", jacobians, v) == pytest.approx((moved - points) / eps, abs=1e-4)
