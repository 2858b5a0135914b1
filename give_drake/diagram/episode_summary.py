"""The few lines a person reads after an episode (``python -m give_drake.simulate``).

From the episode record: simulated and wall time, interruption, each stage reached
with the simulated time it was reached, the failure flag, the safety filter's
safe stops (reason, first time, steps), gesture accuracy, the
grounded object against the target, the time from gesture to instruction, and
where the outputs are.
"""

from __future__ import annotations

from pathlib import Path

# Stage -> the monitor event that marks it.
STAGE_EVENTS = {"identify": "identify_time", "grasp": "lift_time", "react": "react_time",
                "handover": "handover_time"}


def _seconds(value) -> str:
    return "-" if value is None else f"{value:.1f} s"


def stage_line(metrics: dict) -> str:
    events = metrics.get("events", {})
    parts = []
    for stage, event in STAGE_EVENTS.items():
        reached = metrics.get("stages", {}).get(stage, False)
        at = events.get(event)
        parts.append(f"{stage} {'at ' + _seconds(at) if reached and at is not None else 'yes' if reached else 'no'}")
    return "stages:   " + ", ".join(parts)


def give_lines(give: dict) -> list[str]:
    if not give or not give.get("perception_enabled"):
        return ["GIVE:     head camera off (no perception or prompts)"]
    summary = give["summary"]
    accuracy = summary["gesture_accuracy"]
    by_phase = ", ".join(f"{phase} {v['accuracy']:.0%}" for phase, v in accuracy.items()
                         if phase != "overall")
    overall = accuracy["overall"]["accuracy"]
    grounding = summary["grounding"]
    health = summary["perception_health"]
    match = "match" if grounding["grounded_is_target"] else "no match"
    lines = [f"gestures: {'-' if overall is None else f'{overall:.0%}'} correct ({by_phase})",
             (f"grounded: {grounding['grounded_object'] or 'nothing'} "
              f"(target {grounding['target']}: {match})")]
    delays = summary["gesture_to_instruction_s"]
    if delays:
        lines.append("instr.:   " + ", ".join(f"{g} after {_seconds(s)}" for g, s in delays.items()))
    if health["perception_lost"]:
        lines.append("WARNING:  the human gestured but the hand was never detected "
                     "(perception_lost)")
    return lines


def summary_lines(record: dict, out_dir: Path | None) -> list[str]:
    """The end-of-episode summary (see the module docstring)."""
    rtf = record.get("real_time_factor")
    lines = [f"episode:  {record['sim_time_s']:.1f} s simulated in {record['wall_time_s']:.1f} s"
             + (f" (real-time factor {rtf:.2f})" if rtf else "")
             + (" -- INTERRUPTED" if record.get("interrupted") else "")]
    metrics = record.get("metrics")
    if metrics:
        lines.append(stage_line(metrics))
        lines.append(f"failure:  {metrics.get('failure') or 'none'}")
    stops = record.get("safety", {}).get("safe_stops", {})
    for reason, entry in stops.items():
        lines.append(f"safe stop: {reason} (from {_seconds(entry['first_time_s'])}, {entry['steps']} steps)")
    if record.get("policy_error_reason"):
        lines.append(f"policy error: {record['policy_error_reason']}")
    lines += give_lines(record.get("give"))
    if out_dir is not None:
        lines.append(f"outputs:  {out_dir} (episode.json, replay.html, head.mp4, give.mp4, "
                     f"keyframes, hand.npz)")
    return lines
