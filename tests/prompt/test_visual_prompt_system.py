"""VisualPromptSystem: ports, outputs equal the pure VGP functions, caching."""

import dataclasses as dc

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageRgba8U

from give_drake.bench.prompt import look_at_pose, paint_finger_depth, pointing_finger_W, render_depth
from give_drake.common.hand_types import NUM_KEYPOINTS, HandObservation
from give_drake.prompt.target_mark import marks_over_frames
from give_drake.prompt.vgp import CameraIntrinsics, VgpConfig, augment_image, fixed_k_ray
from give_drake.prompt.visual_prompt_system import VisualPromptSystem

CAMERA = CameraInfo(640, 480, np.radians(73.51))
INTRINSICS = CameraIntrinsics.from_camera_info(CAMERA)
X_WC = look_at_pose([0.55, 0.03, 1.40], [0.95, -0.2, 0.72])


def rgb_image(seed=0) -> ImageRgba8U:
    image = ImageRgba8U(640, 480)
    image.mutable_data[:] = np.random.default_rng(seed).integers(0, 256, (480, 640, 4), np.uint8)
    image.mutable_data[:, :, 3] = 255
    return image


def finger_scene(tip_W=(1.10, -0.10, 1.00), target_W=(0.80, -0.25, 0.72)):
    finger = pointing_finger_W(np.array(tip_W), np.array(target_W))
    points_C = (finger - X_WC[:3, 3]) @ X_WC[:3, :3]
    kp = np.tile(INTRINSICS.project(points_C)[0] + 25.0, (NUM_KEYPOINTS, 1))
    kp[[5, 6, 7, 8]] = INTRINSICS.project(points_C)
    obs = HandObservation(hand_present=True, keypoints_px=kp, confidence=np.ones(NUM_KEYPOINTS),
                          gesture="pointing")
    depth = paint_finger_depth(render_depth(INTRINSICS, X_WC), finger, X_WC, INTRINSICS)
    return obs, depth


def fixed(system, context, obs, rgb=None, depth=None):
    system.GetInputPort("rgb_image").FixValue(context, rgb or rgb_image())
    system.GetInputPort("hand_observation").FixValue(context, AbstractValue.Make(obs))
    if depth is not None:
        image = ImageDepth32F(640, 480)
        image.mutable_data[:, :, 0] = depth
        system.GetInputPort("depth_image").FixValue(context, image)


def test_ports():
    system = VisualPromptSystem(VgpConfig(), camera_info=CAMERA)
    assert [system.get_input_port(i).get_name() for i in range(system.num_input_ports())] == \
        ["rgb_image", "hand_observation", "depth_image"]
    outputs = {system.get_output_port(i).get_name(): system.get_output_port(i)
               for i in range(system.num_output_ports())}
    assert set(outputs) == {"augmented_image", "ray_endpoint_px", "ray_hit_W", "ray_hit_C",
                            "target_mark_px"}
    assert outputs["ray_endpoint_px"].size() == 3
    assert outputs["ray_hit_W"].size() == 4 and outputs["ray_hit_C"].size() == 4


def test_outputs_equal_the_pure_overlay():
    config = VgpConfig(mode="ray", extension_k=6.0)
    system = VisualPromptSystem(config, camera_info=CAMERA)
    context = system.CreateDefaultContext()
    obs, _ = finger_scene()
    rgb = rgb_image()
    fixed(system, context, obs, rgb)
    expected, ray = augment_image(rgb.data, obs, config)
    out = system.GetOutputPort("augmented_image").Eval(context)
    np.testing.assert_array_equal(out.data, expected)
    assert not np.array_equal(out.data, rgb.data)
    endpoint = system.GetOutputPort("ray_endpoint_px").Eval(context)
    np.testing.assert_allclose(endpoint, [*(obs.keypoints_px[5] + 6.0 * (obs.keypoints_px[8]
                                                                        - obs.keypoints_px[5])), 1])
    assert system.GetOutputPort("ray_hit_W").Eval(context)[3] == 0.0


def test_no_hand_gives_the_raw_image_and_invalid_ray():
    system = VisualPromptSystem(VgpConfig(), camera_info=CAMERA)
    context = system.CreateDefaultContext()
    rgb = rgb_image(1)
    fixed(system, context, HandObservation.empty(), rgb)
    np.testing.assert_array_equal(system.GetOutputPort("augmented_image").Eval(context).data,
                                  rgb.data)
    assert system.GetOutputPort("ray_endpoint_px").Eval(context)[2] == 0.0


def test_changing_the_hand_input_recomputes_the_cached_ray():
    system = VisualPromptSystem(VgpConfig(mode="ray"), camera_info=CAMERA)
    context = system.CreateDefaultContext()
    obs, _ = finger_scene()
    fixed(system, context, obs)
    first = system.GetOutputPort("ray_endpoint_px").Eval(context).copy()
    moved = HandObservation(hand_present=True, keypoints_px=obs.keypoints_px + 10.0,
                            confidence=obs.confidence, gesture="pointing")
    system.GetInputPort("hand_observation").FixValue(context, AbstractValue.Make(moved))
    np.testing.assert_allclose(system.GetOutputPort("ray_endpoint_px").Eval(context)[:2],
                               first[:2] + 10.0)


def test_depth_adaptive_outputs_the_world_hit():
    target = np.array([0.80, -0.25, 0.72])
    system = VisualPromptSystem(VgpConfig(mode="depth_adaptive"), camera_info=CAMERA,
                                X_WC=RigidTransform(X_WC))
    context = system.CreateDefaultContext()
    obs, depth = finger_scene(target_W=target)
    fixed(system, context, obs, depth=depth)
    hit_W = system.GetOutputPort("ray_hit_W").Eval(context)
    hit_C = system.GetOutputPort("ray_hit_C").Eval(context)
    assert hit_W[3] == 1.0 and hit_C[3] == 1.0
    np.testing.assert_allclose(hit_W[:3], target, atol=0.005)
    np.testing.assert_allclose(X_WC[:3, :3] @ hit_C[:3] + X_WC[:3, 3], hit_W[:3], atol=1e-9)
    endpoint = system.GetOutputPort("ray_endpoint_px").Eval(context)
    np.testing.assert_allclose(endpoint[:2], INTRINSICS.project(hit_C[None, :3])[0])
    assert system.GetOutputPort("augmented_image").Eval(context).data.shape == (480, 640, 4)


def test_depth_adaptive_without_depth_input_uses_fixed_k():
    system = VisualPromptSystem(VgpConfig(mode="depth_adaptive"), camera_info=CAMERA, X_WC=X_WC)
    context = system.CreateDefaultContext()
    obs, _ = finger_scene()
    fixed(system, context, obs)
    assert system.GetOutputPort("ray_endpoint_px").Eval(context)[2] == 1.0
    assert system.GetOutputPort("ray_hit_W").Eval(context)[3] == 0.0


def test_output_follows_the_input_image_size():
    system = VisualPromptSystem(VgpConfig(mode="keypoints"))
    context = system.CreateDefaultContext()
    small = ImageRgba8U(320, 240)
    obs, _ = finger_scene()
    fixed(system, context, HandObservation(hand_present=True, keypoints_px=obs.keypoints_px / 2,
                                           confidence=obs.confidence, gesture="pointing"), small)
    assert system.GetOutputPort("augmented_image").Eval(context).data.shape == (240, 320, 4)


def test_construction_errors_are_clear():
    with pytest.raises(ValueError, match="camera_info"):
        VisualPromptSystem(VgpConfig(mode="depth_adaptive"))
    with pytest.raises(ValueError, match="X_WC"):
        VisualPromptSystem(VgpConfig(mode="depth_adaptive"), camera_info=CAMERA)
    with pytest.raises(ValueError, match="4x4"):
        VisualPromptSystem(VgpConfig(), camera_info=CAMERA, X_WC=np.eye(3))


def test_config_loads_from_yaml_and_is_validated_by_the_system():
    from pydrake.common.yaml import yaml_load_typed
    config = yaml_load_typed(schema=VgpConfig, data="mode: keypoints\nray_color: [0, 0, 255]\n")
    assert config.mode == "keypoints" and config.ray_color == [0, 0, 255]
    bad = yaml_load_typed(schema=VgpConfig, data="mode: sparkles\n")   # loader skips __post_init__
    with pytest.raises(ValueError, match="mode"):
        VisualPromptSystem(bad)


def test_the_target_mark_is_the_replay_of_the_frames_rays():
    """Stepped like the diagram (hand updates 5 ms after each 10 Hz tick), the mark
    is what training's replay of the same rays gives, frame by frame."""
    config = VgpConfig(mode="ray", target_mark_hold_s=1.5)
    system = VisualPromptSystem(config, camera_info=CAMERA, frame_period=0.1)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    pointing, _ = finger_scene()
    rgb = rgb_image()
    ends, marks, images = [], [], []
    for k in range(40):
        t = 0.1 * k + 0.005
        obs = (dc.replace(pointing, keypoints_px=pointing.keypoints_px + 3.0 * (k % 3), time=t)
               if 5 <= k < 15 else HandObservation(time=t))
        fixed(system, context, obs, rgb)
        simulator.AdvanceTo(t + 0.05)
        ends.append(fixed_k_ray(obs, config).endpoint_px)
        marks.append(system.GetOutputPort("target_mark_px").Eval(context).copy())
        images.append(system.GetOutputPort("augmented_image").Eval(context).data.copy())
    replay = marks_over_frames(ends, 10.0, config.target_mark_hold_s, config.target_mark_gap_s,
                               config.target_mark_min_rays)
    for k, (mark, expected) in enumerate(zip(marks, replay)):
        assert bool(mark[2]) == (expected is not None), k
        if expected is not None:
            np.testing.assert_allclose(mark[:2], expected, err_msg=str(k))
    assert [k for k, m in enumerate(marks) if m[2]] == list(range(7, 30))   # 3rd ray .. 1.5 s on
    hand_gone = np.any(images[20] != rgb.data, axis=-1)      # only the ring is drawn
    u, v = marks[20][:2]
    ring = np.argwhere(hand_gone)
    radii = np.hypot(ring[:, 1] - u, ring[:, 0] - v)
    assert len(ring) > 0 and np.all(np.abs(radii - config.target_mark_radius) < 5)   # AA edge
    np.testing.assert_array_equal(images[35], rgb.data)       # expired


def test_the_target_mark_needs_the_frame_period():
    with pytest.raises(ValueError, match="frame_period"):
        VisualPromptSystem(VgpConfig(mode="ray", target_mark_hold_s=2.0), camera_info=CAMERA)
    system = VisualPromptSystem(VgpConfig(mode="ray"), camera_info=CAMERA)   # off: stateless
    assert system.num_abstract_states() == 0
