"""The keypoint gesture classifier on synthetic keypoints from the hand model."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from give_drake.perception.gesture_classifier import (GestureThresholds, classify_gesture,
                                           finger_features, palm_facing)
from give_drake.training.hand_data import project
from give_drake.station.human_model import (HAND_SCALE_RANGE, JOINT_ORDER, KEYPOINT_FRAMES, Participant, add_human,
                                    gesture_joint_positions, human_joint_names, load_participants,
                                    set_human_positions)
from give_drake.common.paths import DIAGRAMS_DIR

K = np.array([[320.0, 0, 319.5], [0, 320.0, 239.5], [0, 0, 1]])


def hand_keypoints(gesture: str, participant=Participant()) -> np.ndarray:
    """(21, 3) keypoints in the palm frame (+x to the fingers, +z out of the palm)."""
    plant = MultibodyPlant(0.0)
    human = add_human(plant, Parser(plant), participant)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    angles = dict.fromkeys(JOINT_ORDER, 0.0) | gesture_joint_positions(gesture)
    set_human_positions(plant, context, human,
                        np.array([angles[n] for n in human_joint_names(plant, human)]))
    palm = plant.GetFrameByName("palm", human)
    return np.array([plant.GetFrameByName(n, human).CalcPose(context, palm).translation()
                     for n in KEYPOINT_FRAMES])


def view(points_H: np.ndarray, rpy, distance: float = 0.7):
    """Pixels and camera-frame points of the hand seen from a camera at
    ``distance`` looking at the palm; the hand turned by ``rpy`` (deg) from
    "palm facing the camera, fingers up"."""
    # palm +z -> camera -z (towards the camera), fingers up (-y), thumb (-y palm) to the right.
    R_facing = np.array([[0, -1, 0], [-1, 0, 0], [0, 0, -1.0]])
    R = RollPitchYaw(np.radians(rpy)).ToRotationMatrix().matrix() @ R_facing
    X_CH = RigidTransform(RollPitchYaw(0, 0, 0), [0, 0, distance])
    p_C = (X_CH.rotation().matrix() @ (R @ points_H.T)).T + X_CH.translation()
    uv, _ = project(p_C, RigidTransform(), K)
    return uv, p_C


PALM_VIEWS = [(0, 0, 0), (30, 0, 0), (0, 35, 0), (0, 0, 90), (-25, 20, -60), (0, 0, 180)]
BACK_VIEWS = [(180, 0, 0), (0, 180, 0), (150, 20, 40), (200, -30, 120)]


@pytest.fixture(scope="module")
def hands():
    return {g: hand_keypoints(g) for g in ("pointing", "open_palm", "relaxed", "fist")}


@pytest.mark.parametrize("rpy", PALM_VIEWS + BACK_VIEWS)
def test_pointing_is_recognised_from_palm_and_back_views(hands, rpy):
    uv, p_C = view(hands["pointing"], rpy)
    assert classify_gesture(uv).gesture == "pointing"
    assert classify_gesture(p_C).gesture == "pointing"


@pytest.mark.parametrize("rpy", PALM_VIEWS)
def test_open_palm_facing_the_camera_is_open_palm(hands, rpy):
    uv, p_C = view(hands["open_palm"], rpy)
    result = classify_gesture(uv)
    assert result.gesture == "open_palm" and result.confidence > 0.5
    assert result.facing > 0.5
    assert classify_gesture(p_C).gesture == "open_palm"


@pytest.mark.parametrize("rpy", BACK_VIEWS)
def test_open_hand_seen_from_the_back_is_other(hands, rpy):
    uv, p_C = view(hands["open_palm"], rpy)
    assert palm_facing(uv) < 0 and palm_facing(p_C) < 0
    assert classify_gesture(uv).gesture == "other"


@pytest.mark.parametrize("rpy", PALM_VIEWS + BACK_VIEWS)
def test_a_fist_is_other_from_every_view(hands, rpy):
    uv, _ = view(hands["fist"], rpy)
    assert classify_gesture(uv).gesture == "other"


@pytest.mark.parametrize("rpy", BACK_VIEWS + [(60, 0, 0), (0, 0, 0)])
def test_a_relaxed_hand_is_other_from_the_back_side_and_front(hands, rpy):
    """(The actor's relaxed hand hangs palm-down; a mildly flexed hand seen
    obliquely from the palm side can read as open -- see the module docstring.)"""
    uv, _ = view(hands["relaxed"], rpy)
    assert classify_gesture(uv).gesture == "other"


def test_features_separate_straight_and_curled_fingers(hands):
    straight = finger_features(hands["open_palm"])
    pointing = finger_features(hands["pointing"])
    for finger in ("index", "middle", "ring", "pinky"):
        assert straight[finger][0] > 0.97
    assert pointing["index"][0] > 0.99
    for finger in ("middle", "ring", "pinky"):
        assert pointing[finger][0] < 0.6 and pointing[finger][1] > np.radians(90)


def test_every_participant_scale_gives_the_same_gesture():
    for participant in load_participants(DIAGRAMS_DIR / "participants.yaml").values():
        uv, _ = view(hand_keypoints("pointing", participant), (150, 20, 40), distance=1.0)
        assert classify_gesture(uv).gesture == "pointing", participant.name


def test_absent_hand_is_none_and_bad_input_is_refused(hands):
    assert classify_gesture(np.zeros((21, 2)), present=False).gesture == "none"
    with pytest.raises(ValueError, match=r"\(21, 2\) or \(21, 3\)"):
        classify_gesture(np.zeros((20, 2)))


def test_missing_keypoints_leave_their_finger_out(hands):
    uv, _ = view(hands["pointing"], (0, 0, 0))
    uv[12] = np.nan                                      # middle tip dropped
    result = classify_gesture(uv)
    assert result.extension["middle"] is None and result.gesture == "pointing"
    uv[16] = np.nan                                      # ring tip too: too little left
    assert classify_gesture(uv).gesture == "other"
    open_uv, _ = view(hands["open_palm"], (0, 0, 0))
    open_uv[20] = np.nan
    assert classify_gesture(open_uv).gesture == "open_palm"
    open_uv[8] = np.nan                                  # no index: not an open palm
    assert classify_gesture(open_uv).gesture == "other"
    uv[:] = np.nan
    assert classify_gesture(uv).gesture == "other"


def test_confidence_scales_with_keypoint_confidence_and_thresholds_matter(hands):
    uv, _ = view(hands["open_palm"], (0, 0, 0))
    full = classify_gesture(uv, confidence=np.ones(21)).confidence
    half = classify_gesture(uv, confidence=np.full(21, 0.5)).confidence
    assert half == pytest.approx(full / 2)
    strict = GestureThresholds(reach_lo=0.95, reach_hi=1.0)
    assert classify_gesture(uv, thresholds=strict).gesture == "other"


@pytest.mark.parametrize("gesture, views", [("pointing", PALM_VIEWS + BACK_VIEWS),
                                            ("open_palm", PALM_VIEWS)])
def test_gesture_does_not_depend_on_hand_size_or_distance(gesture, views):
    """The smallest and largest accepted hand, near (0.5 m) and far (1.6 m: a
    palm of ~20 px, as the far hand in the head camera): every finger's
    extension score and the gesture's score stay within 0.05 (perspective
    moves the curled fingers' straightness by up to ~0.12, inside the ramps)."""
    hands = {scale: hand_keypoints(gesture, Participant(hand_scale=scale))
             for scale in HAND_SCALE_RANGE}
    for rpy in views:
        reference = None
        for scale, points in hands.items():
            for distance in (0.5, 1.6):
                result = classify_gesture(view(points, rpy, distance)[0])
                assert result.gesture == gesture, (scale, distance, rpy)
                scores = np.array([*result.extension.values(), result.scores[gesture]])
                reference = scores if reference is None else reference
                assert np.abs(scores - reference).max() < 0.05, (scale, distance, rpy, scores)
