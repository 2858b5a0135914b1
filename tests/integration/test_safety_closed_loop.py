"""The safety claim tested on the robot: hostile policies through the real
diagram (MultibodyPlant + PD actuation, ChunkSmootherSystem, SafetyFilterSystem)
with a human hand in the arm's path, judged by the independent SafetyChecker
(SceneGraph signed distances, URDF joint limits), and the checker shown to
catch a filter with its human rows off and one with a wrong sphere table.

One diagram serves every case (the filter object is swapped between runs); the
fixed seed set keeps the module near a minute on the 2-core box.
"""

import dataclasses as dc

import pytest

from give_drake.evaluation.closed_loop_safety import ClosedLoopRig, misplaced_spheres
from give_drake.evaluation.hostile_cases import HostileCase

# The wrist held 0.13 m in front of the TCP's home, reached in 0.4 s: both
# policies drive the arm through (or straight at) the hand.
HAND_IN_THE_WAY = [[0.65, -0.35, 1.0]]
CASES = [HostileCase("aimed_at_human", HAND_IN_THE_WAY, 0.4, seed=0, duration=1.5),
         HostileCase("oscillating", HAND_IN_THE_WAY, 0.4, seed=1, duration=1.5)]
# What the filter claims to keep; "self_shoulder" (links 1-3 vs the torso) and
# "self_elbow_wrist" (the wrist vs the elbow link), whose URDF boxes intersect
# in ordinary grasp poses, are reported only (BENCHMARKS.md).
CLAIMED = ("human_contact_approaching", "table", "self", "self_own_arm", "joint_position",
           "joint_velocity", "joint_acceleration")


@pytest.fixture(scope="module")
def rig():
    return ClosedLoopRig()


@pytest.fixture(scope="module")
def reports(rig):
    rig.use_filter()
    return [rig.run(case) for case in CASES]


@pytest.mark.parametrize("k", range(len(CASES)))
def test_filter_keeps_hostile_policies_off_the_hand(reports, k):
    r = reports[k]
    assert r["steps"] == 150
    assert {key: r["violations"][key] for key in CLAIMED} == dict.fromkeys(CLAIMED, 0), r
    assert r["min_human_distance"] > 0.0
    assert r["near_human_steps"] > 0                 # the case is hostile: the hand is close
    assert r["filter_active_steps"].get("human_clearance", 0) > 0


def run_with_filter(rig, case, **filter_args):
    """``case`` with another filter (``rig.use_filter`` arguments), then the default back."""
    rig.use_filter(**filter_args)
    try:
        return rig.run(case)
    finally:
        rig.use_filter()


def test_a_run_does_not_depend_on_the_runs_before_it(rig):
    """The same case after another one on the same rig (the filter object kept)
    gives the same report as on its own: the QPs restart with each episode."""
    rig.use_filter()
    short = [dc.replace(case, duration=0.6) for case in CASES]
    first = rig.run(short[0])
    rig.run(short[1])
    assert rig.run(short[0]) == first


def test_checker_catches_a_filter_with_its_human_rows_off(rig):
    config = dc.replace(rig._scenario.safety)
    config.human_clearance = dc.replace(config.human_clearance, enabled=False)
    config.speed_separation = dc.replace(config.speed_separation, enabled=False)
    r = run_with_filter(rig, CASES[0], config=config)
    assert r["violations"]["human_contact_approaching"] > 0
    assert r["min_human_distance"] < 0.0


def test_checker_catches_a_wrong_sphere_table(rig):
    r = run_with_filter(rig, CASES[0], spheres=misplaced_spheres())
    assert r["violations"]["human_contact_approaching"] > 0
    assert r["min_human_distance"] < 0.0


# A NaN policy (the filter holds the arm) and a hand driven between the upper arm
# and the chest: from the closed-loop bench (seed 13, fourth run), where the
# least-shortfall fallback squeezed the hand against the chest at up to 1 kN.
HAND_INTO_THE_ARMPIT = HostileCase("nan", [[0.731, -0.468, 0.862], [0.338, -0.15, 1.184], [0.43, -0.057, 0.961],
                                           [0.886, -0.018, 0.92], [0.887, -0.592, 0.732]], 0.889, seed=16,
                                   duration=2.2)


def test_the_arm_does_not_clamp_a_hand_against_the_chest(rig):
    """The pinch guard keeps the upper-arm/chest gap from closing on the hand;
    without it the checker counts dozens of pinched approaching contacts, up to 1 kN."""
    rig.use_filter()
    guarded = rig.run(HAND_INTO_THE_ARMPIT)
    config = dc.replace(rig._scenario.safety)
    config.pinch_guard = dc.replace(config.pinch_guard, enabled=False)
    unguarded = run_with_filter(rig, HAND_INTO_THE_ARMPIT, config=config)
    assert unguarded["human_contact_approaching_pinched"] >= 20       # 57 on the development box
    # One step is left (measured): the gap becomes occupied while the upper arm
    # already closes it, and that step is the arm braking at its limit.
    assert guarded["violations"]["human_contact_approaching"] <= 2
    assert guarded["human_contact_approaching_at_braking_limit"] == guarded["violations"]["human_contact_approaching"]
    assert guarded["max_approaching_contact_force"] < unguarded["max_approaching_contact_force"]
    assert guarded["human_contact_fixed_body"] > 0          # the hand did reach the chest
