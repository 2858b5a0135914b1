"""The GIVE handover station: plant, scene graph, cameras, visualisation.

``MakeGiveStation(scenario, meshcat=None)`` returns a Diagram holding

* a discrete MultibodyPlant (SAP solver, hydroelastic contact with point-contact
  fallback) with the R1-Lite welded at the world origin, the table, the three
  fruits and the human's forearm and hand; the robot's links do not collide
  with each other, except each arm's wrist and gripper with its own shoulder
  and upper arm (``_filter_robot_self_collisions``);
* every robot joint PD-actuated by the plant's desired-state input (torso held
  at ``NOMINAL_TORSO``).  Gravity is off for the robot and the human model
  instances: real arm controllers compensate gravity, and the human is driven
  kinematically by the HumanActor, so PD tracking is exact at rest;
* a head RgbdSensor (RGB, depth, label) on ``camera_head_left_link`` and an RGB
  sensor on ``right_D405_link``, both rendered by Drake's VTK engine at the
  scenario's camera rate (a CameraFrameHold on each image in use: one render
  per tick however many systems read it; the depth image only at the ticks
  ``head_depth_wanted`` asks for it, every tick when that input is unconnected);
* Meshcat visualisation when a Meshcat is given.

Exported ports (names are the API the rest of the project builds on):

inputs:  robot_desired_state (2 x 19), human_desired_state,
         head_depth_wanted (1, optional: > 0.5 renders this tick's depth)
outputs: robot_state (2 x 19), human_state, body_poses, contact_results,
         query_object, head_rgb, head_depth, head_label, wrist_rgb

The camera link frames already follow Drake's camera convention (+x right,
+y down, +z forward): the figures' rpy (-2.0952, 0, -1.5709) maps the link's +z
to (0.866, 0, -0.5) in the torso frame -- forward and 30 degrees down -- and its
+x to the robot's right, so the sensor sits at the link frame with X_PB = I
(``tests/test_station.py`` checks this by projecting the table).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import (ClippingRange, CollisionFilterDeclaration, ColorRenderCamera,
                              DepthRange, DepthRenderCamera, GeometrySet,
                              MakeRenderEngineVtk, MeshcatVisualizer,
                              MeshcatVisualizerParams, RenderCameraCore,
                              RenderEngineVtkParams, Role)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (AddMultibodyPlant, MultibodyPlantConfig)
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import (CameraInfo, ImageDepth32F, ImageLabel16I, ImageRgba8U,
                                    RgbdSensor)

from give_drake.common.camera import HEAD_CAMERA_LINK
from give_drake.station.camera_frame_hold import CameraFrameHold
from give_drake.policy.config import WRIST_IMAGE_READERS
from give_drake.common.paths import DIAGRAMS_DIR, MODELS_DIR, R1_LITE_URDF, add_give_models_package
from give_drake.scenario.participants import scenario_participant
from give_drake.scenario import FRUIT_REST_HEIGHT, CameraConfig, Scenario, ScenarioError
from planning.robot_model import GRIPPER_OPEN, HOME_ARM, NOMINAL_TORSO

RENDERER = "give_vtk"
# Meshcat's publish period: the replay records 30 frames/s (episode.py), so
# Drake's default 64 Hz sent every pose twice per recorded frame (each pose a
# write to Meshcat's server thread: 3-4% of a cameras-off episode).
MESHCAT_PUBLISH_PERIOD_S = 1.0 / 30.0
ROBOT = "r1_lite"


@dc.dataclass
class PdGains:
    """Joint PD gains (N*m/rad, N*m*s/rad; N/m, N*s/m for fingers)."""

    torso_kp: float = 5000.0
    torso_kd: float = 500.0
    arm_kp: list[float] = dc.field(default_factory=lambda: [400.0, 400.0, 300.0, 100.0, 100.0, 50.0])
    arm_kd: list[float] = dc.field(default_factory=lambda: [40.0, 40.0, 30.0, 10.0, 10.0, 5.0])
    finger_kp: float = 800.0
    finger_kd: float = 20.0


def robot_joint_names(plant, instance) -> list[str]:
    """Actuated robot joints in the plant's actuator order."""
    return [plant.get_joint_actuator(i).joint().name()
            for i in plant.GetJointActuatorIndices(instance)]


def home_positions(joint_names: list[str], torso=NOMINAL_TORSO, arms=None,
                   gripper=GRIPPER_OPEN) -> np.ndarray:
    """Robot configuration (actuator order) with torso, arms and fingers set."""
    arms = dict(HOME_ARM, **(arms or {}))
    values = {f"torso_joint{i + 1}": v for i, v in enumerate(torso)}
    for side, q in arms.items():
        values.update({f"{side}_arm_joint{i + 1}": v for i, v in enumerate(q)})
        values[f"{side}_gripper_finger_joint1"] = gripper
        values[f"{side}_gripper_finger_joint2"] = -gripper
    return np.array([values[n] for n in joint_names])


def instance_actuators(plant, instance) -> list:
    """The instance's actuators; works before Finalize (unlike
    GetJointActuatorIndices)."""
    actuators = (plant.get_joint_actuator(JointActuatorIndex(i))
                 for i in range(plant.num_actuators()))
    return [a for a in actuators if a.model_instance() == instance]


def _set_robot_gains(plant, instance, gains: PdGains) -> None:
    for actuator in instance_actuators(plant, instance):
        name = actuator.joint().name()
        if name.startswith("torso"):
            kp, kd = gains.torso_kp, gains.torso_kd
        elif "finger" in name:
            kp, kd = gains.finger_kp, gains.finger_kd
        else:
            k = int(name[-1]) - 1
            kp, kd = gains.arm_kp[k], gains.arm_kd[k]
        actuator.set_controller_gains(PdControllerGains(p=kp, d=kd))


def _add_robot(plant, parser, gains: PdGains):
    (instance,) = parser.AddModels(str(R1_LITE_URDF))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", instance))
    plant.set_gravity_enabled(instance, False)
    _set_robot_gains(plant, instance, gains)
    return instance


def _add_table_and_fruits(plant, parser, scenario: Scenario) -> dict:
    (room,) = parser.AddModels(str(MODELS_DIR / "room.sdf"))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("room", room))
    (table,) = parser.AddModels(str(MODELS_DIR / "table.sdf"))
    cx, cy = scenario.table.center_xy
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top", table),
                     RigidTransform([cx, cy, scenario.table.height]))
    fruits = {}
    for placement in scenario.objects:
        (instance,) = parser.AddModels(str(MODELS_DIR / f"{placement.name}.sdf"))
        body = plant.GetBodyByName(placement.name, instance)
        x, y = scenario.object_xy(placement)
        z = scenario.table.height + FRUIT_REST_HEIGHT[placement.name] + 0.001
        plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(RollPitchYaw(0, 0, placement.yaw),
                                                          [x, y, z]))
        fruits[placement.name] = instance
    return fruits


def proximity_geometries(plant, inspector, bodies) -> list:
    """The proximity geometry ids of ``bodies``."""
    ids = []
    for body in bodies:
        frame_id = plant.GetBodyFrameIdIfExists(body.index())
        if frame_id is not None:
            ids.extend(inspector.GetGeometries(frame_id, Role.kProximity))
    return ids


def _filter_robot_self_collisions(plant, scene_graph, robot) -> None:
    """Robot self-contact in the plant: only the pairs of ``robot_contact_pairs``.
    The others stay filtered: their primitive boxes overlap in ordinary poses
    (the upper arm 7.9 cm into the chest box, the elbow into the wrist), and
    would push each other apart."""
    inspector = scene_graph.model_inspector()
    bodies = [plant.get_body(i) for i in plant.GetBodyIndices(robot)]
    manager = scene_graph.collision_filter_manager()
    manager.Apply(CollisionFilterDeclaration().ExcludeWithin(
        GeometrySet(proximity_geometries(plant, inspector, bodies))))
    for part_a, part_b in robot_contact_pairs(bodies):
        a, b = (proximity_geometries(plant, inspector, part) for part in (part_a, part_b))
        if a and b:
            manager.Apply(CollisionFilterDeclaration().AllowBetween(GeometrySet(a), GeometrySet(b)))


OWN_ARM_DISTAL = ("arm_link5", "arm_link6", "gripper_link", "gripper_finger_link1", "gripper_finger_link2")
OWN_ARM_PROXIMAL = ("arm_link1", "arm_link2")
FOREARM_AND_HAND = ("arm_link4",) + OWN_ARM_DISTAL
ROBOT_BODY = ("base_link", "torso_link1", "torso_link2", "torso_link3")


def robot_contact_pairs(bodies) -> list[tuple[list, list]]:
    """(bodies, bodies) whose contact the plant models, for each arm:

    * its wrist and gripper against its own shoulder and upper arm (the
      filter's own-arm pairs, 6.2 mm apart at home);
    * its forearm, wrist and gripper against the torso, chest and head, and
      against the other arm (the checker's ``self`` pairs; the expert's plans
      keep them apart).

    A hand pushing the arm can then not fold it through itself or through the
    robot's body, as a real arm's links cannot."""
    by_name = {b.name(): b for b in bodies}

    def named(names):
        return [by_name[n] for n in names if n in by_name]

    pairs = []
    for side, other in (("left", "right"), ("right", "left")):
        def own(parts):
            return named(f"{side}_{p}" for p in parts)
        pairs.append((own(OWN_ARM_DISTAL), own(OWN_ARM_PROXIMAL)))
        pairs.append((own(FOREARM_AND_HAND), named(ROBOT_BODY)))
        pairs.append((own(FOREARM_AND_HAND), [b for b in bodies if b.name().startswith(f"{other}_")]))
    return pairs


def make_camera(cfg: CameraConfig, parent_frame_id, X_PB=RigidTransform()):
    info = CameraInfo(cfg.width, cfg.height, np.radians(cfg.fov_y_deg))
    core = RenderCameraCore(RENDERER, info, ClippingRange(cfg.near, cfg.far), RigidTransform())
    return RgbdSensor(parent_frame_id, X_PB, ColorRenderCamera(core, False),
                      DepthRenderCamera(core, DepthRange(cfg.near, cfg.far)))


def participant_for(scenario: Scenario):
    return scenario_participant(scenario)


def _held(builder, name: str, port, cfg: CameraConfig, model) -> object:
    """A CameraFrameHold on ``port``: the image is rendered once per camera tick."""
    hold = builder.AddNamedSystem(name, CameraFrameHold(1.0 / cfg.rate_hz, model))
    builder.Connect(port, hold.GetInputPort("image"))
    return hold


def camera_rendered(scenario: Scenario, name: str) -> bool:
    """Whether the station renders camera ``name`` ("head" or "wrist") at all:
    enabled, and (unless ``only_when_consumed`` is off) read by some system."""
    cfg = scenario.head_camera if name == "head" else scenario.wrist_camera
    if not cfg.enabled:
        return False
    if name == "wrist" and cfg.only_when_consumed:
        return scenario.policy.backend in WRIST_IMAGE_READERS
    return True


def _add_cameras(builder, plant, scene_graph, scenario: Scenario, robot) -> tuple[dict, dict]:
    """RgbdSensors on the head and wrist camera links, each image held by a
    CameraFrameHold at the camera's rate.  Only the images in use are held
    (RgbdSensorDiscrete would also hold a 16-bit depth image, rendering depth
    twice per frame), so each frame costs one colour render, plus one depth
    render for the head when a system asks for it (``head_depth_wanted``) and
    a label render only with ``label_image``.  Returns (output ports, input
    ports) to export."""
    bodies = {"head": HEAD_CAMERA_LINK, "wrist": "right_D405_link"}
    configs = {"head": scenario.head_camera, "wrist": scenario.wrist_camera}
    outputs, inputs = {}, {}
    for name, cfg in configs.items():
        if not camera_rendered(scenario, name):
            continue
        body = plant.GetBodyByName(bodies[name], robot)
        sensor = builder.AddNamedSystem(f"{name}_camera", make_camera(
            cfg, plant.GetBodyFrameIdOrThrow(body.index())))
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        outputs[f"{name}_rgb"] = _held(builder, f"{name}_rgb_hold",
                                       sensor.color_image_output_port(), cfg,
                                       ImageRgba8U()).GetOutputPort("image")
        if name != "head":
            continue
        depth = _held(builder, "head_depth_hold", sensor.depth_image_32F_output_port(), cfg,
                      ImageDepth32F())
        outputs["head_depth"] = depth.GetOutputPort("image")
        inputs["head_depth_wanted"] = depth.GetInputPort("render_wanted")
        if cfg.label_image:
            outputs["head_label"] = _held(builder, "head_label_hold",
                                          sensor.label_image_output_port(), cfg,
                                          ImageLabel16I()).GetOutputPort("image")
    return outputs, inputs


def MakeGiveStation(scenario: Scenario, meshcat=None, gains: PdGains | None = None,
                    include_human: bool = True):
    """Build the station Diagram for ``scenario`` (see the module docstring).

    ``include_human=False`` leaves the human out (physics tests of the robot)."""
    builder = DiagramBuilder()
    plant_config = MultibodyPlantConfig(time_step=scenario.time_step,
                                        discrete_contact_approximation=(
                                            scenario.plant.discrete_contact_approximation),
                                        contact_model=scenario.plant.contact_model)
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    plant.set_name("plant")
    scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(RenderEngineVtkParams()))
    parser = Parser(plant)
    add_give_models_package(parser)
    robot = _add_robot(plant, parser, gains or PdGains())
    _add_table_and_fruits(plant, parser, scenario)
    human = None
    if include_human:
        from give_drake.station.human_model import add_human
        human = add_human(plant, parser, participant_for(scenario))
    plant.Finalize()
    _filter_robot_self_collisions(plant, scene_graph, robot)

    names = robot_joint_names(plant, robot)
    q_home = home_positions(names)
    plant.SetDefaultPositions(robot, q_home)

    cameras, camera_inputs = _add_cameras(builder, plant, scene_graph, scenario, robot)

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                       MeshcatVisualizerParams(
                                           role=Role.kIllustration,
                                           publish_period=MESHCAT_PUBLISH_PERIOD_S))

    builder.ExportInput(plant.get_desired_state_input_port(robot), "robot_desired_state")
    for port_name, port in camera_inputs.items():
        builder.ExportInput(port, port_name)
    if human is not None:
        builder.ExportInput(plant.get_desired_state_input_port(human), "human_desired_state")
        builder.ExportOutput(plant.get_state_output_port(human), "human_state")
    builder.ExportOutput(plant.get_state_output_port(robot), "robot_state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    for port_name, port in cameras.items():
        builder.ExportOutput(port, port_name)
    station = builder.Build()
    station.set_name("give_station")
    return station


def station_plant(station):
    return station.GetSubsystemByName("plant")
