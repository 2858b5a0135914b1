"""Benchmarks: ``python -m give_drake.bench [--only station,planning,...] [--out DIR]``.

Each section measures one part on this machine (one process, so one core for
the simulation) and prints a Markdown table; ``--out`` writes ``bench.json``
and ``bench.md`` into DIR (default ``runs/bench-<timestamp>``).  The numbers in
BENCHMARKS.md come from this command.
"""

from __future__ import annotations

import importlib
import platform
import time
from pathlib import Path

import numpy as np

from give_drake.common.paths import DEFAULT_SCENARIO, REPO_ROOT


def bench_station(duration: float = 20.0, profile: bool = True) -> dict:
    """Wall time and real-time factor of an episode with both cameras at 10 Hz
    and with them off, the renders each camera image did, the CPU time of the
    renderer's own threads, the time per rendered frame (head colour / depth /
    label, wrist colour), and (``profile``, py-spy installed) the profile
    summary: each system's share of a whole profiled episode, cameras on and off."""
    give, wall, counts = _timed_episode(duration, cameras=True)
    _, wall_both, counts_both = _timed_episode(duration, cameras=True, wrist=True)
    _, wall_physics, _ = _timed_episode(duration, cameras=False)
    out = {
        "episode_duration_s": duration,
        "wall_time_s": wall,
        "real_time_factor": duration / wall,
        "both_cameras_wall_s": wall_both,
        "both_cameras_real_time_factor": duration / wall_both,
        "physics_only_wall_s": wall_physics,
        "physics_only_real_time_factor": duration / wall_physics,
        **counts,
        "both_cameras": counts_both,
        **_render_times(give),
    }
    if profile:
        from give_drake.bench.profile import py_spy, run_all
        try:
            py_spy()
        except RuntimeError as e:
            out["profile"] = str(e)
        else:
            profiled = run_all()
            out["profile"] = {name: section["group_share"] for name, section in profiled.items()}
    return out


def _timed_episode(duration: float, cameras: bool, wrist: bool = False):
    """(GiveDiagram, wall s of AdvanceTo, render counts and renderer-thread CPU s);
    ``wrist``: render the wrist camera too (the expert does not read it)."""
    from pydrake.systems.analysis import Simulator

    from give_drake.diagram.builder import MakeGiveDiagram
    from give_drake.scenario import load_scenario

    scenario = load_scenario(DEFAULT_SCENARIO, {"duration": duration})
    scenario.head_camera.enabled = scenario.wrist_camera.enabled = cameras
    scenario.wrist_camera.only_when_consumed = not wrist
    give = MakeGiveDiagram(scenario)
    simulator = Simulator(give.diagram)
    simulator.Initialize()
    threads_before = _thread_cpu_s()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    threads = {name: cpu - threads_before.get(name, 0.0) for name, cpu in _thread_cpu_s().items()}
    counts = {"main_thread_cpu_s": threads.pop("main", 0.0),
              "renderer_threads_cpu_s": sum(cpu for name, cpu in threads.items()
                                            if name.startswith("llvmpipe"))}
    if cameras:
        context = simulator.get_context()
        for hold in ("head_rgb_hold", "head_depth_hold", "wrist_rgb_hold"):
            if give.station.HasSubsystemNamed(hold):
                system = give.station.GetSubsystemByName(hold)
                counts[f"{hold}_rendered"] = system.rendered_frames(context)
                counts[f"{hold}_skipped"] = system.skipped_frames(context)
                times = system.render_times_s
                if len(times) > 1:                   # the first one compiles shaders
                    counts[f"{hold}_in_loop_median_ms"] = 1e3 * float(np.median(times[1:]))
                    counts[f"{hold}_first_ms"] = 1e3 * times[0]
    return give, wall, counts


def _thread_cpu_s() -> dict:
    """CPU seconds (user + system) of this process's threads by name ("main" for
    the main thread; Mesa's llvmpipe-N rasterise for VTK), summed per name."""
    import os

    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for task in Path("/proc/self/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        name = "main" if int(task.name) == os.getpid() else name
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick
    return out


def _render_times(give, repeats: int = 20) -> dict:
    """Median time to render one image from each camera (the RgbdSensor
    renders; the zero-order holds after it only keep the result)."""
    context = give.diagram.CreateDefaultContext()
    plant_context = give.plant.GetMyContextFromRoot(context)
    robot = give.plant.GetModelInstanceByName("r1_lite")
    q0 = give.plant.GetPositions(plant_context, robot)
    out = {}
    for camera_name, kinds in (("head_camera", ("color", "depth", "label")),
                               ("wrist_camera", ("color",))):
        if not give.station.HasSubsystemNamed(camera_name):
            continue                  # not rendered in this episode (nobody reads it)
        sensor = give.station.GetSubsystemByName(camera_name)
        sensor_context = sensor.GetMyContextFromRoot(context)
        for kind in kinds:
            port = {"color": sensor.color_image_output_port(),
                    "depth": sensor.depth_image_32F_output_port(),
                    "label": sensor.label_image_output_port()}[kind]
            samples = []
            for k in range(repeats):
                # Move the arm a little so the render cache is invalidated.
                give.plant.SetPositions(plant_context, robot, q0 + 1e-4 * (k % 2))
                start = time.perf_counter()
                port.Eval(sensor_context)
                samples.append(time.perf_counter() - start)
            out[f"{camera_name}_{kind}_ms"] = 1e3 * float(np.median(samples))
    return out


def bench_safety() -> dict:
    """Safety filter solve times (all constraints on), their growth with the
    number of collision spheres, and pink on the same problem."""
    from give_drake.bench import safety as b
    return {"filter_step": b.bench_filter_step(repeats=3), "sphere_scaling": b.bench_sphere_scaling(),
            "pink_comparison": b.bench_pink_comparison()}


def bench_ray(k_values=tuple(range(2, 13)), tolerance_px: float = 15.0) -> dict:
    """The fixed-K ray (paper eq. 1-2) against the depth-adaptive ray on rendered
    pointing scenes: 3 target locations x 3 participants, near and far hand.

    Fixed-K endpoints come from the oracle keypoints for every K at once
    (p'_top = p_base + K (p_tip - p_base)); a hit is an endpoint within
    ``tolerance_px`` of the pointed fruit's image centre."""
    import itertools

    from give_drake.training.pointing_scenes import render_pointing_frame

    out = {}
    for far in (False, True):
        frames = [render_pointing_frame(loc, who, far)
                  for loc, who in itertools.product("ABC", ("seen", "unseen_1", "unseen_2"))]
        fixed = {}
        for k in k_values:
            errors = []
            for f in frames:
                kp = f.observation.keypoints_px
                end = kp[5] + k * (kp[8] - kp[5])
                errors.append(np.linalg.norm(end - f.target_px))
            fixed[f"K={k}"] = float(np.mean(np.array(errors) <= tolerance_px))
        adaptive = float(np.mean([f.endpoint_valid and f.error_px <= tolerance_px for f in frames]))
        out["far_hand" if far else "near_hand"] = {
            "cases": len(frames), "depth_adaptive_hit_rate": adaptive,
            "depth_adaptive_median_error_px": float(np.median([f.error_px for f in frames])),
            "fixed_k_hit_rate": fixed, "best_fixed_k": max(fixed, key=fixed.get)}
    return out


def bench_perception_validation() -> dict:
    """The paper's perception-validation table (gesture recognition, target
    grounding, execution suggestion, without and with the visual overlay) for
    the SIP backends available offline (``rules``), on rendered pointing
    frames: the peach at A, B, C for each participant; target grounding is
    judged by the image third (left / center / right) the answer names."""
    import itertools

    from give_drake.bench.prompt import LabelledFrame, perception_validation_table
    from give_drake.training.pointing_scenes import render_pointing_frame
    from give_drake.prompt.sip_backends import make_backend
    from give_drake.prompt.config import PromptConfig
    from give_drake.prompt.vgp import CameraIntrinsics, VgpConfig

    frames = []
    for location, who in itertools.product("ABC", ("seen", "unseen_1", "unseen_2")):
        f = render_pointing_frame(location, who, far=False)
        side = ("left", "center", "right")[min(2, int(3 * f.target_px[0] / f.rgb.shape[1]))]
        frames.append(LabelledFrame(rgb=f.rgb, hand=f.observation, gesture="pointing",
                                    expected_action="pick", target_side=side, depth=f.depth))
    intrinsics = CameraIntrinsics(width=640, height=480, fx=240 / np.tan(np.radians(73.51) / 2),
                                  fy=240 / np.tan(np.radians(73.51) / 2), cx=320.0, cy=240.0)
    return {"rules": perception_validation_table(
        frames, make_backend(PromptConfig(backend="rules")), VgpConfig(mode="ray"), intrinsics)}


# name -> "module:function"; a section's module is imported only when it runs.
SECTIONS = {
    "station": "give_drake.bench.sections:bench_station",
    "profile": "give_drake.bench.profile:run_all",
    "physics": "give_drake.bench.physics:run_all",
    "ray": "give_drake.bench.sections:bench_ray",
    "perception_validation": "give_drake.bench.sections:bench_perception_validation",
    "ik_smoother": "give_drake.bench.trajectory:bench_all",
    "safety": "give_drake.bench.sections:bench_safety",
    "prompt": "give_drake.bench.prompt:run_all",
    "hand": "give_drake.bench.hand:run_all",
    "openpi": "give_drake.bench.openpi:run_all",
    "safety_closed_loop": "give_drake.bench.safety_closed_loop:run_all",
    "reach": "give_drake.bench.reach:run_all",
    "reach_handover": "give_drake.bench.reach:run_handover",
    "flow": "give_drake.bench.flow:run_all",
    "grounding": "give_drake.bench.grounding:run_all",
}


def section_function(name: str):
    module, func = SECTIONS[name].split(":")
    return getattr(importlib.import_module(module), func)


def machine() -> dict:
    import os
    return {"date": time.strftime("%Y-%m-%d"), "python": platform.python_version(),
            "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "platform": platform.platform()}


def to_markdown(results: dict) -> str:
    lines = [f"Machine: {results['machine']}", ""]
    for section, values in results["sections"].items():
        lines += [f"## {section}", "", "| metric | value |", "| --- | --- |"]
        for key, value in _flatten(values):
            shown = f"{value:.4g}" if isinstance(value, float) else str(value)
            lines.append(f"| {key} | {shown} |")
        lines.append("")
    return "\n".join(lines)


def _flatten(values: dict, prefix: str = ""):
    for key, value in values.items():
        if isinstance(value, dict):
            yield from _flatten(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value
