"""Collect expert demonstrations as a LeRobot v2.1 dataset (the format openpi fine-tunes on).

    python -m give_drake.collect --episodes N --out DIR [--seed S]
                                 [--scenario FILE | --suite FILE] [--workers K] [--fps 10]
                                 [--duration D] [--tail S | --full-duration] [--keep-all]
                                 [--max-attempts M] [--instruction phase|sip]
                                 [--perception oracle|learned|mediapipe] [--execution-noise STD]
                                 [--late-start S]

The paper's 270 demonstrations, one command (both settings, the three locations
and fruits, the seen participant; about 2-3 CPU-minutes per episode):

    python -m give_drake.collect --episodes 270 --out datasets/give_expert --workers 2

The attempt sequence, resuming and the per-frame features are described in
``give_drake.datasets.collection``.  Bad options exit 2 with one line naming what is wrong.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from give_drake.datasets.collection import CollectError, CollectOptions, collect, dataset_size_mb
from give_drake.datasets.lerobot_format import DatasetFormatError


# --- command line ------------------------------------------------------------------

class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line (no usage block), exit code 2."""

    def error(self, message: str):
        self.exit(2, f"error: {message}\n")


def parse_args(argv=None) -> CollectOptions:
    p = OneLineParser(prog="python -m give_drake.collect",
                      description="Collect expert demonstrations as a LeRobot v2.1 dataset.")
    p.add_argument("--episodes", type=int, required=True, help="episodes to keep")
    p.add_argument("--out", type=Path, required=True, help="dataset folder (resumed if present)")
    p.add_argument("--seed", type=int, default=0, help="collection seed (default: %(default)s)")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--scenario", type=Path, default=None,
                        help="one scenario file: only the seed varies")
    source.add_argument("--suite", type=Path, default=None,
                        help="suite file whose blocks give the conditions to draw from")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default: 1)")
    p.add_argument("--fps", type=float, default=10.0,
                   help="frame rate = camera rate (default: %(default)s)")
    p.add_argument("--duration", type=float, default=0.0,
                   help="simulated seconds per episode at most (default: the scenario's)")
    tail = p.add_mutually_exclusive_group()
    tail.add_argument("--tail", type=float, default=1.0,
                      help="seconds kept after the expert's successful handover (default: 1)")
    tail.add_argument("--full-duration", action="store_true",
                      help="always record the whole duration")
    p.add_argument("--keep-all", action="store_true",
                   help="keep episodes whose expert did not reach Handover too")
    p.add_argument("--max-attempts", type=int, default=0,
                   help="attempts at most (default: max(2 N, N + 10))")
    p.add_argument("--instruction", default="phase",
                   help="phase (true gesture, per phase) or sip (the diagram's SIP output)")
    p.add_argument("--perception", default="",
                   help="override the scenario's perception backend (oracle, learned, mediapipe)")
    p.add_argument("--execution-noise", type=float, default=0.0, metavar="STD",
                   help="DART noise: m per axis on the expert's executed TCP while delivering; "
                        "the dataset records the unperturbed action (default: off)")
    p.add_argument("--late-start", type=float, default=0.0, metavar="S",
                   help="late starts: the expert waits U(0, S) s more after deciding to grasp "
                        "(default: off)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    opts = CollectOptions(episodes=a.episodes, out=a.out, seed=a.seed, scenario=a.scenario,
                          suite=a.suite, workers=a.workers, fps=a.fps, duration=a.duration,
                          tail=-1.0 if a.full_duration else a.tail, keep_all=a.keep_all,
                          max_attempts=a.max_attempts, instruction=a.instruction,
                          perception=a.perception, execution_noise=a.execution_noise,
                          late_start=a.late_start, quiet=a.quiet)
    if not a.full_duration and a.tail < 0:
        p.error(f"--tail must be >= 0 seconds, got {a.tail} (use --full-duration)")
    return opts


def main(argv=None) -> int:
    opts = parse_args(argv)
    try:
        result = collect(opts, progress=not opts.quiet)
    except (CollectError, DatasetFormatError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rate = result.frames / result.wall_s if result.wall_s > 0 else 0.0
    size = dataset_size_mb(opts.out)
    print(f"{result.kept}/{opts.episodes} episodes in {opts.out} ({size:.1f} MB); this run: "
          f"{result.attempts} attempts, {result.rejected} not kept, {result.errors} errors, "
          f"{result.frames} frames in {result.wall_s:.1f} s ({rate:.2f} frames/s)")
    if result.first_error:
        print(f"first error: {result.first_error}", file=sys.stderr)
    if not result.complete:
        print(f"error: stopped after {opts.attempt_limit} attempts with {result.kept} of "
              f"{opts.episodes} episodes kept (raise --max-attempts)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
