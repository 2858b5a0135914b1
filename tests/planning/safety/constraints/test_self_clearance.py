import numpy as np
import pytest

from planning.robot_model import ArmModel
from planning.safety import FilterInputs, HumanPoints, PalmState, SafetyFilter, SafetyFilterConfig
from planning.safety.constraints.base import StepState
from planning.safety.constraints.self_clearance import SelfClearance, body_boxes


def self_only(arm):
    cfg = SafetyFilterConfig()
    for name in ("table_clearance", "human_clearance", "above_palm", "speed_separation"):
        getattr(cfg, name).enabled = False
    return SafetyFilter(arm, cfg)


def cartesian_command(arm, q, velocity):
    v = np.linalg.pinv(arm.frame_jacobian(q)[:3]) @ velocity
    return np.concatenate([q, v, np.zeros(6)])


def clearance(filt, q):
    c = next(c for c in filt.constraints if isinstance(c, SelfClearance))
    state = StepState(q, np.zeros(6), 0.01, filt.arm.limits, filt.spheres.evaluate(q, filt.finger_travel(0.0)), filt.spheres.groups)
    counted = filt.spheres.groups[c._pair_sphere] != "fruit"       # nothing is held
    return c.clearances(state)[0][counted].min()


def test_boxes_are_the_urdf_chest_and_head_on_the_locked_torso(arm):
    chest, head = body_boxes(arm)
    torso = arm.frame_pose(arm.q_home, "torso_link3")
    assert chest.centre == pytest.approx(torso.act(np.array([0, 0, 0.22])))
    assert head.half_size == pytest.approx([0.08, 0.10, 0.08])
    assert chest.rotation == pytest.approx(torso.rotation)


def test_away_from_the_body_it_does_not_bind(arm):
    filt = self_only(arm)
    filt.reset(arm.q_home)
    q = arm.q_home
    out = filt.step(FilterInputs(cartesian_command(arm, q, [0.1, -0.1, 0]), np.r_[q, np.zeros(6)]))
    assert "self_clearance" not in out.diagnostics.active


def test_driving_the_gripper_into_the_chest_stops_at_the_margin(arm):
    filt = self_only(arm)
    filt.reset(arm.q_home)
    margin = filt.config.self_clearance.margin
    chest = body_boxes(arm)[0].centre
    active = set()
    for _ in range(200):
        q = filt.memory.q
        tcp = arm.tcp_pose(q).translation
        direction = (chest - tcp) / np.linalg.norm(chest - tcp)
        out = filt.step(FilterInputs(cartesian_command(arm, q, 0.4 * direction), np.concatenate([q, filt.memory.v])))
        assert clearance(filt, out.q_next) >= margin
        active.update(out.diagnostics.active)
    assert "self_clearance" in active
    assert clearance(filt, filt.memory.q) < margin + 0.02
