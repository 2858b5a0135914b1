"""Where a failed episode's failure comes from, along the GIVE pathway.

An episode's ``give`` record (what perception saw, what the SIP said, where the
ray grounded) and the policy's ``policy_decision`` (what it chose, where it
believed the objects were) are read against the monitor's flags, and the
*first* link of the chain that broke is named:

``gesture``       a gesture was not understood: no target was chosen because
                  no pointing instruction arrived or under half of the pointing
                  phase's perception ticks read ``pointing``; or, after the
                  grasp, no open-palm instruction arrived and under half of the
                  open-palm phase's ticks read ``open_palm``;
``grounding``     the policy chose another object than the target (the visual
                  pathway: ray, keypoints or fingertip by ``vgp.mode``), or none
                  although the pointing was understood (the visual prompt
                  grounded no object: e.g. a fixed-K ray that ends short of every
                  fruit), or, without a decision record, the monitor saw the
                  gripper go to another fruit first (``wrong_target``);
``localisation``  the right object, but its estimated centre is more than
                  ``LOCALISATION_TOLERANCE_M`` from where it lay and the grasp
                  missed (``wrong_target`` / ``grasp_miss``);
``phase``         the handover phase was mistimed: the robot moved or released
                  before the palm was shown (``premature_move`` /
                  ``premature_release``), or no open-palm instruction arrived
                  after the grasp although the open palm was read;
``motion``        everything else after a correct decision: grasp missed with a
                  good estimate, drop, contact, safety stop, policy error,
                  unreachable target, or time ran out;
``error``         the episode raised or reported no metrics.

Success is ``handover``.  The privileged expert has no decision record: its
failures are named from the monitor's flags alone (``grounding`` for a wrong
target, ``phase``, ``motion``).  The table is ``report.failure_cause_table``.
"""

from __future__ import annotations

CAUSES = ("handover", "gesture", "grounding", "localisation", "phase", "motion", "error")
LOCALISATION_TOLERANCE_M = 0.02     # the gripper's spare opening around a fruit
ACCURACY_FLOOR = 0.5          # of a phase's ticks reading its gesture


def pathway_cause(record: dict) -> str:
    """The first broken link for ``record`` (one of CAUSES)."""
    metrics = record.get("metrics")
    if record.get("error") or not isinstance(metrics, dict) or "stages" not in metrics:
        return "error"
    if all((metrics.get("stages") or {}).values()):
        return "handover"
    flags = metrics.get("flags") or {}
    summary = (record.get("give") or {}).get("summary") or {}
    decision = record.get("policy_decision")
    target = metrics.get("target") or (record.get("trial") or {}).get("target")
    if decision is not None and _gesture_missed(summary, decision):
        return "gesture"
    if decision is not None and decision.get("target") != target:
        return "grounding"           # another object, or none although pointing was read
    if decision is None and flags.get("wrong_target"):
        return "grounding"
    if flags.get("wrong_target") or flags.get("grasp_miss"):
        error = (decision or {}).get("xy_error_m", {}).get(target)
        return "localisation" if error is not None and error > LOCALISATION_TOLERANCE_M else "motion"
    if flags.get("premature_move") or flags.get("premature_release"):
        return "phase"
    if decision is not None and (metrics.get("stages") or {}).get("grasp") and \
            (summary.get("gesture_to_instruction_s") or {}).get("open_palm") is None and \
            not any(flags.get(f) for f in ("drop", "human_contact", "safety_stop", "policy_error")):
        return "gesture" if _phase_accuracy(summary, "PALM_OPEN") < ACCURACY_FLOOR else "phase"
    return "motion"


def _phase_accuracy(summary: dict, phase: str) -> float:
    """Share of the human phase's perception ticks that read its gesture."""
    return ((summary.get("gesture_accuracy") or {}).get(phase) or {}).get("accuracy", 0.0)


def _gesture_missed(summary: dict, decision: dict) -> bool:
    """No target chosen because pointing was never understood."""
    if decision.get("target") is not None:
        return False
    instruction = (summary.get("gesture_to_instruction_s") or {}).get("pointing")
    return instruction is None or _phase_accuracy(summary, "POINTING") < ACCURACY_FLOOR
