"""Run one simulated GIVE handover episode.

    python -m give_drake.simulate [--scenario diagrams/handover.yaml] [--out DIR]
                                  [--seed N] [--duration S] [--meshcat]

Writes into DIR (default: a new ``runs/<timestamp>`` folder):

  episode.json   scenario echo, seed, sim time, wall time, real-time factor,
                 the human's phase timeline and (once a policy runs) the metrics
  replay.html    Drake Meshcat's self-contained recording (opens offline)
  head.mp4       the head camera's video at the camera rate
  head_*.png     keyframes of the head camera (first frame, then every 5 s)

A bad scenario file exits with code 2 and a one-line message naming the file
and the field.  ``--meshcat`` serves the live view and prints its URL.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import sys
import time
from pathlib import Path

import imageio.v2 as imageio
import numpy as np

from give_drake.paths import DEFAULT_SCENARIO, REPO_ROOT
from give_drake.scenario import ScenarioError, load_scenario

KEYFRAME_PERIOD_S = 5.0


def default_out_dir() -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = REPO_ROOT / "runs" / stamp
    suffix = 1
    while out.exists():
        out = REPO_ROOT / "runs" / f"{stamp}-{suffix}"
        suffix += 1
    return out


class HeadVideoSink:
    """Streams head frames to ``head.mp4`` and saves PNG keyframes."""

    def __init__(self, out_dir: Path, fps: float):
        self.out_dir = out_dir
        self.writer = imageio.get_writer(out_dir / "head.mp4", fps=fps, codec="libx264",
                                         quality=7, macro_block_size=8)
        self.frames = 0
        self.keyframes: list[str] = []
        self._next_keyframe = 0.0

    def __call__(self, t: float, rgb: np.ndarray) -> None:
        self.writer.append_data(rgb)
        self.frames += 1
        if t + 1e-9 >= self._next_keyframe:
            name = f"head_{int(round(t * 1000)):06d}ms.png"
            imageio.imwrite(self.out_dir / name, rgb)
            self.keyframes.append(name)
            self._next_keyframe += KEYFRAME_PERIOD_S

    def close(self) -> None:
        self.writer.close()


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m give_drake.simulate",
        description="Run one simulated GIVE grasp-then-handover episode and record it.")
    parser.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO,
                        help="scenario YAML file (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: a new runs/<timestamp> folder)")
    parser.add_argument("--seed", type=int, default=None,
                        help="random seed (default: the scenario's random_seed)")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds (default: the scenario's duration)")
    parser.add_argument("--meshcat", action="store_true",
                        help="serve the live Meshcat view and print its URL")
    return parser.parse_args(argv)


def run_episode(scenario, out_dir: Path | None, live_meshcat: bool = False) -> dict:
    """Simulate ``scenario`` and return the episode record.

    With ``out_dir`` the run folder gets episode.json, replay.html, head.mp4 and
    keyframes; with ``None`` nothing is written and no Meshcat is started
    (sweeps).
    """
    from pydrake.geometry import Meshcat
    from pydrake.systems.analysis import Simulator

    from give_drake.diagram import MakeGiveDiagram

    recording = out_dir is not None
    if recording:
        out_dir.mkdir(parents=True, exist_ok=True)
    meshcat = Meshcat() if (recording or live_meshcat) else None
    if live_meshcat:
        print(f"Meshcat live view: {meshcat.web_url()}", flush=True)
    give = MakeGiveDiagram(scenario, meshcat=meshcat,
                           recorders=_recorders(scenario, out_dir) if recording else None)
    simulator = Simulator(give.diagram)
    simulator.set_target_realtime_rate(1.0 if live_meshcat else 0.0)
    if meshcat is not None:
        meshcat.StartRecording(frames_per_second=30.0)
    simulator.Initialize()
    wall_start = time.perf_counter()
    simulator.AdvanceTo(scenario.duration)
    wall = time.perf_counter() - wall_start
    context = simulator.get_context()
    record = {
        "scenario": dc.asdict(scenario),
        "seed": scenario.random_seed,
        "sim_time_s": context.get_time(),
        "wall_time_s": wall,
        "real_time_factor": scenario.duration / wall if wall > 0 else None,
        "human_phases": give.human_actor.phase_log(context),
    }
    record.update(give.episode_results(context))
    if recording:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        (out_dir / "replay.html").write_text(meshcat.StaticHtml())
        give.close_recorders()
        video = give.video
        record["head_video"] = ({"file": "head.mp4", "frames": video.frames,
                                 "keyframes": video.keyframes} if video else None)
        (out_dir / "episode.json").write_text(json.dumps(record, indent=2, default=jsonable))
    return record


def _recorders(scenario, out_dir: Path):
    if not scenario.head_camera.enabled:
        return {}
    return {"head_rgb": (1.0 / scenario.head_camera.rate_hz,
                         HeadVideoSink(out_dir, scenario.head_camera.rate_hz))}


def jsonable(value):
    """``json.dumps`` default for episode records: numpy values become plain ones."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return str(value)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        overrides = {}
        if args.seed is not None:
            overrides["random_seed"] = args.seed
        if args.duration is not None:
            overrides["duration"] = args.duration
        scenario = load_scenario(args.scenario, overrides)
        out_dir = args.out or default_out_dir()
        record = run_episode(scenario, out_dir, args.meshcat)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"episode: {record['sim_time_s']:.1f} s simulated in {record['wall_time_s']:.1f} s "
          f"(real-time factor {record['real_time_factor']:.2f})")
    print(f"outputs written to {out_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
