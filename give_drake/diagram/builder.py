"""The whole GIVE diagram: station + human actor + robot controllers.

``MakeGiveDiagram(scenario, meshcat=None)`` wires

    HumanActor ──► station.human_desired_state
    station.robot_state ──► RobotStateDemux ──► (controllers)
    RobotCommandMux ──► station.robot_desired_state

and returns ``GiveDiagram`` (the Diagram plus handles to its parts).  Until a
policy is configured the RobotCommandMux has its arm inputs unconnected, which
holds every joint at the home pose (the hold-still controller).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from give_drake.control.chunk_smoother_system import ChunkSmootherSystem
from give_drake.monitoring.episode_monitor import EpisodeMonitor
from give_drake.perception.hand_gesture_system import HandGestureSystem
from give_drake.station.human_actor import HumanActor
from give_drake.prompt.semantic_intent_system import SemanticIntentSystem
from give_drake.prompt.visual_prompt_system import VisualPromptSystem
from give_drake.control.safety_signals import SafetyStopSignal
from give_drake.control.human_for_safety import TrueHumanForSafety
from give_drake.control.safety_filter_system import SafetyFilterSystem
from give_drake.policy.config import DEPTH_EVERY_FRAME, PRIVILEGED_BACKENDS
from give_drake.policy.policy_image_system import PolicyImageSystem
from give_drake.policy.policy_system import PolicySystem
from planning.robot_model import ArmModel
from give_drake.diagram.depth_demand import DepthDemand
from give_drake.diagram.image_recorder import ImageRecorder
from give_drake.diagram.give_record import GiveLog, give_section
from give_drake.diagram.give_recorder import AddGiveRecorder
from give_drake.station.robot_command import RobotCommandMux, RobotStateDemux
from give_drake.common.camera import head_camera_info, head_camera_pose
from give_drake.scenario import Scenario
from give_drake.scenario import FRUIT_REST_HEIGHT
from give_drake.station.builder import (MakeGiveStation, participant_for, home_positions,
                                robot_joint_names, station_plant)


@dc.dataclass
class GiveDiagram:
    diagram: object
    station: object
    plant: object
    human_actor: object
    command_mux: object
    state_demux: object
    scenario: Scenario
    monitor: object = None
    sinks: dict = dc.field(default_factory=dict)
    give_log: GiveLog | None = None

    @property
    def video(self):
        return self.sinks.get("head_rgb")

    def episode_results(self, context) -> dict:
        """What the monitoring systems, the safety filter and the GIVE recorder
        measured, for the episode record (``metrics``, ``safety``, ``give``,
        ``trajectory``)."""
        results = {"metrics": self.monitor.results(context)} if self.monitor else {}
        if self.give_log is not None:
            give = give_section(self.give_log, self.human_actor.phase_log(context),
                                self.scenario.target, self.scenario.head_camera.enabled)
            results["trajectory"] = {"joints": "right arm joints 1-6 (rad)",
                                     "samples": give.pop("arm")}
            results["give"] = give
        if self.diagram.HasSubsystemNamed("safety_filter"):
            results["safety"] = self.system("safety_filter").record(context)
        if self.diagram.HasSubsystemNamed("policy"):
            policy = self.system("policy")
            results["policy_error_reason"] = policy.error_reason(context)
            model = getattr(policy.backend, "model_record", None)
            if model is not None:
                results["policy_model"] = model()
            decision = getattr(policy.backend, "decision_record", None)
            if decision is not None:
                results["policy_decision"] = _with_localisation_errors(decision(), self.scenario)
        return results

    def close_recorders(self) -> None:
        for sink in self.sinks.values():
            sink.close()

    def system(self, name: str):
        return self.diagram.GetSubsystemByName(name)


def _with_localisation_errors(decision: dict, scenario: Scenario) -> dict:
    """The decision record plus, per estimated object, the horizontal distance (m)
    from its estimated centre to where the scenario placed it (the simulator's
    truth, for the record only: the policy never sees it)."""
    placed = {p.name: scenario.object_xy(p) for p in scenario.objects}
    decision["xy_error_m"] = {
        name: float(np.hypot(*(np.asarray(centre[:2]) - placed[name])))
        for name, centre in decision.get("estimated_centres", {}).items() if name in placed}
    return decision


def target_position(scenario: Scenario) -> np.ndarray:
    placement = scenario.target_placement()
    x, y = scenario.object_xy(placement)
    return np.array([x, y, scenario.table.height + FRUIT_REST_HEIGHT[placement.name]])


def head_camera_pose_and_info(scenario, plant):
    """X_WC of the head camera (the torso never moves) and its CameraInfo."""
    return head_camera_pose(plant), head_camera_info(scenario.head_camera)


def depth_on_demand(scenario: Scenario) -> bool:
    """Whether the head depth is rendered only after pointing frames (DepthDemand);
    the grounded policy localises the fruits in every frame's depth."""
    return scenario.head_camera.depth_on_demand and scenario.policy.backend not in DEPTH_EVERY_FRAME


def _add_perception_and_prompt(builder, scenario, station, plant) -> dict:
    """head camera -> HandGestureSystem -> VisualPromptSystem (VGP) and
    SemanticIntentSystem (SIP); returns the ports the policy reads."""
    X_WC, info = head_camera_pose_and_info(scenario, plant)
    human = plant.GetModelInstanceByName("human")
    # Read each frame right after the camera renders it.
    perception = dc.replace(scenario.perception, update_period=1.0 / scenario.head_camera.rate_hz,
                            update_offset=scenario.time_step)
    hand = builder.AddNamedSystem("hand_gesture", HandGestureSystem(
        perception, X_WC, info, plant=plant, human_instance=human))
    builder.Connect(station.GetOutputPort("head_rgb"), hand.GetInputPort("rgb_image"))
    builder.Connect(station.GetOutputPort("head_depth"), hand.GetInputPort("depth_image"))
    builder.Connect(station.GetOutputPort("body_poses"), hand.GetInputPort("body_poses"))
    vgp = builder.AddNamedSystem("visual_prompt", VisualPromptSystem(
        scenario.vgp, info, X_WC, frame_period=perception.update_period))
    builder.Connect(station.GetOutputPort("head_rgb"), vgp.GetInputPort("rgb_image"))
    builder.Connect(station.GetOutputPort("head_depth"), vgp.GetInputPort("depth_image"))
    builder.Connect(hand.GetOutputPort("hand_observation"), vgp.GetInputPort("hand_observation"))
    sip = builder.AddNamedSystem("semantic_intent", SemanticIntentSystem(scenario.prompt))
    builder.Connect(hand.GetOutputPort("hand_observation"), sip.GetInputPort("hand_observation"))
    builder.Connect(station.GetOutputPort("head_rgb"), sip.GetInputPort("rgb_image"))
    builder.Connect(vgp.GetOutputPort("augmented_image"), sip.GetInputPort("augmented_image"))
    builder.Connect(vgp.GetOutputPort("ray_endpoint_px"), sip.GetInputPort("ray_endpoint_px"))
    policy_image = builder.AddNamedSystem("policy_head_image",
                                          PolicyImageSystem(scenario.policy.image_size_hw))
    builder.Connect(vgp.GetOutputPort("augmented_image"), policy_image.GetInputPort("image"))
    ports = {"hand_observation": hand.GetOutputPort("hand_observation"),
             "policy_head_image": policy_image.GetOutputPort("policy_image"),
             "augmented_image": vgp.GetOutputPort("augmented_image"),
             "ray_endpoint_px": vgp.GetOutputPort("ray_endpoint_px"),
             "ray_hit_W": vgp.GetOutputPort("ray_hit_W"),
             "instruction": sip.GetOutputPort("instruction"),
             "semantic_state": sip.GetOutputPort("semantic_state")}
    if scenario.vgp.target_mark_hold_s > 0:
        ports["target_mark_px"] = vgp.GetOutputPort("target_mark_px")
    for name, port in ports.items():
        builder.ExportOutput(port, name)
    if depth_on_demand(scenario):
        ray_gestures = ("pointing",) if scenario.vgp.mode == "depth_adaptive" else ()
        demand = builder.AddNamedSystem("depth_demand", DepthDemand(ray_gestures))
        builder.Connect(hand.GetOutputPort("hand_observation"),
                        demand.GetInputPort("hand_observation"))
        builder.Connect(demand.GetOutputPort("depth_wanted"),
                        station.GetInputPort("head_depth_wanted"))
    pose = builder.AddNamedSystem("head_camera_pose", ConstantValueSource(AbstractValue.Make(X_WC)))
    ports.update(head_rgb=station.GetOutputPort("head_rgb"),
                 head_depth=station.GetOutputPort("head_depth"),
                 head_camera_pose=pose.get_output_port())
    return ports


def _add_policy_and_control(builder, scenario, station, plant, actor, demux, mux, prompt,
                            policy_backend=None):
    """PolicySystem -> ChunkSmootherSystem -> SafetyFilterSystem -> RobotCommandMux."""
    policy = builder.AddNamedSystem("policy", PolicySystem(plant, scenario, scenario.policy,
                                                           backend=policy_backend))
    builder.Connect(demux.GetOutputPort("arm_state"), policy.GetInputPort("arm_state"))
    builder.Connect(demux.GetOutputPort("state14"), policy.GetInputPort("robot_state"))
    if scenario.policy.backend in PRIVILEGED_BACKENDS:
        builder.Connect(station.GetOutputPort("body_poses"), policy.GetInputPort("body_poses"))
        builder.Connect(actor.GetOutputPort("phase"), policy.GetInputPort("human_phase"))
        builder.Connect(actor.GetOutputPort("palm"), policy.GetInputPort("palm"))
    for port in ("augmented_image", "instruction", "hand_observation", "ray_endpoint_px",
                 "ray_hit_W", "head_rgb", "head_depth", "head_camera_pose"):
        if port in prompt:
            builder.Connect(prompt[port], policy.GetInputPort(port))
    if station.HasOutputPort("wrist_rgb"):
        builder.Connect(station.GetOutputPort("wrist_rgb"), policy.GetInputPort("wrist_image"))
    smoother = builder.AddNamedSystem("chunk_smoother",
                                      ChunkSmootherSystem(ArmModel("right"), scenario.smoother))
    builder.Connect(policy.GetOutputPort("action_chunk"), smoother.GetInputPort("action_chunk"))
    builder.Connect(demux.GetOutputPort("arm_state"), smoother.GetInputPort("arm_state"))
    safety = _add_safety_filter(builder, scenario, station, plant, actor, demux, mux, smoother)
    return policy, safety


def _add_monitor(builder, scenario, station, plant, actor, demux, policy, safety):
    """EpisodeMonitor; it also tells the actor when the robot holds the fruit
    and when the fruit rests on the palm."""
    monitor = builder.AddNamedSystem("episode_monitor",
                                     EpisodeMonitor(plant, scenario, scenario.monitor))
    for port in ("body_poses", "contact_results"):
        builder.Connect(station.GetOutputPort(port), monitor.GetInputPort(port))
    builder.Connect(demux.GetOutputPort("gripper_width"), monitor.GetInputPort("gripper_width"))
    builder.Connect(actor.GetOutputPort("phase"), monitor.GetInputPort("human_phase"))
    builder.Connect(actor.GetOutputPort("palm"), monitor.GetInputPort("palm"))
    for port in ("robot_has_object", "object_on_palm"):
        builder.Connect(monitor.GetOutputPort(port), actor.GetInputPort(port))
    if policy is not None:
        for port in ("policy_error", "policy_compute_time"):
            builder.Connect(policy.GetOutputPort(port), monitor.GetInputPort(port))
    if safety is not None:
        stop = builder.AddNamedSystem("safety_stop_signal", SafetyStopSignal())
        builder.Connect(safety.GetOutputPort("diagnostics"), stop.GetInputPort("diagnostics"))
        builder.Connect(stop.GetOutputPort("safety_stop"), monitor.GetInputPort("safety_stop"))
    return monitor


def _add_safety_filter(builder, scenario, station, plant, actor, demux, mux, smoother):
    """ChunkSmoother -> SafetyFilter -> RobotCommandMux, with the human's truth
    (perception off) telling the filter where the hand, forearm and palm are."""
    human = plant.GetModelInstanceByName("human")
    truth = builder.AddNamedSystem("human_for_safety", TrueHumanForSafety(
        plant, human, participant_for(scenario).hand_scale))
    builder.Connect(station.GetOutputPort("body_poses"), truth.GetInputPort("body_poses"))
    builder.Connect(actor.GetOutputPort("palm"), truth.GetInputPort("palm"))
    builder.Connect(demux.GetOutputPort("gripper_width"), truth.GetInputPort("gripper_width"))
    safety = builder.AddNamedSystem("safety_filter",
                                    SafetyFilterSystem(ArmModel("right"), scenario.safety))
    builder.Connect(smoother.GetOutputPort("arm_command"), safety.GetInputPort("arm_command"))
    builder.Connect(smoother.GetOutputPort("gripper_command"), safety.GetInputPort("gripper_command"))
    builder.Connect(demux.GetOutputPort("arm_state"), safety.GetInputPort("arm_state"))
    builder.Connect(demux.GetOutputPort("gripper_width"), safety.GetInputPort("gripper_state"))
    for port in ("human_points", "palm", "delivering"):
        builder.Connect(truth.GetOutputPort(port), safety.GetInputPort(port))
    builder.Connect(safety.GetOutputPort("arm_desired_state"), mux.GetInputPort("arm_desired_state"))
    builder.Connect(safety.GetOutputPort("gripper_desired"), mux.GetInputPort("gripper_width"))
    return safety


def make_human_actor(plant, human, scenario: Scenario) -> HumanActor:
    """The scripted participant of ``scenario`` (the default ``human_actor_type``)."""
    return HumanActor(
        plant, human, scenario.human_actor,
        pointing_hand_position_W=np.array(scenario.human.pointing_hand_position),
        target_position_W=target_position(scenario),
        handover_palm_position_W=np.array(scenario.human.handover_palm_position),
        seed=scenario.random_seed)


def MakeGiveDiagram(scenario: Scenario, meshcat=None, recorders: dict | None = None,
                    give_video=None, policy_backend=None,
                    human_actor_factory=None) -> GiveDiagram:
    """Build the diagram.

    Args:
      recorders: maps a station image port to ``(period, sink)`` and adds an
        ImageRecorder feeding ``sink``.
      give_video: a sink the GiveRecorder hands the captioned augmented image
        (a GiveRecorder always logs GIVE's record).
      policy_backend: a backend object given to PolicySystem instead of the one
        ``scenario.policy.backend`` names (tests drive hostile policies this way).
      human_actor_factory: ``(plant, human_instance, scenario) -> LeafSystem`` with
        HumanActor's ports; default ``make_human_actor``.
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeGiveStation(scenario, meshcat))
    plant = station_plant(station)
    robot = plant.GetModelInstanceByName("r1_lite")
    human = plant.GetModelInstanceByName("human")

    actor = builder.AddNamedSystem("human_actor", (human_actor_factory or make_human_actor)(
        plant, human, scenario))
    builder.Connect(actor.GetOutputPort("human_desired_state"),
                    station.GetInputPort("human_desired_state"))

    names = robot_joint_names(plant, robot)
    mux = builder.AddNamedSystem("robot_command", RobotCommandMux(names, home_positions(names)))
    builder.Connect(mux.GetOutputPort("robot_desired_state"),
                    station.GetInputPort("robot_desired_state"))
    demux = builder.AddNamedSystem("robot_state", RobotStateDemux(names))
    builder.Connect(station.GetOutputPort("robot_state"), demux.GetInputPort("robot_state"))
    prompt = _add_perception_and_prompt(builder, scenario, station, plant) \
        if scenario.head_camera.enabled else {}
    policy = safety = None
    if scenario.policy.backend != "none":
        policy, safety = _add_policy_and_control(builder, scenario, station, plant, actor,
                                                 demux, mux, prompt, policy_backend)
    monitor = _add_monitor(builder, scenario, station, plant, actor, demux, policy, safety)
    give_log = AddGiveRecorder(builder, scenario, station, plant, actor,
                               demux.GetOutputPort("arm_state"), prompt, give_video)

    for port in ("head_rgb", "head_depth", "head_label", "wrist_rgb", "body_poses"):
        if station.HasOutputPort(port):
            builder.ExportOutput(station.GetOutputPort(port), port)
    for port in ("phase", "true_gesture"):
        builder.ExportOutput(actor.GetOutputPort(port), f"human_{port}")
    sinks = {}
    for port, (period, sink) in (recorders or {}).items():
        recorder = builder.AddNamedSystem(f"{port}_recorder", ImageRecorder(
            period, sink, offset=scenario.time_step))  # read after the first render
        builder.Connect(station.GetOutputPort(port), recorder.GetInputPort("rgb_image"))
        sinks[port] = sink
    if give_video is not None:
        sinks["give"] = give_video
    diagram = builder.Build()
    diagram.set_name("give")
    return GiveDiagram(diagram, station, plant, actor, mux, demux, scenario, monitor, sinks,
                       give_log)
