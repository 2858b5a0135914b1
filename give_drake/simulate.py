"""Run one simulated GIVE handover episode.

    python -m give_drake.simulate [--scenario diagrams/handover.yaml] [--out DIR]
                                  [--seed N] [--duration S] [--meshcat]
                                  [--preset give] [--set section.field=value ...]
                                  [--no-progress]

Writes into DIR (default: a new ``runs/<timestamp>`` folder):

  episode.json   scenario echo, seed, sim time, wall time, real-time factor,
                 the human's phase timeline, the metrics, the ``give`` record
                 (perception, VGP, SIP, scores) and the arm's joint trajectory
  hand.npz       the detected hand keypoints of every perception tick
  replay.html    Drake Meshcat's self-contained recording (opens offline)
  head.mp4       the head camera's video at the camera rate
  give.mp4       the GIVE-augmented head image with the instruction under it
  head_*.png, give_*.png, give_strip.jpg   keyframes (first frame, then every 5 s)

``--preset give`` runs the shipped learned policy (``give_drake/scenario/presets.py``).
A bad scenario file or ``--set`` exits with code 2 and a one-line message naming
the file and the field.  ``--meshcat`` serves the live view and prints its URL.
Ctrl-C stops the episode, writes what was recorded so far (``"interrupted":
true``) and exits with 130.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.common.records import new_run_dir
from give_drake.scenario import ScenarioError, load_scenario
from give_drake.scenario.presets import PRESETS, preset_help, preset_settings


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
    parser.add_argument("--set", dest="settings", action="append", default=[],
                        metavar="SECTION.FIELD=VALUE",
                        help="override any scenario field, e.g. --set vgp.mode=depth_adaptive "
                             "(repeatable; checked like the YAML)")
    parser.add_argument("--preset", choices=sorted(PRESETS), default=None,
                        help=f"a named policy with the settings it needs ({preset_help()}); "
                             "--set values still win")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        overrides = {}
        if args.seed is not None:
            overrides["random_seed"] = args.seed
        if args.duration is not None:
            overrides["duration"] = args.duration
        settings = [*(preset_settings(args.preset) if args.preset else []), *args.settings]
        scenario = load_scenario(args.scenario, overrides, settings)
        out_dir = args.out or new_run_dir()
        from give_drake.diagram.episode import run_episode
        from give_drake.diagram.episode_summary import summary_lines

        record = run_episode(scenario, out_dir, args.meshcat, progress=not args.no_progress,
                             catch_interrupt=True)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("\n".join(summary_lines(record, out_dir)), flush=True)
    return 130 if record["interrupted"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
