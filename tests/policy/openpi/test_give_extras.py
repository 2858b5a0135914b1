"""GIVE extras beside openpi's convention: the client dict -> the wire -> the server's
PolicyObservation gives back the original fields; absent fields stay absent; a plain
openpi message still decodes; malformed extras are refused with a one-line reason; the
client sends them only when the server asks (``auto``) and refuses a server started with
another scenario."""

import numpy as np
import pytest

from give_drake.common.hand_types import HandObservation
from give_drake.policy.config import PolicyConfig
from give_drake.policy.observation import PolicyObservation
from give_drake.policy.openpi import codec
from give_drake.policy.openpi.backend import OpenpiBackend
from give_drake.policy.openpi.config import OpenpiConfig
from give_drake.policy.openpi.connection import PolicyServerError
from give_drake.policy.openpi.convention import openpi_observation, policy_observation
from give_drake.policy.openpi.give_extras import (KEYS, MalformedExtras, scenario_mismatch,
                                                  shared_scenario, wants_extras)
from openpi_servers import ARM_Q as Q, ScriptedServer, r1_lite_observation

GIVE_FIELDS = ("head_rgb", "head_depth", "head_camera_pose", "ray_end_px", "ray_hit_W")


def hand(lifted=True) -> HandObservation:
    rng = np.random.default_rng(1)
    return HandObservation(hand_present=True, keypoints_px=rng.uniform(0, 640, (21, 2)),
                           confidence=rng.uniform(0, 1, 21), gesture="pointing",
                           gesture_confidence=0.93,
                           keypoints_camera=rng.normal(size=(21, 3)) if lifted else None,
                           keypoints_world=rng.normal(size=(21, 3)) if lifted else None, time=2.3)


def give_observation(t=2.4) -> PolicyObservation:
    rng = np.random.default_rng(0)
    state = np.r_[np.zeros(7), Q, 0.08]
    depth = rng.uniform(0.3, 3.0, (480, 640)).astype(np.float32)
    depth[0, :5] = np.inf                                  # beyond the depth range
    pose = np.eye(4)
    pose[:3, 3] = [0.1, -0.05, 1.3]
    return PolicyObservation(
        time=t, arm_q=Q.copy(), arm_v=np.zeros(6), robot_state=state,
        augmented_image=np.full((480, 640, 3), 200, np.uint8),
        wrist_image=np.full((240, 320, 3), 50, np.uint8), instruction="hand me the peach",
        head_rgb=rng.integers(0, 256, (480, 640, 3), dtype=np.uint8), head_depth=depth,
        head_camera_pose=pose, hand=hand(), ray_end_px=np.array([312.5, 301.25]),
        ray_hit_W=np.array([0.68, 0.02, 0.75]))


def over_the_wire(obs, extras=True) -> PolicyObservation:
    config = OpenpiConfig()
    message = codec.unpackb(codec.packb(openpi_observation(obs, config, extras=extras)))
    return policy_observation(message, config, clock_start=0.0)


def assert_same_hand(back: HandObservation, sent: HandObservation) -> None:
    assert (back.hand_present, back.gesture, back.gesture_confidence, back.time) == (
        sent.hand_present, sent.gesture, sent.gesture_confidence, sent.time)
    for name in ("keypoints_px", "confidence", "keypoints_camera", "keypoints_world"):
        if getattr(sent, name) is None:
            assert getattr(back, name) is None, name
        else:
            np.testing.assert_array_equal(getattr(back, name), getattr(sent, name), err_msg=name)


def test_round_trip_gives_back_every_give_field_exactly():
    sent = give_observation()
    back = over_the_wire(sent)
    for name in GIVE_FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(sent, name), err_msg=name)
    assert back.head_depth.dtype == np.float32 and back.head_rgb.dtype == np.uint8
    assert_same_hand(back.hand, sent.hand)
    assert back.time == sent.time and back.instruction == sent.instruction
    np.testing.assert_allclose(back.robot_state, sent.robot_state, atol=1e-7)   # float32 state


def test_absent_fields_are_omitted_and_stay_none():
    sent = give_observation()
    sent.ray_end_px = sent.ray_hit_W = None
    sent.hand = hand(lifted=False)
    message = openpi_observation(sent, OpenpiConfig(), extras=True)
    assert "give/ray_end_px" not in message and "give/ray_hit_W" not in message
    assert "keypoints_world" not in message["give/hand"]
    back = over_the_wire(sent)
    assert back.ray_end_px is None and back.ray_hit_W is None
    assert_same_hand(back.hand, sent.hand)
    nothing = PolicyObservation(time=0.0, arm_q=Q, arm_v=np.zeros(6), robot_state=sent.robot_state)
    assert not any(k.startswith("give/") for k in openpi_observation(nothing, OpenpiConfig(), True))


def test_plain_openpi_messages_carry_no_extras_and_still_decode():
    message = openpi_observation(give_observation(), OpenpiConfig())
    assert not any(k.startswith("give/") for k in message)
    for plain in (message, r1_lite_observation()):
        back = policy_observation(codec.unpackb(codec.packb(plain)), OpenpiConfig(), clock_start=0.0)
        assert back.augmented_image.shape == (240, 424, 3)
        assert all(getattr(back, name) is None for name in (*GIVE_FIELDS, "hand"))


DROP = object()


def with_extra(key, value=None, **hand_changes):
    message = openpi_observation(give_observation(), OpenpiConfig(), extras=True)
    if hand_changes:
        message["give/hand"].update(hand_changes)
        message["give/hand"] = {k: v for k, v in message["give/hand"].items() if v is not DROP}
    else:
        message[key] = value
    return message


@pytest.mark.parametrize("message, words", [
    (with_extra("give/head_depth", np.zeros((480, 640), np.uint16)),
     "'give/head_depth' must be an (H, W) float image in metres, got uint16"),
    (with_extra("give/head_depth", np.zeros((240, 320), np.float32)),
     "'give/head_depth' is 240 x 320 but 'give/head_rgb' is 480 x 640"),
    (with_extra("give/head_rgb", np.zeros((480, 640), np.uint8)),
     "'give/head_rgb' must be an (H, W, 3) uint8 image"),
    (with_extra("give/head_camera_pose", np.eye(3)), "'give/head_camera_pose' must be (4, 4)"),
    (with_extra("give/ray_hit_W", np.array([0.1, np.nan, 0.7])), "'give/ray_hit_W' must be (3,) finite"),
    (with_extra("give/hand", [1, 2]), "'give/hand' must be a map, got list"),
    (with_extra("give/hand", gesture="waving"), "'give/hand.gesture' 'waving' is not one of"),
    (with_extra("give/hand", time=DROP), "'give/hand' lacks time"),
    (with_extra("give/hand", hand_present=1), "'give/hand.hand_present' must be a bool"),
    (with_extra("give/hand", keypoints_px=np.zeros((20, 2))), "'give/hand.keypoints_px' must be (21, 2)"),
    (with_extra("give/hand", gesture_confidence=np.nan), "'give/hand.gesture_confidence' must be a finite"),
    (with_extra("give/ray", np.zeros(3)), "unknown GIVE extras ['give/ray']"),
])
def test_malformed_extras_are_refused_with_a_one_line_reason(message, words):
    with pytest.raises(MalformedExtras) as error:
        policy_observation(codec.unpackb(codec.packb(message)), OpenpiConfig(), clock_start=0.0)
    assert words in str(error.value) and "\n" not in str(error.value)


def test_modes_and_their_validation():
    assert wants_extras("auto", {"give_extras": True}) and not wants_extras("auto", {"policy": "pi05"})
    assert not wants_extras("auto", None) and wants_extras("always", {}) \
        and not wants_extras("never", {"give_extras": True})
    assert "give_extras: 'sometimes' is not one of auto, always, never" in \
        OpenpiConfig(give_extras="sometimes").validation_error()


def test_scenario_mismatch_names_the_first_differing_field():
    from give_drake.common.paths import DIAGRAMS_DIR
    from give_drake.scenario import load_scenario

    scenario = load_scenario(DIAGRAMS_DIR / "handover.yaml")
    ours = shared_scenario(scenario, 0.1)
    assert scenario_mismatch(ours, dict(ours)) is None and scenario_mismatch(ours, {}) is None
    theirs = ours | {"head_camera.width": 320, "vgp.mode": "ray"}
    assert scenario_mismatch(ours, theirs) == "head_camera.width is 320 on the server but 640 here"
    assert scenario_mismatch(ours, ours | {"table.center_xy": [0.8, -0.1]}).startswith("table.center_xy")


GIVE_SERVER = {"policy": "scripted", "give_extras": True}


@pytest.mark.parametrize("mode, metadata, sends", [
    ("auto", GIVE_SERVER, True), ("auto", None, False), ("never", GIVE_SERVER, False),
    ("always", None, True)])
def test_the_backend_sends_extras_when_the_server_asks(mode, metadata, sends):
    with ScriptedServer(metadata=metadata) as server:
        backend = OpenpiBackend(PolicyConfig(), OpenpiConfig(port=server.port, give_extras=mode,
                                                             steps_per_chunk=1))
        backend.act(give_observation(0.0))
        backend.act(give_observation(0.1))
        backend.close()
    for keys in server.policies[0].received:
        assert ("give/hand" in keys) == sends and "images" in keys
        assert set(KEYS) <= set(keys) if sends else not any(k.startswith("give/") for k in keys)


def test_the_backend_refuses_a_server_started_with_another_scenario():
    from give_drake.common.paths import DIAGRAMS_DIR
    from give_drake.scenario import load_scenario

    ours = shared_scenario(load_scenario(DIAGRAMS_DIR / "handover.yaml"), 0.1)
    metadata = GIVE_SERVER | {"give_scenario": ours | {"head_camera.fov_y_deg": 58.0}}
    with ScriptedServer(metadata=metadata) as server:
        backend = OpenpiBackend(PolicyConfig(), OpenpiConfig(port=server.port), scenario_fields=ours)
        with pytest.raises(PolicyServerError, match=r"another scenario: head_camera.fov_y_deg is "
                                                    r"58.0 on the server but 73.51 here"):
            backend.act(give_observation())
        backend.close()
    assert server.policies[0].requests == 0
