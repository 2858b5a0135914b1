"""The filter against a moving human: anticipated (inflated) human spheres,
the low-passed velocity estimate, yielding to a push, sliding finger pads."""

import dataclasses as dc

import numpy as np
import pytest

from planning.safety import FilterInputs, FilterMemory, HumanPoints, PalmState, SafetyFilter, SafetyFilterConfig
from planning.safety.constraints.human_clearance import anticipated_radii, look_ahead_time
from planning.safety.inputs import capsule_points

DT = 0.01


def clearance_only(arm, anticipate=True, **filter_changes):
    cfg = SafetyFilterConfig(**filter_changes)
    for name in ("table_clearance", "self_clearance", "above_palm", "speed_separation"):
        getattr(cfg, name).enabled = False
    cfg.human_clearance.anticipate = anticipate
    return SafetyFilter(arm, cfg)


def hold(q):
    return np.concatenate([q, np.zeros(12)])


def step_context(filt, q, v, human):
    memory = FilterMemory(np.array(q, float), np.array(v, float), 0.1, True, human.points, 0.0,
                          human.velocities)
    return filt.build_step(memory, FilterInputs(hold(q), np.r_[q, v], 0.1, 0.1, human), human, PalmState())


def test_human_spheres_grow_by_speed_times_the_stopping_time_plus_a_period(arm):
    filt = clearance_only(arm)
    v = np.array([0.8, 0.0, -0.4, 0.0, 0.0, 0.0])
    human = HumanPoints(np.array([[1.0, 0.0, 1.0], [1.2, 0.0, 1.0]]), np.array([0.02, 0.03]), True, 0.0,
                        np.array([[0.0, 0.6, 0.0], [0.0, 0.0, 0.0]]))
    state, context = step_context(filt, arm.q_home, v, human)
    t = 0.8 / filt.arm.limits.a_max[0] + DT
    assert look_ahead_time(state) == pytest.approx(t)
    assert anticipated_radii(state, context) == pytest.approx([0.02 + 0.6 * t, 0.03])
    context.anticipate = False
    assert anticipated_radii(state, context) == pytest.approx([0.02, 0.03])


def run_at_a_hand_coming_closer(arm, anticipate):
    """The arm driven towards a hand that itself moves towards the arm at 0.3 m/s
    (velocities given); returns the smallest clearance to the un-inflated hand."""
    filt = clearance_only(arm, anticipate)
    filt.reset(arm.q_home)
    tcp = arm.tcp_pose(arm.q_home).translation
    hand, velocity = tcp + np.array([0.35, 0.0, 0.0]), np.array([-0.3, 0.0, 0.0])
    closest = np.inf
    for k in range(60):
        point = hand + velocity * k * DT
        human = HumanPoints(point[None], np.array([0.02]), True, k * DT, velocity[None])
        q = filt.memory.q
        towards = np.linalg.pinv(arm.frame_jacobian(q)[:3]) @ np.array([0.3, 0.0, 0.0])
        filt.step(FilterInputs(np.r_[q, towards, np.zeros(6)], np.r_[q, filt.memory.v], 0.1, 0.1, human))
        s = filt.spheres.evaluate(filt.memory.q)
        body = filt.spheres.groups != "fruit"
        closest = min(closest, float(np.min(np.linalg.norm(s.centres[body] - point, axis=1)
                                            - s.radii[body] - 0.02)))
    return closest


def test_anticipation_keeps_more_room_from_an_approaching_hand(arm):
    with_it, without = run_at_a_hand_coming_closer(arm, True), run_at_a_hand_coming_closer(arm, False)
    d_min = SafetyFilterConfig().human_clearance.d_min
    assert with_it > without + 0.005 and with_it > d_min - 0.005


def test_the_velocity_estimate_is_a_first_order_low_pass(arm):
    filt = clearance_only(arm, human_velocity_time_constant=0.01)
    memory = FilterMemory(arm.q_home.copy(), np.zeros(6), 0.1, True)
    velocity = np.array([0.5, 0.0, 0.0])
    estimates = []
    for k in range(6):
        human = HumanPoints((np.array([1.0, 0.0, 1.0]) + velocity * k * DT)[None], np.array([0.02]), True, k * DT)
        memory = filt._with_human_velocity(memory, human)
        estimates.append(memory.human_velocities[0, 0])
    beta = DT / (0.01 + DT)
    expected = [0.0]                                 # no previous points: no velocity yet
    for _ in range(5):
        expected.append(expected[-1] + beta * (0.5 - expected[-1]))
    assert estimates == pytest.approx(expected)


def test_a_point_set_of_changing_size_resets_the_velocity(arm):
    filt = clearance_only(arm)
    memory = FilterMemory(arm.q_home.copy(), np.zeros(6), 0.1, True, np.zeros((2, 3)), 0.0, np.ones((2, 3)))
    memory = filt._with_human_velocity(memory, HumanPoints(np.ones((3, 3)), np.full(3, 0.01), True, 0.01))
    assert np.all(memory.human_velocities == 0)


def test_fixed_count_capsule_points_keep_their_number():
    a, b = np.zeros(3), np.array([0.036, 0.0, 0.0])
    assert len(capsule_points(a, b, 0.012)[0]) == 4
    assert len(capsule_points(a, b * (1 + 1e-12), 0.012, count=4)[0]) == 4
    with pytest.raises(ValueError, match="count"):
        capsule_points(a, b, 0.012, count=1)


def pushed(arm, push):
    """A filter whose command state is 2 cm from a hand (inside d_min); the
    measured state is the command moved along the sphere-to-hand direction by
    ``push`` m (negative: pushed away from the hand)."""
    filt = clearance_only(arm)
    q_cmd = arm.q_home.copy()
    s = filt.spheres.evaluate(q_cmd)
    tcp = s.tcp_position
    hand = tcp + np.array([0.0, 0.0, -1.0]) * (0.025 + 0.02 + 0.02)
    human = HumanPoints(hand[None], np.array([0.02]), True, 0.0)
    jac = s.tcp_jacobian
    dq = np.linalg.pinv(jac) @ np.array([0.0, 0.0, -push])
    q_meas = q_cmd + dq
    filt.memory = FilterMemory(q_cmd, np.zeros(6), 0.1, True)
    out = filt.step(FilterInputs(hold(q_cmd), np.r_[q_meas, np.zeros(6)], 0.1, 0.1, human))
    return filt, out, q_meas


def test_an_arm_pushed_away_by_the_hand_gives_way(arm):
    filt, out, q_meas = pushed(arm, -0.02)
    assert out.diagnostics.yielded and out.diagnostics.resynced
    assert np.abs(out.q_next - q_meas).max() < 0.01          # from the pushed state, not back


def test_an_arm_displaced_towards_the_hand_does_not_adopt_it(arm):
    _, out, _ = pushed(arm, 0.005)
    assert not out.diagnostics.yielded


def test_yielding_can_be_switched_off(arm):
    filt = clearance_only(arm, yield_to_push=False)
    assert dc.asdict(filt.config)["yield_to_push"] is False


@pytest.mark.parametrize("width", [0.0, 0.1])
def test_finger_pad_spheres_follow_the_gripper_opening(arm, width):
    filt = SafetyFilter(arm)
    travel = filt.finger_travel(width)
    s = filt.spheres.evaluate(arm.q_home, travel)
    pads = [i for i, spec in enumerate(filt.spheres.specs) if any(spec.slide)]
    spread = max(np.linalg.norm(s.centres[i] - s.centres[j]) for i in pads for j in pads)
    assert travel == pytest.approx(width / 2)
    assert spread == pytest.approx(np.hypot(np.hypot(0.025, 0.011), 0.008 + width), abs=2e-3)
