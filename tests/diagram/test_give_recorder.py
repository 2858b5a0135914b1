"""GiveRecorder: FixValue the ports GIVE's systems would drive, simulate, read the log."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from give_drake.common.hand_types import HandObservation
from give_drake.common.types import HumanPhase
from give_drake.diagram.give_record import GiveLog
from give_drake.diagram.give_recorder import GiveRecorder
from give_drake.prompt.semantic_intent_system import QueryRecord, SemanticState
from give_drake.prompt.sip_parser import SemanticTuple

K = np.array([[300.0, 0.0, 320.0], [0.0, 300.0, 240.0], [0.0, 0.0, 1.0]])
POSES = [RigidTransform([0.0, 0.0, 1.0]), RigidTransform([0.3, 0.0, 1.0])]   # 320 and 410 px


def make(video=None):
    log = GiveLog()
    recorder = GiveRecorder(log, 0.1, 0.01, 0.05, 0.005, {"peach": 0, "mango": 1},
                            RigidTransform(), K, AbstractValue.Make(list(POSES)), video=video)
    context = recorder.CreateDefaultContext()
    recorder.GetInputPort("body_poses").FixValue(context, list(POSES))
    recorder.GetInputPort("arm_state").FixValue(context, np.arange(12.0))
    recorder.GetInputPort("human_phase").FixValue(context, HumanPhase.POINTING)
    return log, recorder, context


def pointing():
    return HandObservation(hand_present=True, gesture="pointing", gesture_confidence=0.9,
                           confidence=np.full(21, 0.8))


def test_ticks_log_hand_ray_grounding_and_arm():
    log, recorder, context = make()
    recorder.GetInputPort("hand_observation").FixValue(context, pointing())
    recorder.GetInputPort("ray_endpoint_px").FixValue(context, [405.0, 238.0, 1.0])
    simulator = Simulator(recorder, context)
    simulator.AdvanceTo(0.25)
    assert [round(p["time"], 3) for p in log.perception] == [0.01, 0.11, 0.21]
    assert log.perception[0]["gesture"] == "pointing" and log.perception[0]["true_phase"] == "POINTING"
    assert log.vgp[0]["object"] == "mango" and log.vgp[0]["endpoint_px"] == [405.0, 238.0]
    recorder.GetInputPort("ray_endpoint_px").FixValue(context, [np.nan, np.nan, 0.0])
    simulator.AdvanceTo(0.35)
    assert log.vgp[-1]["object"] is None and log.vgp[-1]["endpoint_px"] is None
    assert log.arm[0]["q"] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_ticks_log_the_target_mark_only_when_it_is_connected():
    log, recorder, context = make()
    recorder.GetInputPort("hand_observation").FixValue(context, HandObservation())
    recorder.GetInputPort("ray_endpoint_px").FixValue(context, [np.nan, np.nan, 0.0])
    simulator = Simulator(recorder, context)
    simulator.AdvanceTo(0.05)
    assert "mark_px" not in log.vgp[-1]
    recorder.GetInputPort("target_mark_px").FixValue(context, [322.0, 241.0, 1.0])
    simulator.AdvanceTo(0.15)
    assert log.vgp[-1]["mark_px"] == [322.0, 241.0] and log.vgp[-1]["mark_object"] == "peach"
    assert log.vgp[-1]["endpoint_px"] is None          # the hand is down, the mark stays
    recorder.GetInputPort("target_mark_px").FixValue(context, [np.nan, np.nan, 0.0])
    simulator.AdvanceTo(0.25)
    assert log.vgp[-1]["mark_px"] is None and log.vgp[-1]["mark_object"] is None


def test_sip_queries_are_logged_from_trigger_to_delivery():
    log, recorder, context = make()
    sip = recorder.GetInputPort("semantic_state")
    instruction = recorder.GetInputPort("instruction")
    instruction.FixValue(context, "base")
    sip.FixValue(context, SemanticState())
    simulator = Simulator(recorder, context)
    simulator.AdvanceTo(0.2)
    sip.FixValue(context, SemanticState(pending_id=0, pending_since=0.2, query_count=1,
                                        phase_index=1, phase_gesture="pointing"))
    simulator.AdvanceTo(0.5)
    assert log.sip == [{"query_id": 0, "trigger_time": 0.2, "gesture": "pointing",
                        "phase_index": 1, "status": "pending"}]
    answered = QueryRecord(1, "pointing", 0.2, 0.5, "rules", 1, reply="[Gesture]: points")
    sip.FixValue(context, SemanticState(semantic=SemanticTuple("points", "pick it"),
                                        query_count=1, phase_index=1, phase_gesture="pointing",
                                        queries=(answered,)))
    instruction.FixValue(context, "base points pick it")
    simulator.AdvanceTo(0.7)
    (query,) = log.sip
    assert query["status"] == "delivered" and query["delivered_time"] == pytest.approx(0.505)
    assert query["latency_s"] == pytest.approx(0.305)
    assert query["parsed"] == {"gesture_text": "points", "task_text": "pick it"}
    assert query["instruction"] == "base points pick it"
    assert query["source"] == "rules" and query["attempts"] == 1
    assert query["reply"] == "[Gesture]: points"
    assert [text for _, text in log.instructions] == ["base", "base points pick it"]


def test_a_failed_query_keeps_its_error():
    log, recorder, context = make()
    sip = recorder.GetInputPort("semantic_state")
    sip.FixValue(context, SemanticState(pending_id=3, pending_since=0.0, query_count=1,
                                        phase_gesture="open_palm"))
    simulator = Simulator(recorder, context)
    simulator.AdvanceTo(0.1)
    failed = QueryRecord(1, "open_palm", 0.0, 0.1, "none", 2, error="ParseError: no fields")
    sip.FixValue(context, SemanticState(query_count=1, phase_gesture="open_palm",
                                        last_error="ParseError: no fields", queries=(failed,)))
    simulator.AdvanceTo(0.2)
    assert log.sip[0]["status"] == "failed" and "ParseError" in log.sip[0]["error"]
    assert log.sip[0]["attempts"] == 2


def test_video_gets_the_augmented_image_with_the_instruction():
    frames = []
    _, recorder, context = make(video=lambda t, rgb, text: frames.append((t, rgb.shape, text)))
    from pydrake.systems.sensors import ImageRgba8U
    recorder.GetInputPort("augmented_image").FixValue(context, ImageRgba8U(64, 48))
    recorder.GetInputPort("instruction").FixValue(context, "hand it over")
    Simulator(recorder, context).AdvanceTo(0.15)
    assert frames == [(pytest.approx(0.01), (48, 64, 3), "hand it over"),
                      (pytest.approx(0.11), (48, 64, 3), "hand it over")]
