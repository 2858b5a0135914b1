"""Hand-gesture benchmark: the learned estimator and MediaPipe, per held-out person.

``run_all()`` renders scripted episodes of every person of the held-out grid
(``training.participants.heldout_grid``: generated from seeds that training
never draws, hand scales over the whole accepted range, each under their own
lighting) -- near hand and far hand (``HumanActorConfig.far_hand`` with the
person's far-hand offset) separately -- plus frames with the hand out of view,
and runs each backend on the same frames, one episode at a time in time order
(so the learned tracker and MediaPipe's tracking mode carry state within an
episode and are reset between episodes).  A second, larger sample
(``settled_frames``: 60 frames per person, condition and goal class, every one
while the hand holds the gesture) measures each person's pointing and
open-palm accuracy against the 98 % goal with the learned variants
(``settled``, ``settled_below_goal``, ``settled_table``).  The process is
pinned to one CPU core and torch to one thread while it measures.

Metrics per backend and condition:
  detection_rate      hand reported present / frames with the hand in view
  false_positive_rate hand reported present / frames without a hand
  kp_mean_px, kp_median_px  keypoint error (px at 640 x 480) over detected
                      frames, keypoints inside the image
  gesture_acc_<class> correct gesture / settled frames of that true class
                      (a missed hand counts as wrong); settled = the hand holds
                      a pose, not between two gestures
  latency_ms_mean / _p95    wall time of one frame (estimator + classifier)
  cpu_ms_mean         CPU time of one frame (robust to other load on the core)
"""

from __future__ import annotations

import os
import time

import numpy as np

from give_drake.training.hand_data import HeldOutFrame, inside_image, render_heldout
from give_drake.training.participants import Person, heldout_grid

UNSEEN = ("unseen_1", "unseen_2")
GESTURE_CLASSES = ("pointing", "open_palm", "other")
CONDITIONS = ("near", "far")
# The two hardest grid people (smallest and largest hand) for quick checks.
EXTREME_PEOPLE = ("smallest_hand", "largest_hand")


def extreme_people() -> list[Person]:
    """The grid people with the smallest and the largest hand."""
    grid = sorted(heldout_grid(), key=lambda p: p.participant.hand_scale)
    return [grid[0], grid[-1]]


def heldout_frames(frames_per_participant: int = 60, far_hand: bool = False,
                   seed: int = 100, people=UNSEEN, settled_gestures: tuple = ()) -> list[HeldOutFrame]:
    """Frames of each of ``people`` (names in participants.yaml or generated
    Persons), episodes numbered apart per person (``render_heldout``)."""
    frames = []
    for k, who in enumerate(people):
        name = who.name if isinstance(who, Person) else who
        for frame in render_heldout(who, frames_per_participant, seed=seed + k,
                                    far_hand=far_hand, renderer=renderer_for(who),
                                    settled_gestures=settled_gestures):
            frame.episode += 1000 * k
            frame.participant = name
            frames.append(frame)
    return frames


def no_hand_frames(count: int = 12, seed: int = 7, who="unseen_1") -> list[HeldOutFrame]:
    """Frames with the participant's hand out of view."""
    from give_drake.training.hand_data import HandDataConfig, PoseSampler

    renderer = renderer_for(who)
    name = who.name if isinstance(who, Person) else who
    sampler = PoseSampler(renderer, HandDataConfig(), np.random.default_rng(seed))
    port = renderer.plant.get_body_poses_output_port()
    frames = []
    for i in range(count):
        renderer.set_human(sampler._out_of_view())
        uv, p_C = renderer.keypoints()
        frames.append(HeldOutFrame(renderer.render(), None, uv, p_C, False, "none", "OUT_OF_VIEW",
                                   True, False, name, list(port.Eval(renderer.plant_context)),
                                   episode=-1 - i))
    return frames


_RENDERERS = {}


def renderer_for(who):
    """A cached StationRenderer holding ``who`` (a participants.yaml name or a
    generated Person, under their lighting); its plant gives the oracle the
    participant's own keypoint frames."""
    from give_drake.training.hand_data import StationRenderer, renderer_for_person

    name = who.name if isinstance(who, Person) else who
    if name not in _RENDERERS:
        _RENDERERS[name] = (renderer_for_person(who) if isinstance(who, Person)
                            else StationRenderer(participant_name=who))
    return _RENDERERS[name]


def make_system(backend: str, participant="seen", **overrides):
    """A HandGestureSystem for the station's head camera (``participant``'s plant)."""
    from give_drake.perception.hand_gesture_system import HandGestureSystem, PerceptionConfig

    renderer = renderer_for(participant)
    config = PerceptionConfig(backend=backend, **overrides)
    return HandGestureSystem(config, renderer.X_WC, renderer.K, (640, 480),
                             plant=renderer.plant, human_instance=renderer.human)


def evaluate(frames: list[HeldOutFrame], backend: str, **overrides) -> list[dict]:
    """Run a backend over ``frames`` (a system per participant, frames in order)."""
    results = [None] * len(frames)
    for participant in dict.fromkeys(f.participant for f in frames):
        indices = [i for i, f in enumerate(frames) if f.participant == participant]
        system = make_system(backend, participant, **overrides)
        for i, result in zip(indices, run_backend(system, [frames[i] for i in indices])):
            results[i] = result
        if hasattr(system._backend, "close"):
            system._backend.close()
    return results


def run_backend(system, frames: list[HeldOutFrame]) -> list[dict]:
    """Observations of every frame, in order, resetting the track per episode."""
    results, box, episode = [], None, None
    backend = system._backend
    for index, frame in enumerate(frames):
        if frame.episode != episode:
            box, episode = None, frame.episode
            if hasattr(backend, "reset"):
                backend.reset()
        start, cpu_start = time.perf_counter(), time.process_time()
        observation, box = system.observe(frame.rgb, box=box, body_poses=frame.body_poses,
                                          frame_index=index)
        results.append({"observation": observation, "seconds": time.perf_counter() - start,
                        "cpu_seconds": time.process_time() - cpu_start})
    return results


def keypoint_errors(frame: HeldOutFrame, observation) -> np.ndarray:
    """Per-keypoint pixel error for the keypoints inside the image (NaN for dropped)."""
    mask = inside_image(frame.keypoints_px, frame.keypoints_camera)
    error = np.linalg.norm(np.asarray(observation.keypoints_px) - frame.keypoints_px, axis=1)
    return error[mask]


def metrics(frames: list[HeldOutFrame], results: list[dict]) -> dict:
    present = [(f, r["observation"]) for f, r in zip(frames, results) if f.present]
    absent = [(f, r["observation"]) for f, r in zip(frames, results) if not f.present]
    detected = [(f, o) for f, o in present if o.hand_present]
    errors = np.concatenate([keypoint_errors(f, o) for f, o in detected]) if detected else np.array([])
    errors = errors[np.isfinite(errors)]
    out = {"frames": len(frames), "hand_frames": len(present),
           "detection_rate": len(detected) / max(len(present), 1)}
    if absent:
        out["false_positive_rate"] = sum(o.hand_present for _, o in absent) / len(absent)
    out["kp_mean_px"] = float(errors.mean()) if errors.size else float("nan")
    out["kp_median_px"] = float(np.median(errors)) if errors.size else float("nan")
    correct_all = total_all = 0
    for gesture in GESTURE_CLASSES:
        chosen = [(f, o) for f, o in present if f.settled and f.true_gesture == gesture]
        correct = sum((o.gesture if o.hand_present else "none") == gesture for _, o in chosen)
        out[f"gesture_acc_{gesture}"] = correct / len(chosen) if chosen else float("nan")
        out[f"gesture_n_{gesture}"] = len(chosen)
        correct_all, total_all = correct_all + correct, total_all + len(chosen)
    out["gesture_acc_all"] = correct_all / max(total_all, 1)
    seconds = np.array([r["seconds"] for r in results])
    out["latency_ms_mean"] = float(1e3 * seconds.mean())
    out["latency_ms_p95"] = float(1e3 * np.percentile(seconds, 95))
    out["cpu_ms_mean"] = float(1e3 * np.mean([r["cpu_seconds"] for r in results]))
    return out


# --- goals ---------------------------------------------------------------------------

GOAL_MEAN_PX = 2.5               # mean keypoint error, every person, near and far
GOAL_GESTURE_ACCURACY = 0.98     # pointing and open palm, every person, near and far
GOAL_CLASSES = ("pointing", "open_palm")


def allowed_misses(n: int, accuracy: float = GOAL_GESTURE_ACCURACY, alpha: float = 0.01) -> int:
    """The most misses in ``n`` frames that a classifier of the goal ``accuracy``
    still shows with probability >= alpha: the smallest k with
    P(X > k) < alpha, X ~ Binomial(n, 1 - accuracy).  More misses reject the goal."""
    from math import comb

    q = 1.0 - accuracy
    tail = 1.0
    for k in range(n + 1):
        tail -= comb(n, k) * q ** k * (1 - q) ** (n - k)        # tail = P(X > k)
        if tail < alpha:
            return k
    return n


def frame_errors(frames: list[HeldOutFrame], results: list[dict]) -> np.ndarray:
    """Mean keypoint error of each frame with the hand in view and detected."""
    out = []
    for f, r in zip(frames, results):
        if f.present and r["observation"].hand_present:
            errors = keypoint_errors(f, r["observation"])
            if np.isfinite(errors).any():
                out.append(float(np.nanmean(errors)))
    return np.array(out)


def goal_failures(groups: dict, z: float = 2.33) -> list[str]:
    """Which goals the observations reject; ``groups`` = {label: (frames, results)}
    (one person and condition each).

    Error: a group fails when its mean frame error exceeds GOAL_MEAN_PX by more
    than z standard errors, mean > 2.5 + z s / sqrt(n) (one-sided, z = 2.33: 1 %).
    Gestures: over all groups together, a class fails when its misses (a missed
    hand counts) exceed ``allowed_misses`` for GOAL_GESTURE_ACCURACY."""
    failures = []
    counts = {gesture: [0, 0] for gesture in GOAL_CLASSES}
    for label, (frames, results) in groups.items():
        errors = frame_errors(frames, results)
        hand_frames = sum(f.present for f in frames)
        if len(errors) < max(0.9 * hand_frames, 2):
            failures.append(f"{label}: hand detected in {len(errors)} of {hand_frames} frames")
            continue
        limit = GOAL_MEAN_PX + z * errors.std(ddof=1) / np.sqrt(len(errors))
        if errors.mean() > limit:
            failures.append(f"{label}: mean error {errors.mean():.2f} px > {limit:.2f} px")
        for f, r in zip(frames, results):
            if f.present and f.settled and f.true_gesture in counts:
                seen = r["observation"].gesture if r["observation"].hand_present else "none"
                counts[f.true_gesture][0] += seen != f.true_gesture
                counts[f.true_gesture][1] += 1
    for gesture, (misses, n) in counts.items():
        if n == 0 or misses > allowed_misses(n):
            failures.append(f"{gesture}: {misses} of {n} settled frames wrong "
                            f"(at most {allowed_misses(n) if n else 0} for {GOAL_GESTURE_ACCURACY:.0%})")
    return failures


def _pin_to_one_core():
    import torch

    previous = (os.sched_getaffinity(0), torch.get_num_threads())
    os.sched_setaffinity(0, {min(previous[0])})
    torch.set_num_threads(1)
    return previous


def _restore(previous) -> None:
    import torch

    os.sched_setaffinity(0, previous[0])
    torch.set_num_threads(previous[1])


def _peers() -> dict:
    """MediaPipe Hands (tracking mode) when it is installed."""
    try:
        import mediapipe  # noqa: F401
    except ImportError:
        return {}
    return {"mediapipe": ("mediapipe", {})}


def grid_frames(people, near_frames: int, far_frames: int, seed: int = 300) -> dict:
    """{person name: {"near": frames, "far": frames}}: per condition, half the
    frames at random times of scripted episodes (every phase, transitions
    included) and half while the hand holds pointing or the open palm (so each
    goal class has enough settled frames), episodes numbered apart."""
    out = {}
    for k, person in enumerate(people):
        out[person.name] = {}
        for condition, count, far in (("near", near_frames, False), ("far", far_frames, True)):
            base = seed + 4 * k + 2 * far
            frames = render_heldout(person, count - count // 2, seed=base, far_hand=far,
                                    renderer=renderer_for(person))
            held = render_heldout(person, count // 2, seed=base + 1, far_hand=far,
                                  renderer=renderer_for(person), settled_gestures=GOAL_CLASSES)
            for frame in held:
                frame.episode += 500
            out[person.name][condition] = frames + held
    return out


def run_grid(frames: dict, backends: dict) -> dict:
    """{person: {condition: {backend: metrics}}}; backends = {name: (backend, overrides)}."""
    out = {}
    for person, by_condition in frames.items():
        out[person] = {}
        for condition, condition_frames in by_condition.items():
            out[person][condition] = {
                name: metrics(condition_frames, evaluate(condition_frames, backend, **overrides))
                for name, (backend, overrides) in backends.items()}
    return out


def worst_case(per_person: dict, backend: str) -> dict:
    """Per condition: the largest mean error and the lowest detection / pointing /
    open-palm accuracy over the people, with who it was."""
    out = {}
    for condition in CONDITIONS:
        rows = {p: c[condition][backend] for p, c in per_person.items() if condition in c}
        summary = {}
        for key, pick in (("kp_mean_px", max), ("detection_rate", min),
                          ("gesture_acc_pointing", min), ("gesture_acc_open_palm", min)):
            values = {p: r[key] for p, r in rows.items() if np.isfinite(r[key])}
            if values:
                who = pick(values, key=values.get)
                summary[key] = {"value": values[who], "person": who}
        out[condition] = summary
    return out


def settled_frames(people, count: int, seed: int = 9000) -> dict:
    """{person: {condition: {gesture: frames}}}: ``count`` frames per person,
    condition and goal class, all while the hand holds that gesture, so each
    person's accuracy is measured on enough frames to tell 98 % from 93 % (one
    miss in the grid's 9-25 settled frames of a class is already 89-96 %)."""
    out = {}
    for k, person in enumerate(people):
        out[person.name] = {}
        for condition, far in (("near", False), ("far", True)):
            out[person.name][condition] = {
                gesture: render_heldout(person, count, seed=seed + 8 * k + 2 * far + g, far_hand=far,
                                        renderer=renderer_for(person), settled_gestures=(gesture,))
                for g, gesture in enumerate(GOAL_CLASSES)}
    return out


def run_settled(frames: dict, backends: dict) -> dict:
    """{person: {condition: {gesture: {backend: metrics}}}} on ``settled_frames``."""
    return {person: {condition: {gesture: {name: metrics(f, evaluate(f, backend, **overrides))
                                           for name, (backend, overrides) in backends.items()}
                                 for gesture, f in by_gesture.items()}
                     for condition, by_gesture in by_condition.items()}
            for person, by_condition in frames.items()}


def settled_goal_misses(settled: dict, backend: str) -> list[str]:
    """The person-condition-classes of ``run_settled`` below GOAL_GESTURE_ACCURACY."""
    out = []
    for person, by_condition in settled.items():
        for condition, by_gesture in by_condition.items():
            for gesture, by_backend in by_gesture.items():
                m = by_backend[backend]
                accuracy, n = m[f"gesture_acc_{gesture}"], m[f"gesture_n_{gesture}"]
                if not accuracy >= GOAL_GESTURE_ACCURACY:
                    out.append(f"{person} {condition} {gesture}: {round(accuracy * n)}/{n}")
    return out


def run_all(near_frames: int = 48, far_frames: int = 36, variants: dict | None = None,
            settled_per_class: int = 60) -> dict:
    """The benchmark (module docstring).  ``variants`` = {name: PerceptionConfig
    overrides} runs the learned backend once per entry, e.g. {"learned": {},
    "old": {"weights": "old.pt"}, "no_refine": {"refine_passes": 0}} (default: the
    shipped configuration as ``learned``)."""
    people = heldout_grid()
    backends = {name: ("learned", dict(overrides))
                for name, overrides in (variants or {"learned": {}}).items()}
    backends.update(_peers())
    frames = grid_frames(people, near_frames, far_frames)
    empty = no_hand_frames(who=people[0])
    held = settled_frames(people, settled_per_class) if settled_per_class else {}
    learned = {name: spec for name, spec in backends.items() if spec[0] == "learned"}
    previous = _pin_to_one_core()
    try:
        grid = run_grid(frames, backends)
        no_hand = {name: metrics(empty, evaluate(empty, backend, **overrides))
                   for name, (backend, overrides) in backends.items()}
        settled = run_settled(held, learned)
    finally:
        _restore(previous)
    people_info = {p.name: {"hand_scale": p.participant.hand_scale,
                            "skin_rgb": [round(c, 3) for c in p.participant.skin_rgba[:3]],
                            "sleeve_rgb": [round(c, 3) for c in p.participant.sleeve_rgba[:3]],
                            "lights": len(p.lighting.lights), "seed": p.seed} for p in people}
    return {"people": people_info, "per_person": grid,
            "worst": {name: worst_case(grid, name) for name in backends},
            "settled": settled,
            "settled_below_goal": {name: settled_goal_misses(settled, name) for name in learned},
            "no_hand_false_positive_rate": {n: m["false_positive_rate"] for n, m in no_hand.items()}}


def grid_table(result: dict, backend: str = "learned", peer: str | None = "mediapipe") -> str:
    """The per-person Markdown table of ``run_all``'s result."""
    def pct(x):
        return "-" if not np.isfinite(x) else f"{100 * x:.0f}"

    head = ("| person | scale | skin rgb | lights | hand | mean / median px | detected % "
            "| pointing % (n) | open palm % (n) | other % (n) | ms / frame |")
    if peer:
        head += f" {peer} mean px | {peer} pointing % | {peer} open palm % |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, info in result["people"].items():
        for condition in CONDITIONS:
            m = result["per_person"][name][condition][backend]
            row = (f"| {name} | {info['hand_scale']:.2f} | {tuple(info['skin_rgb'])} | "
                   f"{info['lights'] or 'default'} | {condition} | "
                   f"{m['kp_mean_px']:.2f} / {m['kp_median_px']:.2f} | {pct(m['detection_rate'])} | "
                   f"{pct(m['gesture_acc_pointing'])} ({m['gesture_n_pointing']}) | "
                   f"{pct(m['gesture_acc_open_palm'])} ({m['gesture_n_open_palm']}) | "
                   f"{pct(m['gesture_acc_other'])} ({m['gesture_n_other']}) | "
                   f"{m['cpu_ms_mean']:.1f} |")
            if peer and peer in result["per_person"][name][condition]:
                q = result["per_person"][name][condition][peer]
                row += (f" {q['kp_mean_px']:.2f} | {pct(q['gesture_acc_pointing'])} | "
                        f"{pct(q['gesture_acc_open_palm'])} |")
            lines.append(row)
    return "\n".join(lines)


def settled_table(result: dict, backend: str = "learned") -> str:
    """Per person: settled-gesture accuracy (correct / frames) and mean error,
    near and far, from ``run_all``'s ``settled`` sample."""
    head = "| person | scale |" + "".join(
        f" {c} {g.replace('_', ' ')} |" for c in CONDITIONS for g in GOAL_CLASSES) + " worst mean px |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for name, by_condition in result["settled"].items():
        cells, errors = [], []
        for condition in CONDITIONS:
            for gesture in GOAL_CLASSES:
                m = by_condition[condition][gesture][backend]
                n = m[f"gesture_n_{gesture}"]
                cells.append(f"{round(m[f'gesture_acc_{gesture}'] * n)}/{n}")
                errors.append(m["kp_mean_px"])
        lines.append(f"| {name} | {result['people'][name]['hand_scale']:.2f} | "
                     + " | ".join(cells) + f" | {max(errors):.2f} |")
    return "\n".join(lines)


def evaluate_learned_quick(weights, frames: int = 48) -> dict:
    """Held-out error of fresh weights (used by train_hand): the tracking
    pipeline on near and far frames of the grid's smallest and largest hands."""
    people = extreme_people()
    per_person = frames // (2 * len(people)) or 1
    out = {}
    for condition, far in (("near", False), ("far", True)):
        frames_list = heldout_frames(per_person, far_hand=far, seed=900, people=people)
        result = metrics(frames_list, evaluate(frames_list, "learned", weights=str(weights)))
        out[condition] = {k: round(v, 4) if isinstance(v, float) else v for k, v in result.items()}
    return out
