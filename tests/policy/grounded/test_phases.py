"""When the grounded backend picks and hands over."""

from give_drake.policy.grounded.phases import PhaseTracker, instruction_phase
from give_drake.prompt.sip_parser import SemanticTuple, compose_instruction

BASE = "Pick up the target object the human points at, then hand it over above the open palm."


def instruction(gesture_text):
    return compose_instruction(BASE, SemanticTuple(gesture_text, "Do the task."))


POINT = instruction("The human is pointing with the index finger toward the target object.")
PALM = instruction("The human presents an open palm facing up, ready to receive it.")


def test_the_gesture_description_names_the_phase():
    assert instruction_phase(POINT, 0) == "pointing"
    assert instruction_phase(PALM, 0) == "open_palm"
    assert instruction_phase(instruction("The human waves."), 0) is None
    assert instruction_phase("hand it over", 0) == "pointing"     # no Gesture: by order
    assert instruction_phase("hand it over", 1) == "open_palm"


def test_sip_phases_start_when_their_instructions_arrive():
    tracker = PhaseTracker(use_sip=True, stable_time=1.0)
    tracker.update(0.0, "none", BASE)
    tracker.update(3.0, "pointing", BASE)              # pointing, no reply yet
    assert not tracker.pick
    tracker.update(8.0, "other", POINT)                # the reply arrives, hand already lowered
    assert tracker.pick and not tracker.handover
    tracker.update(12.0, "open_palm", POINT)
    assert not tracker.handover
    tracker.update(17.0, "open_palm", PALM)
    assert tracker.handover
    assert tracker.events == [(8.0, "pointing"), (17.0, "open_palm")]


def test_an_open_palm_before_any_pick_is_not_a_handover():
    tracker = PhaseTracker(use_sip=True, stable_time=1.0)
    tracker.update(0.0, "none", BASE)
    tracker.update(5.0, "open_palm", PALM)
    assert not tracker.pick and not tracker.handover


def test_without_sip_a_gesture_held_one_second_starts_its_phase():
    tracker = PhaseTracker(use_sip=False, stable_time=1.0)
    for t, gesture in [(0.0, "pointing"), (0.5, "pointing"), (1.0, "other"), (1.5, "pointing"),
                       (2.0, "pointing")]:
        tracker.update(t, gesture, "")
    assert not tracker.pick                            # the flicker restarted the clock
    tracker.update(2.5, "pointing", "")
    assert tracker.pick
    tracker.update(6.0, "open_palm", "")
    tracker.update(7.0, "open_palm", "")
    assert tracker.handover


def test_the_open_palm_held_after_the_pick_shows_the_palm_before_its_instruction():
    tracker = PhaseTracker(use_sip=True, stable_time=1.0)
    tracker.update(0.0, "none", BASE)
    tracker.update(1.0, "open_palm", BASE)
    tracker.update(2.0, "open_palm", BASE)
    assert not tracker.palm_shown                      # no pick yet
    tracker.update(8.0, "other", POINT)
    tracker.update(14.0, "open_palm", POINT)
    tracker.update(15.0, "open_palm", POINT)
    assert tracker.palm_shown and not tracker.handover
    tracker.update(20.0, "open_palm", PALM)
    assert tracker.handover


def reply_instruction(gesture_text, task_text="Do the task."):
    return compose_instruction(BASE, SemanticTuple(gesture_text, task_text))


POINTING_WORDINGS = [
    ("The person extends their index finger toward the target object on the left.",
     "Grasp the target object."),
    ("A single finger is directed at the target object in the middle of the table.", ""),
    ("The human indicates the target object with an outstretched index finger.",
     "Move to the target object and pick it up."),
    ("Pointing gesture: index finger extended, other fingers curled.", "Pick up the target object."),
]
OPEN_PALM_WORDINGS = [
    ("The human's hand is open and facing upward, as if waiting to receive something.",
     "Bring the held target object over the hand and release it."),
    ("The person has stopped pointing and now holds out an open hand.", "Hand it over."),
    ("The person holds out their hand, palm up.", "Place the target object on the hand."),
    ("An outstretched hand with all fingers extended, no longer pointing.",
     "Deliver the target object to the human."),
    ("The human is no longer pointing; the hand is flat and turned up.", "Give the target object."),
]
OTHER_WORDINGS = [
    ("The human hand shows no instructing gesture.",
     "Wait and keep the current state until the human gives a clear gesture."),
    ("The hand is resting on the table edge.", "Keep still."),
]


def test_varied_vlm_wordings_name_the_phase():
    for gesture, task in POINTING_WORDINGS:
        assert instruction_phase(reply_instruction(gesture, task), 0) == "pointing", gesture
    for gesture, task in OPEN_PALM_WORDINGS:
        assert instruction_phase(reply_instruction(gesture, task), 1) == "open_palm", gesture
    for gesture, task in OTHER_WORDINGS:
        assert instruction_phase(reply_instruction(gesture, task), 0) is None, gesture


def test_the_rules_backend_replies_name_their_phases():
    from give_drake.prompt.sip_backends import RulesBackend, SipRequest
    from give_drake.prompt.sip_parser import parse_reply, semantic_tuple
    backend = RulesBackend()
    for gesture, phase in (("pointing", "pointing"), ("open_palm", "open_palm"), ("other", None)):
        request = SipRequest(gesture=gesture, ray_endpoint_px=(500.0, 300.0))
        text = compose_instruction(BASE, semantic_tuple(parse_reply(backend.query(request))))
        assert instruction_phase(text, 0) == phase, gesture
