"""The pointing ray on rendered head-camera frames (issue 4's acceptance).

For each target location, participant and hand distance (normal / far), the
scripted human holds its pointing pose (no aim error) in the rendered station;
oracle keypoints (no noise) and the rendered depth feed the VisualPromptSystem.
The depth-adaptive ray must end within 15 px of the pointed fruit's image
centre in >= 90% of the cases at both distances; the fixed-K ray's hit rate on
the same cases is computed alongside (it is what the paper's fixed K gives and
is printed for BENCHMARKS.md, not asserted).
"""

import dataclasses as dc
import itertools

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from give_drake.diagram import head_camera_pose_and_info, target_position
from give_drake.episode import TrialSpec, trial_scenario
from give_drake.hand_gesture_system import HandGestureSystem
from give_drake.human_actor import HumanActor
from give_drake.human_model import set_human_positions
from give_drake.station import MakeGiveStation, station_plant
from give_drake.visual_prompt_system import VisualPromptSystem

TOLERANCE_PX = 15.0
CASES = list(itertools.product(["A", "B", "C"], ["seen", "unseen_1", "unseen_2"]))


def ray_endpoint(location: str, participant: str, far: bool, mode: str):
    scenario = trial_scenario(TrialSpec(target="peach", location=location,
                                        participant=participant, far_hand=far))
    scenario.wrist_camera.enabled = False
    scenario.human_actor.aim_error_std_deg = 0.0
    scenario.human_actor.tremor_amplitude = 0.0
    scenario.perception = dc.replace(scenario.perception, backend="oracle", oracle_noise_px=0.0)
    scenario.vgp = dc.replace(scenario.vgp, mode=mode)

    builder = DiagramBuilder()
    station = builder.AddSystem(MakeGiveStation(scenario))
    plant = station_plant(station)
    human = plant.GetModelInstanceByName("human")
    actor = HumanActor(plant, human, scenario.human_actor,
                       np.array(scenario.human.pointing_hand_position), target_position(scenario),
                       np.array(scenario.human.handover_palm_position), set_plant_defaults=False)
    q_point = actor.pose_positions("pointing")
    X_WC, info = head_camera_pose_and_info(scenario, plant)
    hand = builder.AddSystem(HandGestureSystem(scenario.perception, X_WC, info, plant=plant,
                                               human_instance=human))
    vgp = builder.AddSystem(VisualPromptSystem(scenario.vgp, info, X_WC))
    builder.Connect(station.GetOutputPort("head_rgb"), hand.GetInputPort("rgb_image"))
    builder.Connect(station.GetOutputPort("head_depth"), hand.GetInputPort("depth_image"))
    builder.Connect(station.GetOutputPort("body_poses"), hand.GetInputPort("body_poses"))
    for port in ("rgb_image", "depth_image"):
        builder.Connect(station.GetOutputPort(f"head_{'rgb' if port == 'rgb_image' else 'depth'}"),
                        vgp.GetInputPort(port))
    builder.Connect(hand.GetOutputPort("hand_observation"), vgp.GetInputPort("hand_observation"))
    diagram = builder.Build()

    context = diagram.CreateDefaultContext()
    set_human_positions(plant, plant.GetMyContextFromRoot(context), human, q_point)
    station.GetInputPort("human_desired_state").FixValue(
        station.GetMyContextFromRoot(context), np.concatenate([q_point, np.zeros_like(q_point)]))
    robot = plant.GetModelInstanceByName("r1_lite")
    station.GetInputPort("robot_desired_state").FixValue(
        station.GetMyContextFromRoot(context),
        np.concatenate([plant.GetPositions(plant.GetMyContextFromRoot(context), robot),
                        np.zeros(plant.num_velocities(robot))]))
    Simulator(diagram, context).AdvanceTo(0.11)        # the frame rendered at t = 0.1 s
    observation = hand.GetOutputPort("hand_observation").Eval(hand.GetMyContextFromRoot(context))
    u, v, valid = vgp.GetOutputPort("ray_endpoint_px").Eval(vgp.GetMyContextFromRoot(context))
    p_C = X_WC.inverse() @ target_position(scenario)
    K = info.intrinsic_matrix()
    target_px = (K @ (p_C / p_C[2]))[:2]
    assert observation.gesture == "pointing", (location, participant, far, observation.gesture)
    return bool(valid), float(np.hypot(u - target_px[0], v - target_px[1]))


@pytest.mark.parametrize("far", [False, True], ids=["near", "far"])
def test_depth_adaptive_ray_ends_on_the_pointed_fruit(far, capsys):
    results = {}
    for mode in ("depth_adaptive", "ray"):
        errors = [ray_endpoint(loc, who, far, mode) for loc, who in CASES]
        hits = [valid and err <= TOLERANCE_PX for valid, err in errors]
        results[mode] = (np.mean(hits), np.round([e for _, e in errors], 1).tolist())
    with capsys.disabled():
        print(f"\n[{'far' if far else 'near'} hand] within {TOLERANCE_PX:.0f} px: "
              f"depth-adaptive {results['depth_adaptive'][0]:.0%} "
              f"{results['depth_adaptive'][1]}, fixed K {results['ray'][0]:.0%} {results['ray'][1]}")
    assert results["depth_adaptive"][0] >= 0.9, results
