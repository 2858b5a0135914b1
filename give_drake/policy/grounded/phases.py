"""When the grounded backend picks and when it hands over.

With a SIP backend, the instruction the policy receives changes when a SIP
reply arrives (after the query's latency).  A new instruction starts the
phase its text names (``instruction_phase``): the gesture description (after
``Gesture:``, what ``compose_instruction`` appends) is searched for pointing
cues (pointing, an index finger extended towards something, indicating) and
open-hand cues (a palm, an open / outstretched / upturned hand, held out, ready
to receive), negated mentions ("no longer pointing") dropped; the task text
(after ``Task:``) adds pick cues (pick up, grasp, fetch) and delivery cues
(place, release, hand over, give).  Gesture cues count twice; the larger
score names the phase, a tie (or no cue) none -- VLMs word the same gesture in
many ways, so no single keyword decides.  An instruction without a
``Gesture:`` part counts by order: the first new one is the pointing phase,
the second the open-palm phase.

With the SIP backend ``none`` there is no instruction: a phase starts when
the hand gesture stream has shown its gesture (``pointing``, ``open_palm``)
for ``stable_time`` s without a change -- SIP's own trigger.

Either way ``palm_shown`` latches once, after the pick, the open palm has been
held ``stable_time`` s: the backend may then bring the fruit over the palm,
but releases it only on ``handover``.  (SIP's 1.0 s trigger plus its 4.65 s
latency would otherwise leave the robot still for 5.65 s after the palm
opens.)

``PhaseTracker.update`` is called at every replan; ``pick``, ``palm_shown``
and ``handover`` latch True.
"""

from __future__ import annotations

import re

POINTING, OPEN_PALM = "pointing", "open_palm"

POINTING_CUES = (r"\bpoint", r"\bindicat", r"\bindex finger\b[^.]*\b(?:toward|towards|at|extended|outstretched)\b",
                 r"\b(?:extended|outstretched) index finger\b", r"\bsingle (?:extended )?finger\b")
OPEN_HAND_CUES = (r"\bpalms?\b", r"\bopen hand\b", r"\bhand (?:is |held |now )?(?:open|opened|flat)\b",
                  r"\b(?:flat|outstretched|upturned|cupped|opened) hand\b", r"\b(?:hold(?:s|ing)?|held) out\b",
                  r"\bready to (?:receive|take|accept|catch)\b", r"\breceiv", r"\bfingers (?:are )?(?:spread|together|open)\b",
                  r"\ball (?:five )?fingers (?:are )?(?:extended|open|spread)\b")
PICK_CUES = (r"\bpick", r"\bgrasp", r"\bgrab", r"\bfetch", r"\bretrieve", r"\bapproach the target\b")
DELIVERY_CUES = (r"\bplace", r"\brelease", r"\bput\b", r"\bhand (?:it |the target object )?over\b",
                 r"\bdeliver", r"\bgive\b", r"\bdrop", r"\bhandover\b")
# "no longer pointing", "stopped pointing", "not pointing", "after pointing at ..."
NEGATED = re.compile(r"\b(?:no longer|not|never|stopped|stops|ceased|finished|after|instead of|"
                     r"rather than|isn't|is not|was)\s+(?:\w+\s+){0,2}?(?:point\w*|indicat\w*)")


def _count(patterns, text: str) -> int:
    return sum(len(re.findall(p, text)) for p in patterns)


def phase_scores(gesture_text: str, task_text: str = "") -> tuple[int, int]:
    """(pointing score, open-palm score) of a gesture description and task text."""
    gesture = NEGATED.sub(" ", gesture_text.lower())
    task = NEGATED.sub(" ", task_text.lower())
    pointing = 2 * _count(POINTING_CUES, gesture) + _count(PICK_CUES, task)
    open_palm = 2 * _count(OPEN_HAND_CUES, gesture) + _count(DELIVERY_CUES, task)
    return pointing, open_palm


def instruction_phase(text: str, arrivals_before: int) -> str | None:
    """The phase a newly arrived instruction starts (``pointing``,
    ``open_palm`` or None: another gesture's, or undecided)."""
    if "Gesture:" not in text:
        return (POINTING, OPEN_PALM)[arrivals_before] if arrivals_before < 2 else None
    rest = text.split("Gesture:", 1)[1]
    gesture, _, task = rest.partition("Task:")
    pointing, open_palm = phase_scores(gesture, task)
    if pointing > open_palm:
        return POINTING
    if open_palm > pointing:
        return OPEN_PALM
    return None


class PhaseTracker:
    """Latches ``pick`` and ``handover`` from the instruction (``use_sip``) or
    from the gesture held for ``stable_time`` s."""

    def __init__(self, use_sip: bool, stable_time: float):
        self.use_sip = use_sip
        self.stable_time = stable_time
        self.reset()

    def reset(self) -> None:
        self.pick = False
        self.palm_shown = False
        self.handover = False
        self.events: list[tuple[float, str]] = []    # (time, phase) as they started
        self._instruction: str | None = None
        self._arrivals = 0
        self._gesture = "none"
        self._gesture_since = 0.0

    def update(self, time: float, gesture: str, instruction: str) -> None:
        stable = self._held(time, gesture)
        if self.pick and stable == OPEN_PALM:
            self.palm_shown = True
        if self.use_sip:
            self._from_instruction(time, instruction)
        elif stable is not None:
            self._start(time, stable)

    def _from_instruction(self, time: float, instruction: str) -> None:
        if self._instruction is None:             # the first one read: the base instruction
            self._instruction = instruction
            return
        if instruction == self._instruction:
            return
        self._instruction = instruction
        self._start(time, instruction_phase(instruction, self._arrivals))
        self._arrivals += 1

    def _held(self, time: float, gesture: str) -> str | None:
        """The gesture, once held ``stable_time`` s without a change."""
        if gesture != self._gesture:
            self._gesture, self._gesture_since = gesture, time
        return gesture if time - self._gesture_since >= self.stable_time - 1e-9 else None

    def _start(self, time: float, phase: str | None) -> None:
        if phase == POINTING and not self.pick:
            self.pick = True
            self.events.append((time, POINTING))
        elif phase == OPEN_PALM and self.pick and not self.handover:
            self.handover = self.palm_shown = True
            self.events.append((time, OPEN_PALM))
