"""Run the paper's evaluation protocol as a parallel sweep of episodes.

    python -m give_drake.evaluate [--scenario FILE] [--policy NAME] [--trials N] [--seed S]
                                  [--out DIR] [--workers K] [--executor local|ray]
                                  [--ray-address ADDR] [--duration D] [--blocks A,B]
                                  [--baseline DIR] [--no-cameras] [--preset give]
                                  [--set section.field=value ...]

``--scenario`` is a scenario file (N trials of it, seeds varying) or a suite file
(``give_drake.evaluation.suite``).  Episodes run in K spawned processes
(``--executor local``) or as Ray tasks (``--executor ray``); a rerun with the same
``--out`` resumes (``give_drake.evaluation.sweep``).  A bad suite exits 2 with one
line naming the file and the field.  ``--preset give`` evaluates the shipped
learned policy (``give_drake/scenario/presets.py``).
"""

import argparse
import math
import sys
from pathlib import Path

from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.evaluation import report
from give_drake.evaluation.suite import (EvaluateError, Suite, check_overrides, check_policies,
                                         is_suite_file, load_suite, scenario_as_suite, suite_jobs)
from give_drake.evaluation.sweep import baseline_rate, default_out_dir, run_sweep
from give_drake.scenario.presets import PRESETS, preset_help

# --- command line -------------------------------------------------------------

def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m give_drake.evaluate",
        description="Run episodes of a scenario or a suite in parallel and write the paper's tables.")
    parser.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO,
                        help="scenario or suite YAML file (default: %(default)s)")
    parser.add_argument("--policy", default=None,
                        help="policy backend name (default: the suite's policies, or expert)")
    parser.add_argument("--trials", type=int, default=None,
                        help="trials (a scenario: in all; a suite: per group of every block)")
    parser.add_argument("--seed", type=int, default=None,
                        help="sweep seed (default: the suite's seed or the scenario's random_seed)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: runs/eval-<timestamp>); reuse it to resume")
    parser.add_argument("--workers", type=int, default=1, help="parallel episodes")
    parser.add_argument("--executor", choices=("local", "ray"), default="local")
    parser.add_argument("--ray-address", default=None, help="Ray cluster address (with --executor ray)")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds per episode (default: the suite's or scenario's)")
    parser.add_argument("--blocks", default=None,
                        help="comma-separated suite blocks to run (default: all not optional)")
    parser.add_argument("--baseline", type=Path, default=None,
                        help="an earlier evaluate folder whose throughput is the scaling reference")
    parser.add_argument("--set", dest="settings", action="append", default=[],
                        metavar="SECTION.FIELD=VALUE",
                        help="override a scenario field in every trial, e.g. --set vgp.mode=none "
                             "(repeatable; checked like the YAML; the trial's own target, location, "
                             "participant and policy still win)")
    parser.add_argument("--preset", choices=sorted(PRESETS), default=None,
                        help=f"a named policy with the settings it needs ({preset_help()}); "
                             "--policy and --set still win")
    parser.add_argument("--report-only", action="store_true",
                        help="run nothing: write results.json and the report from the episodes "
                             "already in --out (a partial or interrupted sweep)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.add_argument("--no-cameras", action="store_true",
                        help="render nothing (no perception or prompting): for the privileged "
                             "expert, whose actions do not depend on the images; several times faster")
    return parser.parse_args(argv)


def build_suite(args: argparse.Namespace) -> Suite:
    if args.trials is not None and args.trials <= 0:
        raise EvaluateError(f"--trials must be positive, got {args.trials}")
    if args.workers <= 0:
        raise EvaluateError(f"--workers must be positive, got {args.workers}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise EvaluateError(f"--duration must be a positive finite number, got {args.duration}")
    if is_suite_file(args.scenario):
        suite = load_suite(args.scenario)
        if args.trials is not None:
            for block in suite.blocks:
                block.trials, block.trials_per_cell = args.trials, 0
    else:
        suite = scenario_as_suite(args.scenario, args.trials or 1)
    if args.preset:
        suite.policies = [PRESETS[args.preset].policy]
        suite.overrides = [*suite.overrides, *PRESETS[args.preset].settings]
    if args.policy:
        suite.policies = [args.policy]
        check_policies(suite.policies)
    if args.seed is not None:
        suite.seed = args.seed
    if args.duration is not None:
        suite.duration = args.duration
    suite.overrides = [*suite.overrides, *args.settings]
    check_overrides(suite)
    return suite


def main(argv=None) -> int:
    args = parse_args(argv)
    out_dir = args.out or default_out_dir()
    try:
        suite = build_suite(args)
        jobs = suite_jobs(suite, args.blocks.split(",") if args.blocks else None)
        for job in jobs:
            job.trial["cameras"] = not args.no_cameras
        baseline = baseline_rate(args.baseline)
        if args.report_only and not (out_dir / "episodes").is_dir():
            raise EvaluateError(f"--report-only: {out_dir} has no episodes/ folder")
        outcome = run_sweep(suite, jobs, out_dir, args.workers, args.executor, args.ray_address,
                            baseline, progress=not args.no_progress, run_missing=not args.report_only)
    except EvaluateError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished episodes are in {out_dir / 'episodes'}; "
              "run the same command again to resume", file=sys.stderr)
        return 130
    records, run = outcome["records"], outcome["run"]
    handover = report.stage_rates(records)["handover"]
    print(f"{len(records)} episodes ({run['episodes_resumed']} resumed, {run['episodes_run']} run, "
          f"{run['episodes_failed']} failed, {run['episodes_missing']} missing); "
          f"Handover {handover.cell()}")
    print(f"results written to {out_dir}")
    return 1 if outcome["errors"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
