"""The expert's plans and a whole expert episode through the real control stack.

Plan-level tests (no simulation): the TCP-speed-capped retiming, the clearance
model, and the expert's grasp and delivery timelines.  End to end: the default
scenario (cameras off) with the expert reaches Handover with no flag raised,
and the arm stays inside its joint position and velocity limits throughout.
"""

import threading
import types

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus

from give_drake.diagram.builder import MakeGiveDiagram
from give_drake.diagram.episode import handover_end, advance
from give_drake.policy.expert import ExpertBackend, ExpertStage, HANDOVER_ROTATION
from give_drake.station.human_actor import PalmState
from give_drake.common.paths import DIAGRAMS_DIR
from give_drake.scenario import load_scenario
from planning.expert_plans import ClearanceModel, Timeline, densify, retime_with_tcp_speed
from planning.robot_model import ArmModel, arm_joint_names
from planning.safety.constraints.above_palm import above_palm_value
from planning.safety.geometry import Box
from planning.safety.inputs import PalmState as FilterPalm
from planning.safety.palm_funnel import ReleaseFunnel

PALM = np.array([0.92, -0.30, 0.94])          # where the seen participant's palm opens


@pytest.fixture(scope="module")
def scenario():
    s = load_scenario(DIAGRAMS_DIR / "handover.yaml")
    s.head_camera.enabled = False
    s.wrist_camera.enabled = False
    return s


def fruit_poses(scenario):
    heights = {"peach": 0.035, "mango": 0.035, "carrot": 0.015}
    return {p.name: RigidTransform([*scenario.object_xy(p), scenario.table.height + heights[p.name]])
            for p in scenario.objects}


def observation(arm, scenario, palm_open=False):
    palm = PalmState(PALM.copy(), np.array([0.0, 0.0, 1.0]), True) if palm_open else None
    return types.SimpleNamespace(time=0.0, arm_q=arm.q_home.copy(), arm_v=np.zeros(6),
                                 object_poses=fruit_poses(scenario), human_phase=0, palm=palm)


def tcp_speeds(arm, trajectory, samples=300):
    t = np.linspace(0.0, trajectory.duration, samples)
    return np.array([np.linalg.norm(arm.frame_jacobian(q)[:3] @ v)
                     for q, v in zip(trajectory.position(t), trajectory.velocity(t))])


# --- plans ---------------------------------------------------------------------

def test_tcp_speed_cap_holds_and_binds(scenario, arm):
    expert_limits = ExpertBackend(scenario, scenario.policy, scenario.expert).limits
    q0 = arm.q_home
    q1 = q0 + np.array([0.6, 0.5, -0.6, 0.3, -0.3, 0.5])
    capped = retime_with_tcp_speed(np.array([q0, q1]), expert_limits, arm, 0.2)
    speeds = tcp_speeds(arm, capped)
    assert speeds.max() <= 0.2 * 1.01
    assert speeds.max() >= 0.2 * 0.9                       # the cap is what limits it
    t = np.linspace(0.0, capped.duration, 300)
    assert np.all(np.abs(capped.velocity(t)) <= expert_limits.v_max * 1.001)
    np.testing.assert_allclose(capped.position(capped.duration), q1, atol=1e-6)
    fast = retime_with_tcp_speed(np.array([q0, q1]), expert_limits, arm, 5.0)
    assert fast.duration < capped.duration


def test_tcp_speed_cap_rejects_nonpositive(arm):
    with pytest.raises(ValueError, match="tcp_speed"):
        retime_with_tcp_speed(np.array([arm.q_home, arm.q_home + 0.1]), arm.limits, arm, 0.0)


def test_clearance_model_sees_a_box_in_the_way(scenario, arm):
    model = ClearanceModel(arm)
    tcp = arm.tcp_pose(arm.q_home).translation
    model.add_box("block", Box.axis_aligned(tcp + [0.05, -0.05, -0.05], tcp + [0.15, 0.05, 0.05]))
    clear, name = model.clearance(arm.q_home[None, :])
    assert name == "block" and clear > 0
    # Reaching forward through the block: the gripper spheres enter it.
    forward = ExpertBackend(scenario, scenario.policy, scenario.expert).ik.solve(
        tcp + [0.25, 0.0, 0.0], arm.tcp_pose(arm.q_home).rotation, arm.q_home)
    assert forward.success
    assert model.clearance(np.array([arm.q_home, forward.q]))[0] < 0


def test_densify_bounds_the_joint_step():
    path = np.array([np.zeros(6), np.full(6, 0.1), np.full(6, 0.1)])
    dense = densify(path, 0.02)
    assert np.max(np.abs(np.diff(dense, axis=0))) <= 0.02 + 1e-12
    np.testing.assert_allclose(dense[-1], path[-1])


def test_timeline_needs_the_arm_for_a_tcp_cap(arm):
    timeline = Timeline(0.0, arm.q_home, 0.1)
    with pytest.raises(ValueError, match="arm"):
        timeline.add_motion(np.array([arm.q_home + 0.1]), arm.limits, "move", tcp_speed=0.3)


@pytest.mark.parametrize("target", ["peach", "mango", "carrot"])
def test_grasp_plan_moves_in_joint_space_and_ends_over_the_target(scenario, arm, target):
    backend = ExpertBackend(scenario, scenario.policy, scenario.expert)
    backend.target = target
    obs = observation(arm, scenario)
    timeline = backend.plan_grasp(obs)
    assert [s.label for s in timeline.segments] == ["approach", "descend", "close", "lift", "stage"]
    assert backend.move_kinds == {"approach": "joint", "stage": "joint"}
    close = timeline.segments[2]
    tcp = arm.tcp_pose(close.q_hold).translation
    fruit = obs.object_poses[target].translation()
    np.testing.assert_allclose(tcp[:2], fruit[:2], atol=1e-3)
    pads_bottom = tcp[2] - 0.02
    assert pads_bottom > scenario.table.height                 # fingers clear the table
    assert close.gripper_to == 0.0
    grasp_time = sum(s.duration for s in timeline.segments[:4])
    assert grasp_time < 6.0, f"grasp plan takes {grasp_time:.1f} s"
    # The staging pose: over the lift point, never closer to the handover pose.
    lifted = arm.tcp_pose(timeline.segments[3].trajectory.position(timeline.segments[3].duration))
    staging = arm.tcp_pose(timeline.final_q).translation
    np.testing.assert_allclose(staging[:2], lifted.translation[:2], atol=1e-3)
    handover = np.asarray(scenario.human.handover_palm_position)
    assert (np.linalg.norm(staging - handover)
            > np.linalg.norm(lifted.translation - handover) - scenario.monitor.react_motion_threshold)
    approach = timeline.segments[0].trajectory
    assert tcp_speeds(arm, approach).max() <= scenario.expert.free_tcp_speed * 1.01


@pytest.mark.parametrize("target", ["peach", "carrot"])
def test_delivery_plan_stays_above_the_palm_crater(scenario, arm, target):
    backend = ExpertBackend(scenario, scenario.policy, scenario.expert)
    backend.target = target
    obs = observation(arm, scenario)
    backend.timeline = backend.plan_grasp(obs)
    obs = observation(arm, scenario, palm_open=True)
    timeline = backend.plan_delivery(obs)
    assert [s.label for s in timeline.segments] == ["carry", "lower", "release", "let_go", "retreat"]
    release = arm.tcp_pose(timeline.segments[2].q_hold)
    np.testing.assert_allclose(release.translation, PALM + [0, 0, scenario.expert.release_height],
                               atol=1e-3)
    if target == "carrot":          # lying across the palm: its axis (gripper z) horizontal
        np.testing.assert_allclose(release.rotation[:, 0], HANDOVER_ROTATION[:, 0], atol=1e-3)
        assert abs(release.rotation[2, 2]) < 1e-3
    else:
        np.testing.assert_allclose(release.rotation, HANDOVER_ROTATION, atol=1e-3)
    assert backend.move_kinds["carry"] == "joint"
    funnel = ReleaseFunnel(FilterPalm(PALM, np.array([0.0, 0.0, 1.0]), True, True),
                           scenario.safety.funnel)
    carry = timeline.segments[0].trajectory
    t = np.linspace(0.0, carry.duration, 200)
    crater = [above_palm_value(funnel, arm.tcp_pose(q).translation, scenario.safety.above_palm)
              for q in carry.position(t)]
    assert min(crater) > 0.0
    assert timeline.segments[2].gripper_to > timeline.segments[2].gripper_from   # opens


# --- the whole episode -----------------------------------------------------------

def test_expert_episode_reaches_handover_within_joint_limits(scenario, arm):
    scenario.duration = 20.0
    give = MakeGiveDiagram(scenario)
    simulator = Simulator(give.diagram)
    context = simulator.get_context()
    plant = give.plant
    robot = plant.GetModelInstanceByName("r1_lite")
    plant_context = plant.GetMyContextFromRoot(context)
    arm_joints = [plant.GetJointByName(n, robot) for n in arm_joint_names("right")]
    q_index = [j.position_start() for j in arm_joints]
    v_index = [j.velocity_start() for j in arm_joints]
    filter_system = give.system("safety_filter")
    filter_context = filter_system.GetMyContextFromRoot(context)
    nq = plant.num_positions()
    measured, commanded = [], []

    def record(root_context):             # after every simulator step
        x = plant.GetPositionsAndVelocities(plant_context)
        measured.append(np.concatenate([x[q_index], x[nq:][v_index]]))
        commanded.append(filter_system.GetOutputPort("arm_desired_state").Eval(filter_context).copy())
        return EventStatus.Succeeded()

    simulator.set_monitor(record)
    simulator.Initialize()
    # As run_episode does: the episode ends 1 s after the handover completed.
    advance(simulator, scenario.duration, threading.Event(), False,
            finished=handover_end(give, simulator, scenario.end_after_handover_s))
    results = give.monitor.results(context)
    assert results["stages"] == {"identify": True, "grasp": True, "react": True, "handover": True}, results
    handover = results["events"]["handover_time"]
    assert handover + 1.0 - 1e-6 <= context.get_time() <= handover + 1.0 + 0.1 + 1e-6
    assert not any(results["flags"].values()), results["flags"]
    assert results["events"]["handover_time"] < 19.0
    assert give.system("policy").backend.stage in (ExpertStage.DELIVER, ExpertStage.DONE)
    measured, commanded = np.array(measured), np.array(commanded)
    lim = arm.limits
    assert np.all(commanded[:, :6] >= lim.q_min - 1e-9) and np.all(commanded[:, :6] <= lim.q_max + 1e-9)
    assert np.all(np.abs(commanded[:, 6:]) <= lim.v_max + 1e-6)
    assert len(measured) > 1000
    assert np.all(np.abs(measured[:, 6:]) <= lim.v_max * 1.05)
    assert np.all(measured[:, :6] >= lim.q_min - 1e-3) and np.all(measured[:, :6] <= lim.q_max + 1e-3)

