"""The GIVE record of an episode: what perception saw, what the prompts said, and scores.

``GiveLog`` collects, while the episode runs (``GiveRecorder`` feeds it):

  perception  per perception tick: time, the human's true phase, detected gesture
              and its confidence, whether a hand was seen (keypoints go to the
              ``hand.npz`` sidecar, not to JSON)
  vgp         per tick: the ray's end pixel (u, v) or None, and the grounded object;
              with the target mark on, also the mark's pixel and its object
  sip         per SIP query: trigger time, gesture, latency, status, the answering
              source and attempts, the reply's fields (object names scrubbed), the
              parsed fields, the instruction the policy then received
  arm         the right arm's joint positions, subsampled at the perception rate
              (for ``planning.view``), plus the human clearance points and palm

``give_section(log, phase_log, target)`` turns it into the ``give`` section of
episode.json, with the summary scores against the simulator's truth:

  gesture accuracy   per true human phase, the fraction of ticks whose detected
                     gesture ("none" without a hand) equals ``TRUE_GESTURE[phase]``
  grounding          the object grounded most often while the human points, and
                     whether it is the true target (plus the fraction of pointing
                     ticks grounded on the target)
  target mark        (with the mark on) ticks it was shown, the object it marked most
                     often and whether that is the target
  gesture -> instr.  per delivered SIP query, the time from the human entering the
                     phase whose gesture triggered it (POINTING, PALM_OPEN) to the
                     instruction reaching the policy
  perception health  ticks with a hand, mean keypoint confidence over them, gesture
                     counts, and ``perception_lost``: the human gestured (reached
                     POINTING or PALM_OPEN) but no hand was ever detected

Grounding, for the record: the object whose true centre projects nearest to the
ray's end pixel, if within ``GROUNDING_RADIUS_PX``; it scores the visual prompt
against the truth and is not what any policy reads.
"""

from __future__ import annotations

import dataclasses as dc
from collections import Counter
from pathlib import Path

import numpy as np

from give_drake.common.hand_types import NUM_KEYPOINTS
from give_drake.common.types import TRUE_GESTURE, HumanPhase

GROUNDING_RADIUS_PX = 40.0
# The human phase whose gesture each trigger gesture belongs to.
GESTURE_PHASE = {"pointing": HumanPhase.POINTING.name, "open_palm": HumanPhase.PALM_OPEN.name}
GESTURED_PHASES = (HumanPhase.POINTING.name, HumanPhase.PALM_OPEN.name)


@dc.dataclass
class GiveLog:
    """Everything recorded during one episode (plain Python values)."""

    perception: list = dc.field(default_factory=list)
    keypoints_px: list = dc.field(default_factory=list)
    keypoint_confidence: list = dc.field(default_factory=list)
    keypoints_world: list = dc.field(default_factory=list)
    vgp: list = dc.field(default_factory=list)
    sip: list = dc.field(default_factory=list)
    arm: list = dc.field(default_factory=list)
    instructions: list = dc.field(default_factory=list)   # (time, text) on change

    def add_hand(self, t: float, phase: str, observation) -> None:
        present = bool(observation.hand_present)
        self.perception.append({
            "time": t, "true_phase": phase,
            "gesture": observation.gesture if present else "none",
            "confidence": float(observation.gesture_confidence),
            "hand_present": present,
            "keypoint_confidence": float(np.mean(observation.confidence)) if present else 0.0})
        self.keypoints_px.append(np.asarray(observation.keypoints_px, float).reshape(NUM_KEYPOINTS, 2))
        self.keypoint_confidence.append(np.asarray(observation.confidence, float).reshape(NUM_KEYPOINTS))
        world = observation.keypoints_world
        self.keypoints_world.append(np.full((NUM_KEYPOINTS, 3), np.nan) if world is None
                                    else np.asarray(world, float).reshape(NUM_KEYPOINTS, 3))

    def current_instruction(self) -> str:
        return self.instructions[-1][1] if self.instructions else ""

    def save_keypoints(self, path: Path) -> None:
        """The keypoints of every perception tick, ``hand.npz`` (times aligned with
        ``give.perception``)."""
        n = len(self.perception)
        np.savez_compressed(
            path, time=np.array([p["time"] for p in self.perception], float),
            keypoints_px=np.array(self.keypoints_px).reshape(n, NUM_KEYPOINTS, 2),
            confidence=np.array(self.keypoint_confidence).reshape(n, NUM_KEYPOINTS),
            keypoints_world=np.array(self.keypoints_world).reshape(n, NUM_KEYPOINTS, 3),
            hand_present=np.array([p["hand_present"] for p in self.perception], bool))


def grounded_object(endpoint_px, object_pixels: dict, radius_px: float = GROUNDING_RADIUS_PX):
    """Name of the object whose projected centre is nearest ``endpoint_px``, if
    within ``radius_px``; None when there is no ray or nothing is near."""
    if endpoint_px is None or not object_pixels:
        return None
    end = np.asarray(endpoint_px, float)
    name, pixel = min(object_pixels.items(), key=lambda kv: np.linalg.norm(kv[1] - end))
    return name if np.linalg.norm(pixel - end) <= radius_px else None


def gesture_accuracy(perception: list) -> dict:
    """Per true phase: ticks, correct ticks and accuracy; plus ``overall``."""
    by_phase: dict[str, list[int]] = {}
    for tick in perception:
        truth = TRUE_GESTURE[HumanPhase[tick["true_phase"]]]
        counts = by_phase.setdefault(tick["true_phase"], [0, 0])
        counts[0] += 1
        counts[1] += int(tick["gesture"] == truth)
    result = {phase: {"ticks": n, "correct": k, "accuracy": k / n}
              for phase, (n, k) in by_phase.items()}
    total = sum(n for n, _ in by_phase.values())
    correct = sum(k for _, k in by_phase.values())
    result["overall"] = {"ticks": total, "correct": correct,
                         "accuracy": correct / total if total else None}
    return result


def grounding_summary(vgp: list, target: str) -> dict:
    """Which object the ray grounds while the human points, vs the target."""
    pointing = [f for f in vgp if f["true_phase"] == HumanPhase.POINTING.name]
    grounded = [f["object"] for f in pointing if f["object"]]
    most = Counter(grounded).most_common(1)
    name = most[0][0] if most else None
    return {"pointing_ticks": len(pointing), "grounded_ticks": len(grounded),
            "grounded_object": name, "target": target,
            "grounded_is_target": name == target,
            "target_fraction": (sum(g == target for g in grounded) / len(pointing)
                                if pointing else None)}


def target_mark_summary(vgp: list, target: str) -> dict:
    """Which object the target mark showed (ticks that recorded one), vs the target."""
    shown = [f for f in vgp if f.get("mark_px") is not None]
    most = Counter(f["mark_object"] for f in shown if f["mark_object"]).most_common(1)
    name = most[0][0] if most else None
    return {"shown_ticks": len(shown), "first_shown_time": shown[0]["time"] if shown else None,
            "marked_object": name, "marked_is_target": name == target}


def gesture_to_instruction(sip: list, phase_log: list) -> dict:
    """Per delivered query's gesture: seconds from the human entering its phase to
    the instruction (the first delivery per gesture)."""
    entered = {e["phase"]: e["time"] for e in phase_log}
    result = {}
    for query in sip:
        phase = GESTURE_PHASE.get(query["gesture"])
        if query["status"] != "delivered" or phase not in entered or query["gesture"] in result:
            continue
        result[query["gesture"]] = query["delivered_time"] - entered[phase]
    return result


def perception_health(perception: list, phase_log: list) -> dict:
    seen = [p for p in perception if p["hand_present"]]
    gestured = any(e["phase"] in GESTURED_PHASES for e in phase_log)
    return {"ticks": len(perception), "ticks_with_hand": len(seen),
            "mean_keypoint_confidence": (float(np.mean([p["keypoint_confidence"] for p in seen]))
                                         if seen else None),
            "mean_gesture_confidence": (float(np.mean([p["confidence"] for p in seen]))
                                        if seen else None),
            "gesture_counts": dict(Counter(p["gesture"] for p in perception)),
            "perception_lost": bool(gestured and perception and not seen)}


def give_section(log: GiveLog, phase_log: list, target: str, perception_on: bool = True) -> dict:
    """The ``give`` section of episode.json (see the module docstring)."""
    if not perception_on:
        return {"perception_enabled": False, "arm": log.arm}
    return {
        "perception_enabled": True,
        "perception": log.perception,
        "keypoints_file": "hand.npz",
        "vgp": log.vgp,
        "sip": log.sip,
        "instructions": [{"time": t, "text": text} for t, text in log.instructions],
        "arm": log.arm,
        "summary": {
            "gesture_accuracy": gesture_accuracy(log.perception),
            "grounding": grounding_summary(log.vgp, target),
            "gesture_to_instruction_s": gesture_to_instruction(log.sip, phase_log),
            "perception_health": perception_health(log.perception, phase_log),
            **({"target_mark": target_mark_summary(log.vgp, target)}
               if any("mark_px" in f for f in log.vgp) else {}),
        },
    }
