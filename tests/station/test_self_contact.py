"""The plant's robot self-contact: none between the robot's links, except each
arm's wrist and gripper against its own shoulder and upper arm, and its
forearm, wrist and gripper against the body and the other arm, so that a push
(here: a PD command) cannot fold the arm through itself or the chest."""

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.systems.analysis import Simulator

from give_drake.common.paths import DIAGRAMS_DIR
from give_drake.scenario import load_scenario
from give_drake.station.builder import MakeGiveStation, home_positions, robot_joint_names, station_plant
from give_drake.evaluation.safety_checker import SelfClearance
from planning.robot_model import GRIPPER_OPEN, ArmModel, arm_joint_names
from planning.safety.constraints.own_arm_clearance import OwnArmClearance


@pytest.fixture(scope="module")
def station():
    scenario = load_scenario(DIAGRAMS_DIR / "handover.yaml")
    scenario.head_camera.enabled = scenario.wrist_camera.enabled = False
    return MakeGiveStation(scenario, include_human=False)


def geometry_of(station, body_name):
    """(inspector, the body's first proximity geometry)."""
    plant = station_plant(station)
    inspector = station.GetOutputPort("query_object").Eval(station.CreateDefaultContext()).inspector()
    frame = plant.GetBodyFrameIdIfExists(plant.GetBodyByName(body_name).index())
    return inspector, inspector.GetGeometries(frame, Role.kProximity)[0]


@pytest.mark.parametrize("a, b, collide", [
    ("right_gripper_link", "right_arm_link1", True), ("right_arm_link5", "right_arm_link2", True),
    ("left_gripper_finger_link1", "left_arm_link2", True),
    ("right_gripper_link", "torso_link3", True), ("right_arm_link4", "torso_link3", True),
    ("left_gripper_finger_link2", "torso_link3", True), ("right_gripper_link", "left_arm_link1", True),
    ("right_arm_link2", "torso_link3", False), ("right_arm_link3", "torso_link3", False),
    ("right_arm_link5", "right_arm_link3", False), ("right_arm_link4", "right_arm_link2", False)])
def test_only_the_modelled_pairs_collide(station, a, b, collide):
    inspector, ga = geometry_of(station, a)
    _, gb = geometry_of(station, b)
    assert inspector.CollisionFiltered(ga, gb) is (not collide)


def fold_target(arm, probe, row, steps=150, speed=0.6, dt=0.01):
    """Joint positions reached by driving the gripper straight into the shoulder box."""
    q = arm.q_home.copy()
    for _ in range(steps):
        pair = probe.pair_distance(probe.box_poses(q, GRIPPER_OPEN), row)
        i, j = probe.pairs[row]
        jac = {}
        grad = pair.normal @ (probe.links.point_jacobian(i, pair.point_distal, jac)
                              - probe.links.point_jacobian(j, pair.point_proximal, jac))
        q = q - speed * dt * grad / np.linalg.norm(grad)
    return q


def drive_right_arm(station, q_target, distance, steps=100, ramp=60, dt=0.015) -> float:
    """PD-drive the right arm from home to ``q_target`` (a ramp over ``ramp``
    steps, then held) and return the smallest ``distance(q_arm, q_robot)`` seen."""
    arm = ArmModel("right")
    plant = station_plant(station)
    robot = plant.GetModelInstanceByName("r1_lite")
    names = robot_joint_names(plant, robot)
    arm_idx = [names.index(n) for n in arm_joint_names("right")]
    context = station.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    q = home_positions(names)
    desired = station.GetInputPort("robot_desired_state")
    simulator = Simulator(station, context)
    smallest = np.inf
    for k in range(1, steps + 1):
        s = min(k / ramp, 1.0)
        qd = q.copy()
        qd[arm_idx] = (1 - s) * arm.q_home + s * q_target
        desired.FixValue(context, np.concatenate([qd, np.zeros_like(qd)]))
        simulator.AdvanceTo(k * dt)
        q_robot = plant.GetPositions(plant_context, robot)
        smallest = min(smallest, distance(q_robot[arm_idx], q_robot))
    return smallest


def test_a_command_into_the_shoulder_is_stopped_by_contact(station):
    arm = ArmModel("right")
    probe = OwnArmClearance(arm)
    names_of_pairs = [f"{probe.boxes[i].name}|{probe.boxes[j].name}" for i, j in probe.pairs]
    row = names_of_pairs.index("right_gripper_link|right_arm_link1")
    q_fold = fold_target(arm, probe, row)
    assert probe.distances(q_fold, GRIPPER_OPEN)[row] < -0.02           # the command is deep inside
    smallest = drive_right_arm(station, q_fold, lambda q_arm, _: probe.distances(q_arm, GRIPPER_OPEN)[row])
    assert smallest > -0.005                                            # contact, not a fold through


# Right-arm joint positions that put the gripper 4.3 cm into the chest box (found
# by descending the checker's ``self`` distance from home, within the limits).
Q_INTO_CHEST = np.array([0.272, 0.81, -0.077, 0.171, 0.337, 0.0])


def test_a_command_into_the_chest_is_stopped_by_contact(station):
    plant = station_plant(station)
    robot = plant.GetModelInstanceByName("r1_lite")
    checker = SelfClearance(plant.GetDefaultPositions(robot), 0.0)
    names = robot_joint_names(plant, robot)
    q_command = home_positions(names)
    q_command[[names.index(n) for n in arm_joint_names("right")]] = Q_INTO_CHEST
    assert checker.min_distances(q_command)["self"][0] < -0.04          # the command is deep inside
    smallest = drive_right_arm(station, Q_INTO_CHEST, lambda _, q_robot: checker.min_distances(q_robot)["self"][0])
    # Point contact under the arm's full PD gain: the pad settles 9 mm in (36 mm without the contact).
    assert smallest > -0.015
