"""The GIVE record's scores against the simulator's truth (pure functions, no Drake)."""

import numpy as np
import pytest

from give_drake.common.hand_types import HandObservation
from give_drake.diagram.give_record import (
    GiveLog,
    gesture_accuracy,
    gesture_to_instruction,
    give_section,
    grounded_object,
    grounding_summary,
    perception_health,
    target_mark_summary,
)

PHASES = [{"phase": "RELAXED", "time": 0.0}, {"phase": "RAISING", "time": 1.0},
          {"phase": "POINTING", "time": 2.0}, {"phase": "LOWERED", "time": 4.0},
          {"phase": "TO_HANDOVER", "time": 5.0}, {"phase": "PALM_OPEN", "time": 6.5}]


def tick(phase, gesture, present=True, t=0.0):
    return {"time": t, "true_phase": phase, "gesture": gesture, "confidence": 0.8,
            "hand_present": present, "keypoint_confidence": 0.7 if present else 0.0}


def test_grounded_object_is_the_nearest_within_the_radius():
    pixels = {"peach": np.array([100.0, 100.0]), "mango": np.array([200.0, 100.0])}
    assert grounded_object((110, 95), pixels) == "peach"
    assert grounded_object((185, 110), pixels) == "mango"
    assert grounded_object((150, 300), pixels) is None         # far from both
    assert grounded_object(None, pixels) is None


def test_gesture_accuracy_by_phase_counts_a_missing_hand_as_wrong():
    ticks = [tick("RELAXED", "other"), tick("POINTING", "pointing"),
             tick("POINTING", "none", present=False), tick("PALM_OPEN", "pointing")]
    acc = gesture_accuracy(ticks)
    assert acc["RELAXED"]["accuracy"] == 1.0
    assert acc["POINTING"] == {"ticks": 2, "correct": 1, "accuracy": 0.5}
    assert acc["PALM_OPEN"]["accuracy"] == 0.0
    assert acc["overall"]["accuracy"] == pytest.approx(0.5)


def test_grounding_takes_the_object_grounded_most_while_pointing():
    vgp = [{"true_phase": "RAISING", "object": "carrot"}] * 5 + \
          [{"true_phase": "POINTING", "object": "mango"}] * 2 + \
          [{"true_phase": "POINTING", "object": "peach"}] * 3 + \
          [{"true_phase": "POINTING", "object": None}]
    g = grounding_summary(vgp, "peach")
    assert g["grounded_object"] == "peach" and g["grounded_is_target"]
    assert g["target_fraction"] == pytest.approx(0.5)
    assert not grounding_summary(vgp, "mango")["grounded_is_target"]


def test_the_target_mark_summary_takes_the_object_marked_most():
    vgp = [{"time": 0.1 * k, "mark_px": None, "mark_object": None} for k in range(3)] + \
          [{"time": 0.3 + 0.1 * k, "mark_px": [1.0, 2.0], "mark_object": "mango"} for k in range(4)] + \
          [{"time": 0.7, "mark_px": [5.0, 6.0], "mark_object": None}]
    mark = target_mark_summary(vgp, "mango")
    assert mark == {"shown_ticks": 5, "first_shown_time": pytest.approx(0.3),
                    "marked_object": "mango", "marked_is_target": True}
    assert not target_mark_summary(vgp, "peach")["marked_is_target"]
    assert target_mark_summary([], "peach")["marked_object"] is None


def test_gesture_to_instruction_from_the_phase_entry():
    sip = [{"gesture": "pointing", "status": "delivered", "delivered_time": 8.0},
           {"gesture": "open_palm", "status": "failed", "delivered_time": 9.0},
           {"gesture": "open_palm", "status": "delivered", "delivered_time": 12.0}]
    assert gesture_to_instruction(sip, PHASES) == {"pointing": pytest.approx(6.0),
                                                   "open_palm": pytest.approx(5.5)}


def test_perception_lost_only_when_the_human_gestured_and_no_hand_was_seen():
    blind = [tick("POINTING", "none", present=False)] * 4
    assert perception_health(blind, PHASES)["perception_lost"]
    assert not perception_health(blind, PHASES[:2])["perception_lost"]   # never gestured
    seen = blind + [tick("POINTING", "pointing")]
    health = perception_health(seen, PHASES)
    assert not health["perception_lost"]
    assert health["ticks_with_hand"] == 1 and health["mean_keypoint_confidence"] == 0.7
    assert health["gesture_counts"] == {"none": 4, "pointing": 1}


def test_log_keeps_keypoints_for_the_sidecar(tmp_path):
    log = GiveLog()
    seen = HandObservation(hand_present=True, keypoints_px=np.full((21, 2), 5.0),
                           confidence=np.full(21, 0.9), gesture="pointing",
                           gesture_confidence=0.9, keypoints_world=np.ones((21, 3)))
    log.add_hand(0.1, "POINTING", seen)
    log.add_hand(0.2, "POINTING", HandObservation.empty(0.2))
    log.save_keypoints(tmp_path / "hand.npz")
    data = np.load(tmp_path / "hand.npz")
    assert data["keypoints_px"].shape == (2, 21, 2) and data["keypoints_px"][0, 0, 0] == 5.0
    assert data["hand_present"].tolist() == [True, False]
    assert np.isnan(data["keypoints_world"][1]).all()
    section = give_section(log, PHASES, "peach")
    assert section["perception"][1]["gesture"] == "none"
    assert section["summary"]["perception_health"]["ticks"] == 2
