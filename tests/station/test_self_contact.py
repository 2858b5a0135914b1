"""The plant's robot self-contact: none between the robot's links, except each
arm's wrist and gripper against its own shoulder and upper arm, so that a push
(here: a PD command) cannot fold the arm through itself."""

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.systems.analysis import Simulator

from give_drake.common.paths import DIAGRAMS_DIR
from give_drake.scenario import load_scenario
from give_drake.station.builder import MakeGiveStation, home_positions, robot_joint_names, station_plant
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
    ("right_gripper_link", "torso_link3", False), ("right_arm_link2", "torso_link3", False),
    ("right_arm_link5", "right_arm_link3", False), ("right_gripper_link", "left_arm_link1", False)])
def test_only_the_own_arm_pairs_collide(station, a, b, collide):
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
        grad = pair.normal @ (probe._point_jacobian(i, pair.point_distal, jac)
                              - probe._point_jacobian(j, pair.point_proximal, jac))
        q = q - speed * dt * grad / np.linalg.norm(grad)
    return q


def test_a_command_into_the_shoulder_is_stopped_by_contact(station):
    arm = ArmModel("right")
    probe = OwnArmClearance(arm)
    names_of_pairs = [f"{probe.boxes[i].name}|{probe.boxes[j].name}" for i, j in probe.pairs]
    row = names_of_pairs.index("right_gripper_link|right_arm_link1")
    q_fold = fold_target(arm, probe, row)
    assert probe.distances(q_fold, GRIPPER_OPEN)[row] < -0.02           # the command is deep inside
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
    for k in range(1, 101):                                             # ramp there over 1 s, then hold
        s = min(k / 60, 1.0)
        qd = q.copy()
        qd[arm_idx] = (1 - s) * arm.q_home + s * q_fold
        desired.FixValue(context, np.concatenate([qd, np.zeros_like(qd)]))
        simulator.AdvanceTo(k * 0.015)
        q_arm = plant.GetPositions(plant_context, robot)[arm_idx]
        smallest = min(smallest, probe.distances(q_arm, GRIPPER_OPEN)[row])
    assert smallest > -0.005                                            # contact, not a fold through
