"""The hand benchmark's metrics on hand-made frames and observations."""

import numpy as np
import pytest

from give_drake.bench.hand import metrics
from give_drake.training.hand_data import HeldOutFrame
from give_drake.common.hand_types import HandObservation


def frame(gesture, present=True, settled=True, x=100.0):
    uv = np.column_stack([np.full(21, x), np.linspace(100, 200, 21)])
    p_C = np.tile([0.0, 0.0, 1.0], (21, 1))
    return HeldOutFrame(np.zeros((480, 640, 3), np.uint8), None, uv, p_C, present,
                        gesture if present else "none", "POINTING", settled, False, "unseen_1",
                        [], 0)


def seen(f, gesture, dx=0.0, present=True):
    if not present:
        return {"observation": HandObservation.empty(), "seconds": 0.002, "cpu_seconds": 0.001}
    obs = HandObservation(hand_present=True, keypoints_px=f.keypoints_px + [dx, 0.0],
                          confidence=np.ones(21), gesture=gesture)
    return {"observation": obs, "seconds": 0.004, "cpu_seconds": 0.003}


def test_metrics_count_detections_errors_and_gestures():
    frames = [frame("pointing"), frame("pointing"), frame("open_palm"), frame("other"),
              frame("other", settled=False), frame("none", present=False)]
    results = [seen(frames[0], "pointing", 3.0), seen(frames[1], "other", 5.0),
               seen(frames[2], "open_palm", 4.0), seen(frames[3], "none", present=False),
               seen(frames[4], "pointing", 4.0), seen(frames[5], "other", 1.0)]
    m = metrics(frames, results)
    assert m["hand_frames"] == 5 and m["detection_rate"] == pytest.approx(4 / 5)
    assert m["false_positive_rate"] == 1.0
    assert m["kp_mean_px"] == pytest.approx(4.0) and m["kp_median_px"] == pytest.approx(4.0)
    assert m["gesture_acc_pointing"] == 0.5 and m["gesture_acc_open_palm"] == 1.0
    assert m["gesture_acc_other"] == 0.0          # the missed hand counts as wrong
    assert m["gesture_n_other"] == 1              # the unsettled frame is left out
    assert m["gesture_acc_all"] == pytest.approx(2 / 4)
    assert m["latency_ms_mean"] == pytest.approx(1e3 * np.mean([r["seconds"] for r in results]))


def test_keypoints_outside_the_image_are_not_scored():
    f = frame("pointing", x=-50.0)
    f.keypoints_px[:15, 0] = 100.0                  # 15 inside, 6 outside
    result = seen(f, "pointing", 0.0)
    result["observation"].keypoints_px[15:] += 1000.0
    assert metrics([f], [result])["kp_mean_px"] == 0.0


def test_settled_sample_names_each_person_class_below_the_goal_and_tabulates():
    from give_drake.bench.hand import settled_goal_misses, settled_table

    def m(gesture, correct, n, error=1.0):
        return {"learned": {f"gesture_acc_{gesture}": correct / n, f"gesture_n_{gesture}": n,
                            "kp_mean_px": error}}
    settled = {"grid_a": {"near": {"pointing": m("pointing", 60, 60), "open_palm": m("open_palm", 59, 60)},
                          "far": {"pointing": m("pointing", 58, 60, 2.4), "open_palm": m("open_palm", 60, 60)}},
               "grid_b": {"near": {"pointing": m("pointing", 60, 60), "open_palm": m("open_palm", 60, 60)},
                          "far": {"pointing": m("pointing", 60, 60), "open_palm": m("open_palm", 0, 1)}}}
    assert settled_goal_misses(settled, "learned") == ["grid_a far pointing: 58/60",
                                                        "grid_b far open_palm: 0/1"]
    table = settled_table({"settled": settled, "people": {"grid_a": {"hand_scale": 0.75},
                                                          "grid_b": {"hand_scale": 1.3}}})
    rows = table.splitlines()
    assert rows[0].count("|") == 8 and len(rows) == 4
    assert rows[2] == "| grid_a | 0.75 | 60/60 | 59/60 | 58/60 | 60/60 | 2.40 |"
