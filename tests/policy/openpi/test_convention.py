"""The openpi mapping: observation dict (keys, letterbox, layouts), the action spaces both
ways, and malformed replies refused with a one-line reason."""

import numpy as np
import pytest

from give_drake.policy.openpi.config import OpenpiConfig
from give_drake.policy.openpi.convention import (MalformedActions, actions_from_chunk,
                                                 chunk_from_actions, letterbox,
                                                 openpi_observation, policy_observation)
from openpi_servers import ARM_Q as Q, station_observation as observation
from planning.ik import IkSolver
from planning.robot_model import ArmModel

ARM = ArmModel("right")


def joint_actions(rows=16, q=Q, gripper=0.06):
    a = np.zeros((rows, 17), np.float32)
    a[:, 7:13], a[:, 13] = q, gripper
    return a


def test_observation_follows_the_r1_lite_convention():
    message = openpi_observation(observation(t=1.5), OpenpiConfig())
    images = message["images"]
    assert sorted(images) == ["base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"]
    assert all(im.shape == (240, 424, 3) and im.dtype == np.uint8 for im in images.values())
    head = images["base_0_rgb"]                  # 480x640 -> 240x320, centred on black
    assert head[:, 52:372].min() == 200 and head[:, :52].max() == 0 and head[:, 372:].max() == 0
    assert images["left_wrist_0_rgb"].max() == 0              # no left wrist camera: black
    assert message["state"].dtype == np.float32 and message["state"].shape == (14,)
    assert message["prompt"] == "hand me the peach" and message["give_drake/sim_time"] == 1.5
    before_first_frame = observation()
    before_first_frame.augmented_image = np.zeros((0, 0, 3), np.uint8)
    assert openpi_observation(before_first_frame, OpenpiConfig())["images"]["base_0_rgb"].max() == 0


def test_chw_layout_and_flat_keys_round_trip_through_the_server_side():
    config = OpenpiConfig(image_layout="CHW", images_key="", time_key="")
    message = openpi_observation(observation(), config)
    assert message["base_0_rgb"].shape == (3, 240, 424) and "images" not in message
    back = policy_observation(message, config, clock_start=0.0)
    np.testing.assert_array_equal(back.augmented_image, letterbox(observation().augmented_image,
                                                                  (240, 424)))
    np.testing.assert_allclose(back.arm_q, Q)
    assert back.instruction == "hand me the peach"


def test_joint_absolute_actions_become_fk_poses():
    chunk = chunk_from_actions({"actions": joint_actions()}, observation(t=2.0), OpenpiConfig(),
                               ARM, step=0.1)
    pose = ARM.tcp_pose(Q)
    assert chunk.start_time == 2.0 and chunk.horizon == 16
    np.testing.assert_allclose(chunk.tcp_positions[5], pose.translation, atol=1e-6)
    np.testing.assert_allclose(chunk.tcp_rotations[5], pose.rotation, atol=1e-6)
    np.testing.assert_allclose(chunk.gripper, 0.06, atol=1e-7)


def test_joint_delta_actions_are_relative_to_the_observed_arm():
    delta = joint_actions(q=np.full(6, 0.05))
    chunk = chunk_from_actions({"actions": delta}, observation(), OpenpiConfig(action_space="joint_delta"),
                               ARM, step=0.1)
    np.testing.assert_allclose(chunk.tcp_positions[0], ARM.tcp_pose(Q + 0.05).translation, atol=1e-6)


def test_tcp_actions_and_the_server_side_inverse():
    config = OpenpiConfig(action_space="tcp")
    pose = ARM.tcp_pose(Q)
    rows = np.tile(np.r_[pose.translation, pose.rotation[:, 0], pose.rotation[:, 1], 0.05], (8, 1))
    chunk = chunk_from_actions({"actions": rows}, observation(), config, ARM, step=0.1)
    np.testing.assert_allclose(actions_from_chunk(chunk, observation().robot_state, config,
                                                  IkSolver(ARM)), rows, atol=1e-6)


def test_server_side_joint_actions_invert_the_client_side():
    config = OpenpiConfig()
    q_path = Q + np.linspace(0, 0.2, 16)[:, None]
    chunk = chunk_from_actions({"actions": joint_actions(q=q_path)}, observation(), config, ARM, 0.1)
    actions = actions_from_chunk(chunk, observation().robot_state, config, IkSolver(ARM))
    assert actions.shape == (16, 17) and actions.dtype == np.float32
    np.testing.assert_allclose(actions[:, 7:13], q_path, atol=2e-3)
    np.testing.assert_allclose(actions[:, 13], 0.06, atol=1e-6)


@pytest.mark.parametrize("reply, words", [
    ("Traceback ...", "reply is a str"),
    ({"action": joint_actions()}, "reply has no 'actions'"),
    ({"actions": joint_actions()[:, :14]}, "shape (16, 14), expected (H, 17)"),
    ({"actions": np.zeros((0, 17))}, "shape (0, 17)"),
    ({"actions": [[0.0] * 17]}, "not a numeric array"),
    ({"actions": joint_actions(gripper=np.nan)}, "NaN/inf value at row 0, column 13"),
    ({"actions": joint_actions(q=np.r_[Q[:5], 9.0])}, "right_arm_joint6 target 9.000 rad"),
    ({"actions": joint_actions(gripper=0.3)}, "gripper width 0.3000 m is outside"),
])
def test_malformed_replies_are_refused_with_a_reason(reply, words):
    with pytest.raises(MalformedActions) as error:
        chunk_from_actions(reply, observation(), OpenpiConfig(), ARM, step=0.1)
    assert words in str(error.value)
