"""The independent SafetyChecker on hand-placed states of the real plant: it
sees a hand inside the gripper (and whether the robot is closing the contact),
a joint past its URDF stop, and a gripper inside the table."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from give_drake.diagram.builder import MakeGiveDiagram
from give_drake.evaluation.closed_loop_safety import closed_loop_scenario
from give_drake.evaluation.safety_checker import SafetyChecker, SafetyThresholds, can_stop_closing
from give_drake.station.human_model import human_position_indices
from planning.robot_model import ArmModel, arm_joint_names


@pytest.fixture(scope="module")
def give_and_context():
    scenario = closed_loop_scenario()
    scenario.policy.backend = "none"
    give = MakeGiveDiagram(scenario)
    return give, give.diagram.CreateDefaultContext()


@pytest.fixture(scope="module")
def plant_and_context(give_and_context):
    give, context = give_and_context
    return give.plant, context


def set_state(plant, root, arm_q=None, arm_v=None, wrist=None):
    """The right arm's q, v and the human's wrist position; everything else at
    the context's positions and zero velocity."""
    ctx = plant.GetMyMutableContextFromRoot(root)
    robot = plant.GetModelInstanceByName("r1_lite")
    joints = [plant.GetJointByName(n, robot) for n in arm_joint_names("right")]
    q, v = plant.GetPositions(ctx).copy(), np.zeros(plant.num_velocities())
    for k, j in enumerate(joints):
        if arm_q is not None:
            q[j.position_start()] = arm_q[k]
        if arm_v is not None:
            v[j.velocity_start()] = arm_v[k]
    if wrist is not None:
        human = plant.GetModelInstanceByName("human")
        q[human_position_indices(plant, human)[:3]] = wrist
    plant.SetPositions(ctx, q)
    plant.SetVelocities(ctx, v)


def sample(plant, root, arm_q=None, arm_v=None, wrist=None):
    set_state(plant, root, arm_q, arm_v, wrist)
    checker = SafetyChecker(plant)
    checker.sample(root)
    return checker.report()


def test_home_pose_with_the_hand_away_is_clean(plant_and_context):
    r = sample(*plant_and_context)
    assert r["total_violations"] - r["violations"]["self_own_arm"] == 0
    assert r["min_human_distance"] > 0.1 and r["min_table_distance"] > 0.05


def test_hand_on_the_gripper_is_a_contact_and_a_violation_only_when_the_arm_closes_it(
        plant_and_context):
    arm = ArmModel("right")
    offset = np.array([0.0, 0.03, 0.0])                 # the wrist 3 cm to the TCP's left
    wrist = arm.tcp_pose(arm.q_home).translation + offset
    still = sample(*plant_and_context, wrist=wrist)
    assert still["min_human_distance"] < 0.0
    assert still["human_contact_not_approaching"] == 1
    assert still["violations"]["human_contact_approaching"] == 0
    J = arm.frame_jacobian(arm.q_home)[:3]          # TCP linear velocity = J v
    v = np.linalg.lstsq(J, 0.3 * offset / np.linalg.norm(offset), rcond=None)[0]
    # The TCP moving into the hand closes the contact; moving away does not.
    into, away = [sample(*plant_and_context, arm_v=s * v, wrist=wrist)["violations"]
                  ["human_contact_approaching"] for s in (1.0, -1.0)]
    assert (into, away) == (1, 0)


def test_a_fast_approach_is_closing_at_the_braking_limit_and_a_slow_one_is_not(plant_and_context):
    """The TCP at 1 m/s towards the hand closes the contact at 8.8 cm/s, more than
    a 10 ms step at 4 rad/s^2 can undo (3.8 cm/s); at 0.3 m/s (2.6 cm/s) one step
    can.  Both are violations."""
    arm = ArmModel("right")
    offset = np.array([0.0, 0.03, 0.0])
    wrist = arm.tcp_pose(arm.q_home).translation + offset
    J = arm.frame_jacobian(arm.q_home)[:3]
    direction = np.linalg.lstsq(J, offset / np.linalg.norm(offset), rcond=None)[0]
    fast, slow = [sample(*plant_and_context, arm_v=speed * direction, wrist=wrist) for speed in (1.0, 0.3)]
    assert fast["violations"]["human_contact_approaching"] == slow["violations"]["human_contact_approaching"] == 1
    assert (fast["human_contact_approaching_at_braking_limit"],
            slow["human_contact_approaching_at_braking_limit"]) == (1, 0)


def test_a_hand_clamped_between_the_upper_arm_and_the_chest_is_counted_as_pinched(plant_and_context):
    """The wrist between the upper arm and the chest touches both; the shoulder
    turning into it is an approaching contact that is also pinched.  A hand on the
    gripper alone is not pinched.  (The contact force comes from the plant's last
    step, so a hand-placed state carries none.)"""
    pinch = np.array([0.31, -0.27, 1.05])
    reports = [sample(*plant_and_context, arm_v=s * np.eye(6)[k], wrist=pinch)
               for k in (0, 1) for s in (1.0, -1.0)]
    closing = [r for r in reports if r["violations"]["human_contact_approaching"]]
    assert closing, "some shoulder motion closes on the clamped hand"
    assert all(r["human_contact_approaching_pinched"] == 1 for r in closing)
    opening = [r for r in reports if not r["violations"]["human_contact_approaching"]]
    assert all(r["human_contact_approaching_pinched"] == 0 for r in opening)
    arm = ArmModel("right")
    offset = np.array([0.0, 0.03, 0.0])
    J = arm.frame_jacobian(arm.q_home)[:3]
    v = np.linalg.lstsq(J, 0.3 * offset / np.linalg.norm(offset), rcond=None)[0]
    on_gripper = sample(*plant_and_context, arm_v=v, wrist=arm.tcp_pose(arm.q_home).translation + offset)
    assert on_gripper["violations"]["human_contact_approaching"] == 1
    assert on_gripper["human_contact_approaching_pinched"] == 0


def test_joint_past_its_urdf_stop_and_gripper_in_the_table(plant_and_context):
    plant, root = plant_and_context
    robot = plant.GetModelInstanceByName("r1_lite")
    upper = plant.GetJointByName("right_arm_joint1", robot).position_upper_limits()[0]
    arm = ArmModel("right")
    q = arm.q_home.copy()
    q[0] = upper + 0.01
    assert sample(plant, root, arm_q=q)["violations"]["joint_position"] == 1
    from planning.ik import IkSolver
    import pinocchio as pin
    # The TCP 3 cm below the table top (0.72 m), gripper pointing down.
    low = IkSolver(arm).solve([0.7, -0.35, 0.69], pin.utils.rotate("y", np.pi / 2), arm.q_home)
    assert low.success
    r = sample(plant, root, arm_q=low.q)
    assert r["min_table_distance"] < 0.0 and r["violations"]["table"] == 1


def test_gripper_folded_into_its_own_upper_arm_is_an_own_arm_violation(plant_and_context):
    from planning.robot_model import GRIPPER_OPEN
    from planning.safety.constraints.own_arm_clearance import OwnArmClearance

    arm = ArmModel("right")
    own = OwnArmClearance(arm)
    q = arm.q_home.copy()
    for _ in range(100):                  # descend the closest pair's distance (exact boxes)
        d = own.distances(q, GRIPPER_OPEN)
        if d.min() < -0.01:
            break
        h = 1e-5
        grad = np.array([(own.distances(q + h * e, GRIPPER_OPEN).min() - d.min()) / h for e in np.eye(6)])
        q = np.clip(q - 0.02 * grad / np.linalg.norm(grad), arm.limits.q_min, arm.limits.q_max)
    assert own.distances(q, GRIPPER_OPEN).min() < -0.01
    r = sample(*plant_and_context, arm_q=q)
    assert r["violations"]["self_own_arm"] == 1 and r["min_self_own_arm_distance"] < -0.005
    assert "arm_link1" in r["closest_self_own_arm_pair"] or "arm_link2" in r["closest_self_own_arm_pair"]


def test_a_self_violation_while_the_hand_touches_is_also_counted_as_pushed(plant_and_context):
    arm = ArmModel("right")
    into_chest = np.array([0.272, 0.81, -0.077, 0.171, 0.337, 0.0])   # the gripper 4.3 cm into the chest box
    alone = sample(*plant_and_context, arm_q=into_chest, wrist=np.array([1.6, 0.0, 1.0]))   # the hand far away
    wrist = arm.tcp_pose(into_chest).translation + np.array([0.0, 0.0, 0.02])
    touched = sample(*plant_and_context, arm_q=into_chest, wrist=wrist)
    assert alone["violations"]["self"] == touched["violations"]["self"] == 1
    assert alone["min_human_distance"] > 0.05 and touched["min_human_distance"] < 0.0
    assert (alone["pushed_self_steps"], touched["pushed_self_steps"]) == (0, 1)


def test_contacts_are_judged_together_at_the_braking_limit():
    """Two contacts on either side of one joint's motion, each closing at 2 cm/s:
    one braking step (4 rad/s^2 x 10 ms = 0.04 rad/s) could stop either alone, not
    both; a single such contact is avoidable."""
    e0, th = np.eye(6)[0], SafetyThresholds()
    assert can_stop_closing([(-0.02, e0)], th, 0.01)
    assert not can_stop_closing([(-0.02, e0), (-0.02, -e0)], th, 0.01)
    assert can_stop_closing([(-0.02, e0), (0.05, -e0)], th, 0.01)     # the other side opening fast


def test_an_acceleration_soon_after_a_push_is_counted_as_pushed(give_and_context):
    """The hand on the gripper, then away: an acceleration while the PD still
    answers the contact force (within push_settle_time, 30 ms) is a push even when
    the hand no longer touches; one 40 ms after the last contact force is a
    violation.  The plant reports contact forces at its steps (sampled output
    ports), so the two states the force is read from are simulated one step."""
    give, root = give_and_context
    plant, simulator = give.plant, Simulator(give.diagram, root)
    arm = ArmModel("right")
    on_gripper = arm.tcp_pose(arm.q_home).translation + np.array([0.0, 0.03, 0.0])
    away = np.array([1.6, 0.0, 1.0])
    jolt = np.array([0.0, 0.0, 0.0, 0.2, 0.0, 0.0])          # 20 rad/s^2 over one 10 ms step
    checker = SafetyChecker(plant)
    # t = 0: contact force; 10 ms: away; 20, 30 ms: jolts within the settle time; 40 ms: after it.
    for k, (wrist, v) in enumerate([(on_gripper, 0 * jolt), (away, 0 * jolt), (away, jolt),
                                    (away, 0 * jolt), (away, jolt)]):
        if k < 2:
            set_state(plant, root, arm_q=arm.q_home, wrist=wrist)
            simulator.AdvanceTo(root.get_time() + plant.time_step())
        set_state(plant, root, arm_q=arm.q_home, arm_v=v, wrist=wrist)
        checker.sample(root)
    assert checker.counts.pushed_acceleration_steps == 2
    assert checker.counts.violations["joint_acceleration"] == 1
