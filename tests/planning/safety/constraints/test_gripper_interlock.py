import numpy as np
import pytest

from planning.safety import FilterInputs, HumanPoints, PalmState, SafetyFilter, SafetyFilterConfig
from planning.safety.constraints.gripper_interlock import GripperInterlock, GripperInterlockConfig, is_holding

UP = np.array([0.0, 0.0, 1.0])


def test_holding_is_delivering_or_squeezing():
    cfg = GripperInterlockConfig()
    assert is_holding(0.0, 0.06, False, cfg)            # closed on a fruit
    assert not is_holding(0.0, 0.002, False, cfg)       # closed on nothing
    assert not is_holding(0.1, 0.1, False, cfg)         # open
    assert is_holding(0.1, 0.1, True, cfg)


def test_interlock_rule():
    lock = GripperInterlock(GripperInterlockConfig())
    assert lock.apply(0.1, 0.0, holding=True, release_allowed=False) == (0.0, True)
    assert lock.apply(0.1, 0.0, holding=True, release_allowed=True) == (0.1, False)
    assert lock.apply(0.1, 0.0, holding=False, release_allowed=False) == (0.1, False)
    assert lock.apply(0.0, 0.05, holding=True, release_allowed=False) == (0.0, False)     # closing is fine
    assert lock.apply(0.5, 0.0, holding=False, release_allowed=False) == (0.1, False)     # clipped
    off = GripperInterlock(GripperInterlockConfig(enabled=False))
    assert off.apply(0.1, 0.0, holding=True, release_allowed=False) == (0.1, False)


def test_no_closing_on_a_person():
    lock = GripperInterlock(GripperInterlockConfig())
    assert lock.limit_closing(0.0, 0.1, 0.08, person_in_jaws=True) == (0.1, True)     # held at the last command
    assert lock.limit_closing(0.0, 0.05, 0.07, person_in_jaws=True) == (0.07, True)   # the fingers stop where they are
    assert lock.limit_closing(0.1, 0.05, 0.05, person_in_jaws=True) == (0.1, False)   # opening is fine
    assert lock.limit_closing(0.0, 0.1, 0.1, person_in_jaws=False) == (0.0, False)
    off = GripperInterlock(GripperInterlockConfig(guard_jaws=False))
    assert off.limit_closing(0.0, 0.1, 0.1, person_in_jaws=True) == (0.0, False)


def gripper_step(arm, last, command, measured, human=None, palm=None, delivering=0.0, **interlock):
    """One filter step at home (gripper last commanded ``last``) asked for ``command``,
    the interlock configured by ``interlock`` (GripperInterlockConfig fields)."""
    cfg = SafetyFilterConfig()
    for name, value in interlock.items():
        setattr(cfg.gripper_interlock, name, value)
    filt = SafetyFilter(arm, cfg)
    filt.reset(arm.q_home, gripper=last)
    q = arm.q_home
    return filt.step(FilterInputs(np.r_[q, np.zeros(12)], np.r_[q, np.zeros(6)], command, measured,
                                  human or HumanPoints(), palm or PalmState(), delivering))


def release_step(arm, palm, enabled=True):
    return gripper_step(arm, 0.0, 0.1, 0.06, palm=palm, delivering=1.0, enabled=enabled)


def test_release_only_over_an_open_palm(arm):
    tcp = arm.tcp_pose(arm.q_home).translation
    in_funnel = release_step(arm, PalmState(tcp - [0, 0, 0.12], UP, True, True))
    assert in_funnel.gripper == 0.1 and not in_funnel.diagnostics.gripper_blocked
    closed_palm = release_step(arm, PalmState(tcp - [0, 0, 0.12], UP, False, True))
    assert closed_palm.gripper == 0.0 and closed_palm.diagnostics.gripper_blocked
    beside = release_step(arm, PalmState(tcp - [0, 0.2, 0.12], UP, True, True))
    assert beside.gripper == 0.0
    high = release_step(arm, PalmState(tcp - [0, 0, 0.19], UP, True, True))   # in the funnel, 19 cm up
    assert high.gripper == 0.0 and high.diagnostics.gripper_blocked
    assert release_step(arm, PalmState(tcp - [0, 0, 0.145], UP, True, True)).gripper == 0.1
    assert release_step(arm, PalmState(tcp - [0, 0.2, 0.12], UP, True, True), enabled=False).gripper == 0.1


def closing_step(arm, human, guard=True):
    """One filter step at home, gripper open, told to close, with ``human``."""
    return gripper_step(arm, 0.1, 0.0, 0.1, human=human, guard_jaws=guard)


def test_the_gripper_does_not_close_on_a_finger_between_its_pads(arm):
    jaws = SafetyFilter(arm).jaws
    between = jaws.box(arm.q_home, 0.05).centres[0]
    finger = HumanPoints(between[None], np.array([0.006]), True)
    blocked = closing_step(arm, finger)
    assert blocked.gripper == pytest.approx(0.1) and blocked.diagnostics.gripper_close_blocked
    assert closing_step(arm, finger, guard=False).gripper == 0.0
    away = HumanPoints((between + [0.0, 0.0, -0.3])[None], np.array([0.006]), True)
    free = closing_step(arm, away)
    assert free.gripper == 0.0 and not free.diagnostics.gripper_close_blocked
