"""PolicySystem backend ``flow``: a checkpoint in, valid chunks out, privileged ports unconnected."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.common.weights_manifest import WeightsFileError, file_digest, record_weights
from give_drake.policy.flow.checkpoint import save_checkpoint
from give_drake.policy.flow.configuration_flow import FlowPolicyConfig
from give_drake.policy.flow.flow_backend import FlowBackend
from give_drake.policy.flow.modeling_flow import FlowPolicy
from give_drake.policy.flow.processor_flow import WordVocabulary
from give_drake.policy.config import PolicyConfig
from give_drake.policy.flow.config import FlowBackendConfig
from give_drake.policy.factory import make_backend
from give_drake.policy.observation import PolicyObservation
from give_drake.policy.policy_system import PolicySystem
from give_drake.scenario import load_scenario
from planning.robot_model import ArmModel

BASE = "Pick up the target object."
SMALL = dict(head_size=(24, 32), wrist_size=(12, 16), head_widths=(8, 8), wrist_widths=(8,),
             context_dim=32, head_hidden=32, head_blocks=1, time_dim=8, text_dim=8,
             max_words=12, horizon=6, euler_steps=4)
TCP_STATS = {"action_mean": [0.6, -0.2, 0.9, 1, 0, 0, 0, 1, 0, 0.05],
             "action_std": [0.05] * 10}


@pytest.fixture(scope="module")
def scenario_and_plant(fruit_plant):
    scenario = load_scenario(DEFAULT_SCENARIO)
    scenario.vgp.mode = "ray"         # the 'give' variant's overlay (the default is depth_adaptive)
    return scenario, fruit_plant


def _checkpoint(tmp_path, variant="give", target_mark_hold_s=0.0):
    config = FlowPolicyConfig(variant=variant, target_mark_hold_s=target_mark_hold_s, **SMALL)
    vocab = WordVocabulary.build([BASE, "Gesture: pointing. Task: pick."])
    path = tmp_path / f"{variant}_{target_mark_hold_s:g}.pt"
    save_checkpoint(path, FlowPolicy(config, vocab.size, TCP_STATS), vocab, BASE, half=True)
    return path


def _flow(path, **extra) -> PolicyConfig:
    return PolicyConfig(backend="flow", flow=FlowBackendConfig(checkpoint=str(path)), **extra)


def _image(width, height, value):
    image = ImageRgba8U(width, height)
    image.mutable_data[...] = value
    return image


def _run(system, until=1.2, images=True):
    context = system.CreateDefaultContext()
    arm = ArmModel("right")
    system.GetInputPort("arm_state").FixValue(context, np.r_[arm.q_home, np.zeros(6)])
    system.GetInputPort("robot_state").FixValue(context, np.r_[np.zeros(7), arm.q_home, 0.1])
    system.GetInputPort("instruction").FixValue(context, BASE + " Gesture: pointing.")
    if images:
        system.GetInputPort("augmented_image").FixValue(context, _image(640, 480, 90))
    system.GetInputPort("wrist_image").FixValue(context, _image(320, 240, 30))
    Simulator(system, context).AdvanceTo(until)
    return context


def test_emits_valid_chunks_with_the_privileged_ports_unconnected(scenario_and_plant, tmp_path):
    scenario, plant = scenario_and_plant
    config = _flow(_checkpoint(tmp_path), replan_period=0.5)
    system = PolicySystem(plant, scenario, config)
    assert isinstance(system.backend, FlowBackend)
    context = _run(system)
    for port in ("body_poses", "human_phase", "palm"):
        assert not system.GetInputPort(port).HasValue(context)
    assert system.GetOutputPort("policy_error").Eval(context)[0] == 0.0
    chunk = system.GetOutputPort("action_chunk").Eval(context)
    assert chunk.validation_error() is None
    assert chunk.horizon == 6 and chunk.start_time == pytest.approx(1.0)
    assert chunk.step == pytest.approx(0.1)
    assert system.GetOutputPort("policy_compute_time").Eval(context)[0] > 0.0


def test_a_missing_camera_holds_the_robot_and_reports(scenario_and_plant, tmp_path):
    scenario, plant = scenario_and_plant
    config = _flow(_checkpoint(tmp_path))
    system = PolicySystem(plant, scenario, config)
    context = _run(system, until=0.2, images=False)
    assert system.GetOutputPort("policy_error").Eval(context)[0] == 1.0
    assert system.GetOutputPort("action_chunk").Eval(context).is_empty


def test_before_the_first_camera_frame_it_holds_without_an_error(scenario_and_plant, tmp_path):
    scenario, plant = scenario_and_plant
    system = PolicySystem(plant, scenario, _flow(_checkpoint(tmp_path)))
    context = system.CreateDefaultContext()
    arm = ArmModel("right")
    system.GetInputPort("arm_state").FixValue(context, np.r_[arm.q_home, np.zeros(6)])
    system.GetInputPort("robot_state").FixValue(context, np.r_[np.zeros(7), arm.q_home, 0.1])
    system.GetInputPort("instruction").FixValue(context, BASE)
    system.GetInputPort("augmented_image").FixValue(context, ImageRgba8U(0, 0))
    system.GetInputPort("wrist_image").FixValue(context, ImageRgba8U(0, 0))
    Simulator(system, context).AdvanceTo(0.6)
    assert system.GetOutputPort("policy_error").Eval(context)[0] == 0.0
    assert system.GetOutputPort("action_chunk").Eval(context).is_empty
    system.GetInputPort("augmented_image").FixValue(context, _image(640, 480, 90))
    system.GetInputPort("wrist_image").FixValue(context, _image(320, 240, 30))
    Simulator(system, context).AdvanceTo(1.2)
    assert not system.GetOutputPort("action_chunk").Eval(context).is_empty


def test_variants_read_their_own_instruction(tmp_path):
    obs = PolicyObservation(time=0.0, arm_q=np.zeros(6), arm_v=np.zeros(6),
                            instruction=BASE + " Gesture: pointing.")
    assert FlowBackend(_checkpoint(tmp_path, "give")).instruction(obs) == obs.instruction
    assert FlowBackend(_checkpoint(tmp_path, "vgp_ray")).instruction(obs) == BASE
    assert FlowBackend(_checkpoint(tmp_path, "give")).instruction(
        dc.replace(obs, instruction="")) == BASE


def test_the_episode_record_names_the_variant_and_the_checkpoint(tmp_path):
    path = _checkpoint(tmp_path, "vgp_keypoints")
    record = FlowBackend(path).model_record()
    assert record == {"backend": "flow", "variant": "vgp_keypoints", "checkpoint": str(path),
                      "sha256": file_digest(path)["sha256"]}


def test_reset_makes_chunks_repeat(tmp_path):
    backend = FlowBackend(_checkpoint(tmp_path))
    obs = PolicyObservation(time=0.5, arm_q=np.zeros(6), arm_v=np.zeros(6),
                            robot_state=np.zeros(14), instruction=BASE,
                            augmented_image=np.zeros((480, 640, 3), np.uint8),
                            wrist_image=np.zeros((240, 320, 3), np.uint8))
    first = backend.act(obs)
    assert not np.allclose(backend.act(obs).tcp_positions, first.tcp_positions)   # new noise
    backend.reset()
    np.testing.assert_allclose(backend.act(obs).tcp_positions, first.tcp_positions)


def test_a_listed_checkpoint_that_changed_is_refused_in_one_line(tmp_path):
    path = _checkpoint(tmp_path)
    record_weights(path)
    FlowBackend(path)                                # listed and intact: loads
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x5A
    path.write_bytes(bytes(data))
    with pytest.raises(WeightsFileError) as error:
        FlowBackend(path)
    message = str(error.value)
    assert "SHA-256 differs" in message and "give_drake.train" in message and "\n" not in message


def test_a_scenario_drawing_another_overlay_is_refused(scenario_and_plant, tmp_path):
    scenario, plant = scenario_and_plant
    assert scenario.vgp.mode == "ray"
    config = _flow(_checkpoint(tmp_path, "baseline"))
    with pytest.raises(ValueError, match=r"vgp.mode 'none'.*vgp.mode 'ray' \(add --set vgp.mode=none\)"):
        make_backend(plant, scenario, config)
    with pytest.raises(ValueError, match="no such checkpoint"):
        make_backend(plant, scenario, _flow("no/such.pt"))


def test_a_scenario_drawing_another_target_mark_is_refused(scenario_and_plant, tmp_path):
    scenario, plant = scenario_and_plant
    assert scenario.vgp.target_mark_hold_s == 0.0
    marked = _flow(_checkpoint(tmp_path, target_mark_hold_s=30.0))
    with pytest.raises(ValueError, match=r"target_mark_hold_s 30, but the scenario draws 0 "
                                         r"\(add --set vgp.target_mark_hold_s=30\)"):
        make_backend(plant, scenario, marked)
    make_backend(plant, dc.replace(scenario, vgp=dc.replace(scenario.vgp, target_mark_hold_s=30.0)),
                 marked)
    with pytest.raises(ValueError, match="target_mark_hold_s 0, but the scenario draws 30"):
        make_backend(plant, dc.replace(scenario, vgp=dc.replace(scenario.vgp,
                                                                target_mark_hold_s=30.0)),
                     _flow(_checkpoint(tmp_path)))


def test_the_diagram_gives_the_flow_backend_no_privileged_input(tmp_path):
    from give_drake.diagram.builder import MakeGiveDiagram

    scenario = load_scenario(DEFAULT_SCENARIO)
    scenario.vgp.mode = "ray"         # the 'give' variant's overlay (the default is depth_adaptive)
    scenario.policy = _flow(_checkpoint(tmp_path))
    give = MakeGiveDiagram(scenario)
    policy = give.system("policy")
    context = policy.GetMyContextFromRoot(give.diagram.CreateDefaultContext())
    for port in ("body_poses", "human_phase", "palm"):
        assert not policy.GetInputPort(port).HasValue(context), port
    for port in ("augmented_image", "wrist_image", "robot_state", "instruction", "arm_state"):
        assert policy.GetInputPort(port).HasValue(context), port
    assert give.system("visual_prompt").num_abstract_states() == 0
    assert not give.diagram.HasOutputPort("target_mark_px")


def test_a_marked_checkpoint_runs_in_a_diagram_that_keeps_the_mark(tmp_path):
    from give_drake.diagram.builder import MakeGiveDiagram

    scenario = load_scenario(DEFAULT_SCENARIO)
    scenario.vgp.mode, scenario.vgp.target_mark_hold_s = "ray", 30.0
    scenario.policy = _flow(_checkpoint(tmp_path, target_mark_hold_s=30.0))
    give = MakeGiveDiagram(scenario)
    assert give.system("visual_prompt").num_abstract_states() == 1
    assert give.diagram.HasOutputPort("target_mark_px")          # exported and recorded
    recorder = give.system("give_recorder")
    context = recorder.GetMyContextFromRoot(give.diagram.CreateDefaultContext())
    assert recorder.GetInputPort("target_mark_px").HasValue(context)


def test_a_negative_noise_scale_is_refused(tmp_path):
    with pytest.raises(ValueError, match="policy.flow.noise_scale must be >= 0, got -0.5"):
        FlowBackend(_checkpoint(tmp_path), noise_scale=-0.5)


def test_it_replans_once_per_chunk_unless_told_otherwise(scenario_and_plant, tmp_path):
    scenario, plant = scenario_and_plant
    path = _checkpoint(tmp_path)                       # horizon 6, a waypoint every 0.1 s
    assert FlowBackend(path).replan_period == pytest.approx(0.5)
    assert FlowBackend(path, replan_period=0.3).replan_period == pytest.approx(0.3)
    config = _flow(path, replan_period=0.2)            # the other backends' period
    assert PolicySystem(plant, scenario, config).replan_period == pytest.approx(0.5)
    config.flow.replan_period = 0.3
    system = PolicySystem(plant, scenario, config)
    assert system.replan_period == pytest.approx(0.3)
    context = _run(system, until=0.95)
    assert system.GetOutputPort("action_chunk").Eval(context).start_time == pytest.approx(0.9)
    for bad in (0.8, -0.1):
        with pytest.raises(ValueError, match=r"policy.flow.replan_period must be in \(0, 0.50\] s"):
            FlowBackend(path, replan_period=bad)
