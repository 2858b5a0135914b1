"""HandGestureSystem: ports, config errors, oracle, learned (held-out acceptance), mediapipe."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from give_drake.bench.hand import evaluate, heldout_frames, metrics
from give_drake.training.hand_data import StationRenderer, render_heldout
from give_drake.perception.hand_gesture_system import (HandGestureSystem, PerceptionConfig,
                                            head_camera_parameters)
from give_drake.common.hand_types import HandObservation
from extras import require_extra
from give_drake.common.paths import REPO_ROOT
from give_drake.scenario import ScenarioError

WEIGHTS = REPO_ROOT / "models" / "hand_net.pt"


@pytest.fixture(scope="module")
def renderer():
    return StationRenderer(participant_name="unseen_1", label_image=True)


@pytest.fixture(scope="module")
def actor(renderer):
    from give_drake.diagram.builder import target_position
    from give_drake.station.human_actor import HumanActorConfig
    return renderer.make_actor(HumanActorConfig(), target_position(renderer.scenario), seed=3)


def make(renderer, **config):
    return HandGestureSystem(PerceptionConfig(**config), renderer.X_WC, renderer.K, (640, 480),
                             plant=renderer.plant, human_instance=renderer.human)


def rgba(rgb: np.ndarray) -> ImageRgba8U:
    image = ImageRgba8U(rgb.shape[1], rgb.shape[0])
    image.mutable_data[:, :, :3] = rgb
    image.mutable_data[:, :, 3] = 255
    return image


def depth_image(depth: np.ndarray) -> ImageDepth32F:
    image = ImageDepth32F(depth.shape[1], depth.shape[0])
    image.mutable_data[:, :, 0] = depth
    return image


def observe_with_ports(system, rgb=None, depth=None, body_poses=None, time=0.2):
    """FixValue the inputs, run the periodic updates up to ``time``, Eval the output."""
    context = system.CreateDefaultContext()
    if rgb is not None:
        system.GetInputPort("rgb_image").FixValue(context, rgb)
    if depth is not None:
        system.GetInputPort("depth_image").FixValue(context, depth)
    if body_poses is not None:
        system.GetInputPort("body_poses").FixValue(context, body_poses)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(time)
    return system.GetOutputPort("hand_observation").Eval(context)


def pose(renderer, actor, name):
    renderer.set_human(actor.pose_positions(name))
    return renderer.render(), list(renderer.plant.get_body_poses_output_port().Eval(
        renderer.plant_context))


# --- configuration ---------------------------------------------------------------------

def test_config_loads_from_yaml_and_bad_configs_name_the_field(renderer, tmp_path):
    config = yaml_load_typed(schema=PerceptionConfig, data="backend: oracle\noracle_noise_px: 3.5\n"
                             "gesture: {reach_lo: 0.4}\n")
    assert config.backend == "oracle" and config.oracle_noise_px == 3.5
    assert config.gesture.reach_lo == 0.4
    with pytest.raises(ValueError, match="PerceptionConfig.backend: unknown backend 'yolo'"):
        make(renderer, backend="yolo")
    with pytest.raises(ScenarioError, match="field 'perception.weights': .*missing.pt: weights "
                       "file not found"):
        make(renderer, backend="learned", weights=str(tmp_path / "missing.pt"))
    with pytest.raises(ValueError, match="oracle_keypoint_dropout"):
        make(renderer, backend="oracle", oracle_keypoint_dropout=1.5)
    with pytest.raises(ValueError, match="needs the plant"):
        HandGestureSystem(PerceptionConfig(backend="oracle"), renderer.X_WC, renderer.K)


def test_ports_and_camera_parameters(renderer):
    system = make(renderer, backend="oracle")
    assert {system.get_input_port(i).get_name() for i in range(system.num_input_ports())} == {
        "rgb_image", "depth_image", "body_poses"}
    assert system.GetOutputPort("hand_observation").Allocate().get_value().gesture == "none"
    X_WC, info = head_camera_parameters(renderer.station)
    assert np.allclose(X_WC.GetAsMatrix4(), renderer.X_WC.GetAsMatrix4())
    assert (info.width(), info.height()) == (640, 480)
    assert np.allclose(info.intrinsic_matrix(), renderer.K)


# --- oracle ----------------------------------------------------------------------------

def test_oracle_keypoints_land_on_the_rendered_hand(renderer, actor):
    """The projected true keypoints fall on the label image's hand region."""
    hand_labels = renderer.hand_body_labels()
    for name in ("pointing", "handover", "relaxed"):
        rgb, poses = pose(renderer, actor, name)
        hand = np.isin(renderer.render_label(), hand_labels)
        observation = observe_with_ports(make(renderer, backend="oracle", oracle_noise_px=0.0),
                                         rgba(rgb), body_poses=poses)
        assert observation.hand_present
        uv = np.round(observation.keypoints_px).astype(int)
        near_hand = [hand[max(v - 2, 0):v + 3, max(u - 2, 0):u + 3].any() for u, v in uv]
        assert np.mean(near_hand) >= 0.9, name
        ys, xs = np.nonzero(hand)
        assert xs.min() - 3 <= uv[:, 0].min() and uv[:, 0].max() <= xs.max() + 3
        assert ys.min() - 3 <= uv[:, 1].min() and uv[:, 1].max() <= ys.max() + 3


def test_oracle_noise_and_dropout_follow_the_config(renderer, actor):
    rgb, poses = pose(renderer, actor, "pointing")
    exact = make(renderer, backend="oracle", oracle_noise_px=0.0)
    noisy = make(renderer, backend="oracle", oracle_noise_px=3.0, oracle_keypoint_dropout=0.2)
    truth, _ = exact.observe(rgb, body_poses=poses)
    errors, dropped = [], 0
    for k in range(40):
        observation, _ = noisy.observe(rgb, body_poses=poses, frame_index=k)
        missing = observation.confidence == 0
        dropped += missing.sum()
        assert np.all(np.isnan(observation.keypoints_px[missing]))
        errors.append(observation.keypoints_px[~missing] - truth.keypoints_px[~missing])
    errors = np.concatenate(errors)
    assert np.std(errors) == pytest.approx(3.0, rel=0.15)
    assert dropped / (40 * 21) == pytest.approx(0.2, abs=0.06)
    again, _ = noisy.observe(rgb, body_poses=poses, frame_index=3)
    first, _ = noisy.observe(rgb, body_poses=poses, frame_index=3)
    assert np.array_equal(np.nan_to_num(again.keypoints_px), np.nan_to_num(first.keypoints_px))
    gone = make(renderer, backend="oracle", oracle_frame_dropout=1.0)
    assert not gone.observe(rgb, body_poses=poses)[0].hand_present


def test_oracle_gestures_on_the_actor_poses(renderer, actor):
    system = make(renderer, backend="oracle", oracle_noise_px=1.0)
    for name, gesture in (("pointing", "pointing"), ("handover", "open_palm"),
                          ("relaxed", "other")):
        rgb, poses = pose(renderer, actor, name)
        assert system.observe(rgb, body_poses=poses)[0].gesture == gesture, name


# --- learned ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def learned(renderer):
    return make(renderer, backend="learned")


def test_learned_periodic_update_reads_the_frame_and_depth_gives_3d(renderer, actor, learned):
    rgb, _ = pose(renderer, actor, "handover")
    uv_true, p_C_true = renderer.keypoints()
    depth = renderer.render_depth()
    observation = observe_with_ports(learned, rgba(rgb), depth_image(depth), time=0.25)
    assert isinstance(observation, HandObservation)
    assert observation.hand_present and observation.gesture == "open_palm"
    assert observation.time == pytest.approx(0.205)
    assert np.mean(np.linalg.norm(observation.keypoints_px - uv_true, axis=1)) < 6.0
    p_C = observation.keypoints_camera
    assert p_C.shape == (21, 3) and observation.keypoints_world.shape == (21, 3)
    ok = np.all(np.isfinite(p_C), axis=1)
    assert ok.sum() >= 15
    assert np.median(np.linalg.norm(p_C[ok] - p_C_true[ok], axis=1)) < 0.03
    p_W_true = renderer.keypoints_world()
    assert np.median(np.linalg.norm(observation.keypoints_world[ok] - p_W_true[ok], axis=1)) < 0.03


def test_no_hand_black_and_corrupt_frames_never_raise(renderer, learned):
    renderer.set_human(_out_of_view_q(renderer))
    empty_scene = renderer.render()
    frames = {"no hand": rgba(empty_scene), "black": rgba(np.zeros((480, 640, 3), np.uint8)),
              "noise": rgba(np.random.default_rng(0).integers(0, 256, (480, 640, 3), np.uint8)),
              "tiny": ImageRgba8U(4, 4), "wrong size": ImageRgba8U(320, 240),
              "empty": ImageRgba8U()}
    for name, image in frames.items():
        observation = observe_with_ports(learned, image)
        assert not observation.hand_present, name
        assert observation.gesture == "none", name
    unconnected = observe_with_ports(learned)
    assert not unconnected.hand_present and unconnected.gesture == "none"


def _out_of_view_q(renderer):
    from give_drake.training.hand_data import HandDataConfig, PoseSampler
    return PoseSampler(renderer, HandDataConfig(), np.random.default_rng(0))._out_of_view()


@pytest.fixture(scope="module")
def heldout():
    """Scripted episodes of both unseen participants (never used for training)."""
    return heldout_frames(frames_per_participant=24, seed=500)


def test_learned_meets_the_accuracy_targets_on_unseen_participants(heldout):
    """Acceptance: mean keypoint error <= 6 px, gesture accuracy >= 95 % (640 x 480)."""
    for tracking in (False, True):
        result = metrics(heldout, evaluate(heldout, "learned", tracking=tracking))
        assert result["detection_rate"] >= 0.95, result
        assert result["kp_mean_px"] <= 6.0, result
        assert result["gesture_acc_all"] >= 0.95, result
        assert result["gesture_n_pointing"] >= 5 and result["gesture_n_open_palm"] >= 5


def test_the_accuracy_check_can_fail(heldout):
    """The exact oracle scores ~0 px and 100 %; with 15 px noise it fails the check."""
    exact = metrics(heldout, evaluate(heldout, "oracle", oracle_noise_px=0.0))
    assert exact["kp_mean_px"] < 1e-6 and exact["gesture_acc_all"] == 1.0
    noisy = metrics(heldout, evaluate(heldout, "oracle", oracle_noise_px=15.0))
    assert noisy["kp_mean_px"] > 6.0 and noisy["gesture_acc_all"] < 0.95


# --- mediapipe ---------------------------------------------------------------------------

def test_mediapipe_finds_21_keypoints_on_the_open_palm(renderer, actor):
    require_extra("mediapipe")          # installed by make (--no-deps): a failure in CI when missing
    rgb, _ = pose(renderer, actor, "handover")
    uv_true, _ = renderer.keypoints()
    system = make(renderer, backend="mediapipe")
    observation = observe_with_ports(system, rgba(rgb))
    assert observation.hand_present
    assert observation.keypoints_px.shape == (21, 2)
    assert np.mean(np.linalg.norm(observation.keypoints_px - uv_true, axis=1)) < 25.0


# --- in the station ------------------------------------------------------------------------

def test_in_the_station_it_reports_pointing_while_the_human_points():
    """Wired to the head camera of a simulated station (as the diagram will),
    the learned backend reports the scripted pointing gesture."""
    from pydrake.systems.framework import DiagramBuilder

    from give_drake.diagram.builder import target_position
    from give_drake.station.human_actor import HumanActor, HumanPhase
    from give_drake.common.paths import DEFAULT_SCENARIO
    from give_drake.scenario import load_scenario
    from give_drake.station.builder import (MakeGiveStation, home_positions, robot_joint_names,
                                    station_plant)

    scenario = load_scenario(DEFAULT_SCENARIO)
    scenario.wrist_camera.enabled = False
    scenario.human_actor.onset_delay_jitter = 0.0
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeGiveStation(scenario))
    plant = station_plant(station)
    human = plant.GetModelInstanceByName("human")
    actor = builder.AddSystem(HumanActor(
        plant, human, scenario.human_actor, scenario.human.pointing_hand_position,
        target_position(scenario), scenario.human.handover_palm_position, seed=1))
    builder.Connect(actor.GetOutputPort("human_desired_state"),
                    station.GetInputPort("human_desired_state"))
    X_WC, info = head_camera_parameters(station)
    config = PerceptionConfig(update_period=1.0 / scenario.head_camera.rate_hz,
                              update_offset=scenario.time_step)
    system = builder.AddSystem(HandGestureSystem(config, X_WC, info))
    builder.Connect(station.GetOutputPort("head_rgb"), system.GetInputPort("rgb_image"))
    builder.Connect(station.GetOutputPort("head_depth"), system.GetInputPort("depth_image"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    robot = plant.GetModelInstanceByName("r1_lite")
    q_home = home_positions(robot_joint_names(plant, robot))
    station.GetInputPort("robot_desired_state").FixValue(
        station.GetMyContextFromRoot(context), np.concatenate([q_home, 0 * q_home]))
    simulator = Simulator(diagram, context)
    seen = []
    for t in np.arange(0.3, 3.5, 0.2):
        simulator.AdvanceTo(t)
        observation = system.GetOutputPort("hand_observation").Eval(
            system.GetMyContextFromRoot(context))
        phase = actor.GetOutputPort("phase").Eval(actor.GetMyContextFromRoot(context))
        seen.append((phase, observation))
    assert all(obs.hand_present for _, obs in seen)
    assert all(obs.gesture != "pointing" for phase, obs in seen if phase == HumanPhase.RELAXED)
    pointing = [obs for phase, obs in seen if phase == HumanPhase.POINTING]
    assert len(pointing) >= 4 and all(obs.gesture == "pointing" for obs in pointing)
    last = pointing[-1]
    assert 0 < t - last.time <= 0.2 and last.keypoints_world is not None
    tip_W = last.keypoints_world[8]
    assert np.linalg.norm(tip_W - actor.pointing_origin_W()) < 0.15    # near the index finger
