"""The end-of-episode summary names stages, failure, GIVE scores and the outputs."""

from pathlib import Path

from give_drake.diagram.episode_summary import summary_lines


def record(**extra):
    r = {"sim_time_s": 12.0, "wall_time_s": 30.0, "real_time_factor": 0.4,
         "metrics": {"stages": {"identify": True, "grasp": True, "react": False,
                                "handover": False},
                     "events": {"identify_time": 7.5, "lift_time": 10.25},
                     "failure": "timeout"},
         "give": {"perception_enabled": True, "summary": {
             "gesture_accuracy": {"POINTING": {"accuracy": 0.9}, "overall": {"accuracy": 0.8}},
             "grounding": {"grounded_object": "mango", "target": "peach",
                           "grounded_is_target": False},
             "gesture_to_instruction_s": {"pointing": 5.7},
             "perception_health": {"perception_lost": False}}}}
    r.update(extra)
    return r


def test_summary_lines():
    text = "\n".join(summary_lines(record(), Path("runs/x")))
    assert "identify at 7.5 s" in text and "grasp at 10.2 s" in text and "react no" in text
    assert "failure:  timeout" in text
    assert "80% correct" in text and "POINTING 90%" in text
    assert "mango (target peach: no match)" in text
    assert "pointing after 5.7 s" in text
    assert "runs/x" in text and "INTERRUPTED" not in text


def test_summary_marks_interruption_and_lost_perception():
    r = record(interrupted=True)
    r["give"]["summary"]["perception_health"]["perception_lost"] = True
    text = "\n".join(summary_lines(r, None))
    assert "INTERRUPTED" in text and "perception_lost" in text


def test_summary_says_why_the_filter_stopped():
    r = record(safety={"steps": 1200, "fallback_steps": {"least shortfall": 3},
                       "safe_stops": {"qp maximum iterations reached": {"steps": 2, "first_time_s": 14.06}}})
    text = "\n".join(summary_lines(r, None))
    assert "safe stop: qp maximum iterations reached (from 14.1 s, 2 steps)" in text
    assert "safe stop" not in "\n".join(summary_lines(record(), None))
