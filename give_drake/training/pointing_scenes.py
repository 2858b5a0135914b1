"""Rendered pointing scenes for measuring the GIVE ray (tests and benchmarks).

``render_pointing_frame`` builds the station for one trial (target location,
participant, near or far hand), holds the scripted human in its pointing pose
with no aim error or tremor, renders the head camera and runs the
HandGestureSystem (oracle keypoints without noise, so the ray itself is
measured) and the VisualPromptSystem on it.  It returns the observation, the
ray endpoint of the configured VGP mode and the pointed fruit's image centre.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from give_drake.diagram.builder import head_camera_pose_and_info, target_position
from give_drake.diagram.episode import TrialSpec, trial_scenario
from give_drake.perception.hand_gesture_system import HandGestureSystem
from give_drake.station.human_actor import HumanActor
from give_drake.station.human_model import set_human_positions
from give_drake.station.builder import MakeGiveStation, station_plant
from give_drake.prompt.visual_prompt_system import VisualPromptSystem


@dc.dataclass
class PointingFrame:
    observation: object            # HandObservation
    endpoint_px: np.ndarray        # (u, v) of the drawn ray's end
    endpoint_valid: bool
    target_px: np.ndarray          # the pointed fruit's centre in the image
    rgb: np.ndarray | None = None  # the rendered head image (H x W x 3)
    depth: np.ndarray | None = None

    @property
    def error_px(self) -> float:
        return float(np.linalg.norm(self.endpoint_px - self.target_px))


def _pointing_diagram(scenario):
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeGiveStation(scenario))
    plant = station_plant(station)
    human = plant.GetModelInstanceByName("human")
    X_WC, info = head_camera_pose_and_info(scenario, plant)
    hand = builder.AddSystem(HandGestureSystem(scenario.perception, X_WC, info, plant=plant,
                                               human_instance=human))
    vgp = builder.AddSystem(VisualPromptSystem(scenario.vgp, info, X_WC,
                                               frame_period=scenario.perception.update_period))
    for port, system in (("rgb_image", hand), ("rgb_image", vgp)):
        builder.Connect(station.GetOutputPort("head_rgb"), system.GetInputPort(port))
    for system in (hand, vgp):
        builder.Connect(station.GetOutputPort("head_depth"), system.GetInputPort("depth_image"))
    builder.Connect(station.GetOutputPort("body_poses"), hand.GetInputPort("body_poses"))
    builder.Connect(hand.GetOutputPort("hand_observation"), vgp.GetInputPort("hand_observation"))
    return builder.Build(), station, plant, human, hand, vgp, X_WC, info


def render_pointing_frame(location: str, participant: str, far: bool,
                          mode: str = "depth_adaptive", target: str = "peach") -> PointingFrame:
    scenario = trial_scenario(TrialSpec(target=target, location=location,
                                        participant=participant, far_hand=far))
    scenario.wrist_camera.enabled = False
    scenario.human_actor.aim_error_std_deg = 0.0
    scenario.human_actor.tremor_amplitude = 0.0
    scenario.perception = dc.replace(scenario.perception, backend="oracle", oracle_noise_px=0.0)
    scenario.vgp = dc.replace(scenario.vgp, mode=mode)
    diagram, station, plant, human, hand, vgp, X_WC, info = _pointing_diagram(scenario)
    actor = HumanActor(plant, human, scenario.human_actor,
                       np.array(scenario.human.pointing_hand_position), target_position(scenario),
                       np.array(scenario.human.handover_palm_position), set_plant_defaults=False)
    q_point = actor.pose_positions("pointing")

    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    station_context = station.GetMyContextFromRoot(context)
    set_human_positions(plant, plant_context, human, q_point)
    station.GetInputPort("human_desired_state").FixValue(
        station_context, np.concatenate([q_point, np.zeros_like(q_point)]))
    robot = plant.GetModelInstanceByName("r1_lite")
    station.GetInputPort("robot_desired_state").FixValue(
        station_context, np.concatenate([plant.GetPositions(plant_context, robot),
                                         np.zeros(plant.num_velocities(robot))]))
    Simulator(diagram, context).AdvanceTo(0.11)        # the frame rendered at t = 0.1 s
    observation = hand.GetOutputPort("hand_observation").Eval(hand.GetMyContextFromRoot(context))
    u, v, valid = vgp.GetOutputPort("ray_endpoint_px").Eval(vgp.GetMyContextFromRoot(context))
    p_C = X_WC.inverse() @ target_position(scenario)
    target_px = (info.intrinsic_matrix() @ (p_C / p_C[2]))[:2]
    rgb = station.GetOutputPort("head_rgb").Eval(station_context).data[:, :, :3].copy()
    depth = station.GetOutputPort("head_depth").Eval(station_context).data[:, :, 0].copy()
    return PointingFrame(observation, np.array([u, v]), bool(valid), target_px, rgb, depth)
