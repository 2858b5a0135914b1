"""Run the paper's evaluation protocol as a parallel sweep of episodes.

    python -m give_drake.evaluate [--scenario FILE] [--policy NAME] [--trials N] [--seed S]
                                  [--out DIR] [--workers K] [--executor local|ray]
                                  [--ray-address ADDR] [--duration D] [--blocks A,B]
                                  [--baseline DIR] [--no-cameras]

``--scenario`` is either a scenario file (``diagrams/*.yaml``: N trials of that
scenario, seeds varying) or a suite file (``diagrams/suites/*.yaml``, recognised
by its top-level ``blocks``) listing settings, locations, objects, participants,
trial counts and policies.  Every trial gets a seed derived from ``--seed``, its
block's name and its index in the block, so a rerun reproduces it; every policy
runs the same trials (paired comparison).

Episodes run in ``K`` spawned processes (``--executor local``, each builds its
own diagram) or as Ray tasks (``--executor ray``, needs the optional ``ray``
package; ``ray.init()`` on this machine or ``--ray-address`` for a cluster).
As each finishes it is written to ``DIR/episodes/<trial_key>.json``; a restart
with the same ``--out`` skips those.  At the end ``DIR/results.json`` holds
every record sorted by key, and ``DIR/report.md`` plus PNG plots give the
paper's tables (``give_drake.report``).  A bad suite exits 2 with one line
naming the file and the field.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the suite
# dataclasses' field types at run time.
import argparse
import dataclasses as dc
import itertools
import json
import os
import sys
import time
import zlib
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from give_drake import report
from give_drake.episode import SETTING_FILES, TrialSpec, run_trial, trial_scenario
from give_drake.paths import DEFAULT_SCENARIO, DIAGRAMS_DIR, REPO_ROOT
from give_drake.scenario import FRUITS, ScenarioError, check_scenario_data, load_scenario
from give_drake.simulate import jsonable

SUITES_DIR = DIAGRAMS_DIR / "suites"


class EvaluateError(ValueError):
    """Bad command line, suite or output folder; the message is one line."""


# --- suite files --------------------------------------------------------------

@dc.dataclass
class SuiteBlock:
    """A set of trials: the cross product of its lists, ``trials`` times per group.

    A group is one (setting, participant) pair; its trials cycle through the
    location x object cells in diagonal order (A-peach, B-mango, C-carrot,
    A-mango, ...) so that any run of len(locations) trials covers every location
    and object once.  ``trials_per_cell`` instead runs every cell that often.
    """

    name: str = ""
    settings: list[int] = dc.field(default_factory=lambda: [1])
    locations: list[str] = dc.field(default_factory=lambda: ["A", "B", "C"])
    objects: list[str] = dc.field(default_factory=lambda: list(FRUITS))
    participants: list[str] = dc.field(default_factory=lambda: ["seen"])
    trials: int = 0                     # per (setting, participant) group
    trials_per_cell: int = 0            # alternative: per (setting, participant, location, object)
    far_hand: bool = False
    optional: bool = False              # run only when named in --blocks
    tables: list[str] = dc.field(default_factory=lambda: list(report.TABLES))
    scenario_file: str = ""             # replaces the setting's file (one setting only)


@dc.dataclass
class Suite:
    name: str = "suite"
    policies: list[str] = dc.field(default_factory=lambda: ["expert"])
    seed: int = 0
    duration: float = 0.0               # simulated seconds per episode; 0 = the scenario's
    blocks: list[SuiteBlock] = dc.field(default_factory=list)


def is_suite_file(path: Path) -> bool:
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError):
        return False
    return isinstance(data, dict) and "blocks" in data


def load_suite(path) -> Suite:
    """Load and check a suite file; errors are EvaluateError naming file and field."""
    path = Path(path)
    try:
        text = path.read_text()
        data = yaml.safe_load(text)
        check_scenario_data(data, Suite)
        suite = yaml_load_typed(schema=Suite, data=text)
        for block in suite.blocks:
            if block.scenario_file and not Path(block.scenario_file).is_absolute():
                block.scenario_file = str((path.parent / block.scenario_file).resolve())
        check_suite(suite)
    except OSError as e:
        raise EvaluateError(f"{path}: cannot read suite file ({e.strerror})") from None
    except yaml.YAMLError as e:
        raise EvaluateError(f"{path}: not valid YAML ({str(e).splitlines()[0]})") from None
    except (ScenarioError, EvaluateError) as e:
        raise EvaluateError(f"{path}: {e}") from None
    except (RuntimeError, ValueError) as e:
        raise EvaluateError(f"{path}: {str(e).splitlines()[0]}") from None
    return suite


def _setting_scenario(block: SuiteBlock, setting: int):
    if block.scenario_file:
        return load_scenario(block.scenario_file)
    return load_scenario(DIAGRAMS_DIR / SETTING_FILES[setting])


def check_suite(suite: Suite) -> None:
    """Cross-field checks: names exist, counts are positive, block names unique."""
    from give_drake.human_model import load_participants

    if not suite.policies:
        raise EvaluateError("field 'policies' must list at least one policy")
    if suite.duration < 0:
        raise EvaluateError(f"field 'duration' must be >= 0, got {suite.duration}")
    if not suite.blocks:
        raise EvaluateError("field 'blocks' must list at least one block")
    names = [b.name for b in suite.blocks]
    for i, block in enumerate(suite.blocks):
        where = f"blocks[{i}]"
        if not block.name:
            raise EvaluateError(f"field '{where}.name' must be set")
        if block.name in names[:i]:
            raise EvaluateError(f"field '{where}.name': duplicate block name '{block.name}'")
        if (block.trials > 0) == (block.trials_per_cell > 0):
            raise EvaluateError(f"field '{where}': set exactly one of 'trials' and "
                                f"'trials_per_cell' to a positive count")
        if block.trials < 0 or block.trials_per_cell < 0:
            raise EvaluateError(f"field '{where}': trial counts must not be negative")
        for field in ("settings", "locations", "objects", "participants"):
            if not getattr(block, field):
                raise EvaluateError(f"field '{where}.{field}' must not be empty")
        for t in block.tables:
            if t not in report.TABLES:
                raise EvaluateError(f"field '{where}.tables': unknown table '{t}' "
                                    f"(known: {', '.join(report.TABLES)})")
        for obj in block.objects:
            if obj not in FRUITS:
                raise EvaluateError(f"field '{where}.objects': unknown object '{obj}' "
                                    f"(known: {', '.join(FRUITS)})")
        if block.scenario_file and len(block.settings) != 1:
            raise EvaluateError(f"field '{where}.scenario_file' needs exactly one setting")
        for setting in block.settings:
            if not block.scenario_file and setting not in SETTING_FILES:
                raise EvaluateError(f"field '{where}.settings': unknown setting {setting} "
                                    f"(known: {', '.join(map(str, SETTING_FILES))})")
            scenario = _setting_scenario(block, setting)
            for loc in block.locations:
                if loc not in scenario.locations:
                    raise EvaluateError(f"field '{where}.locations': unknown location '{loc}' "
                                        f"(known: {', '.join(scenario.locations)})")
            known = load_participants(DIAGRAMS_DIR / scenario.human.participants_file)
            for person in block.participants:
                if person not in known:
                    raise EvaluateError(f"field '{where}.participants': unknown participant "
                                        f"'{person}' (known: {', '.join(known)})")


def scenario_as_suite(path: Path, trials: int) -> Suite:
    """A one-block suite: ``trials`` runs of the scenario file, only the seed varying."""
    try:
        scenario = load_scenario(path)
    except ScenarioError as e:
        raise EvaluateError(str(e)) from None
    placement = scenario.target_placement()
    if not placement.location:
        raise EvaluateError(f"{path}: field 'objects': the target '{scenario.target}' must sit "
                            "at a named location for trials (its xy is given instead)")
    block = SuiteBlock(name=Path(path).stem, settings=[scenario.setting],
                       locations=[placement.location], objects=[scenario.target],
                       participants=[scenario.human.participant], trials=trials,
                       far_hand=scenario.human.far_hand, scenario_file=str(Path(path).resolve()))
    return Suite(name=Path(path).stem, seed=scenario.random_seed, blocks=[block])


# --- trials -------------------------------------------------------------------

def trial_seed(base_seed: int, block: str, index: int) -> int:
    """Deterministic per-trial seed from the sweep seed, the block and the trial index."""
    entropy = [base_seed & 0xFFFFFFFF, zlib.crc32(block.encode()), index]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0] & 0x7FFFFFFF)


def diagonal_cells(locations: list[str], objects: list[str]) -> list[tuple[str, str]]:
    """Location x object cells ordered by diagonal, so short runs are balanced."""
    cells = itertools.product(range(len(locations)), range(len(objects)))
    ordered = sorted(cells, key=lambda c: ((c[1] - c[0]) % len(objects), c[0]))
    return [(locations[i], objects[j]) for i, j in ordered]


@dc.dataclass
class Job:
    """One episode to run: the trial, its block, and the simulated duration."""

    trial: dict
    block: str
    duration: float = 0.0               # 0 = the scenario's

    @property
    def key(self) -> str:
        return TrialSpec(**self.trial).key()


def block_jobs(block: SuiteBlock, suite: Suite, policies: list[str]) -> list[Job]:
    cells = diagonal_cells(block.locations, block.objects)
    per_group = block.trials or block.trials_per_cell * len(cells)
    jobs, index = [], 0
    for setting, person in itertools.product(block.settings, block.participants):
        for t in range(per_group):
            location, target = cells[t % len(cells)]
            seed = trial_seed(suite.seed, block.name, index)
            index += 1
            for policy in policies:
                spec = TrialSpec(setting=setting, target=target, location=location,
                                 participant=person, policy=policy, seed=seed,
                                 far_hand=block.far_hand, scenario_file=block.scenario_file)
                jobs.append(Job(dc.asdict(spec), block.name, suite.duration))
    return jobs


def suite_jobs(suite: Suite, selected: list[str] | None = None) -> list[Job]:
    """Every episode of the suite's chosen blocks (default: all but optional ones)."""
    known = [b.name for b in suite.blocks]
    for name in selected or []:
        if name not in known:
            raise EvaluateError(f"--blocks: unknown block '{name}' (known: {', '.join(known)})")
    blocks = [b for b in suite.blocks
              if (b.name in selected if selected else not b.optional)]
    jobs = [job for b in blocks for job in block_jobs(b, suite, suite.policies)]
    keys = [j.key for j in jobs]
    if len(set(keys)) != len(keys):
        duplicate = next(k for k in keys if keys.count(k) > 1)
        raise EvaluateError(f"suite '{suite.name}' produces trial '{duplicate}' twice")
    return jobs


# --- running one episode (in a worker) -------------------------------------------

def run_job(job: dict) -> dict:
    """Worker entry point: simulate one trial and return its episode record."""
    spec = TrialSpec(**job["trial"])
    start = time.perf_counter()
    record = run_trial(spec, duration=job["duration"] or None)
    record["block"] = job["block"]
    record["eval_duration"] = job["duration"]
    record["worker_wall_s"] = time.perf_counter() - start
    return json.loads(json.dumps(record, default=jsonable))


def _share_cores_between_workers(workers: int) -> None:
    """Give each of K workers cores/K BLAS/torch threads, not all cores each.

    Set in this process before the workers are spawned, so they inherit it
    before their numpy / torch load; a value the user exported wins.
    """
    threads = str(max(1, (os.cpu_count() or 1) // workers))
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, threads)


# --- executors: each yields (job, record or None, error text or None) ---------------

def run_in_process(jobs: list[Job]):
    for job in jobs:
        try:
            yield job, run_job(dc.asdict(job)), None
        except Exception as e:  # noqa: BLE001 -- one failed episode must not end the sweep
            yield job, None, f"{type(e).__name__}: {e}"


def run_local(jobs: list[Job], workers: int):
    if workers == 1:
        yield from run_in_process(jobs)
        return
    _share_cores_between_workers(workers)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
    finished = False
    try:
        pending = {pool.submit(run_job, dc.asdict(job)): job for job in jobs}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                job = pending.pop(future)
                error = future.exception()
                yield (job, None, f"{type(error).__name__}: {error}") if error else (
                    job, future.result(), None)
        finished = True
    finally:
        # Interrupted: drop queued episodes and don't wait for the running ones.
        pool.shutdown(wait=finished, cancel_futures=True)


def run_ray(jobs: list[Job], workers: int, address: str | None):
    try:
        import ray
    except ImportError:
        raise EvaluateError("--executor ray needs the optional 'ray' package "
                            "(pip install 'give-drake[ray]')") from None
    # Workers import give_drake from this checkout (on a cluster, nodes need the
    # project at the same path or installed).
    threads = str(max(1, (os.cpu_count() or 1) // workers))
    env = {"env_vars": {"PYTHONPATH": str(REPO_ROOT), "OMP_NUM_THREADS": threads}}
    if address:
        ray.init(address=address, runtime_env=env, log_to_driver=False)
    else:
        ray.init(num_cpus=workers, runtime_env=env, include_dashboard=False,
                 log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_job)
        pending = {remote.remote(dc.asdict(job)): job for job in jobs}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                job = pending.pop(ref)
                try:
                    yield job, ray.get(ref), None
                except Exception as e:  # noqa: BLE001 -- a task's error, reported per episode
                    yield job, None, f"{type(e).__name__}: {str(e).splitlines()[0]}"
    finally:
        ray.shutdown()


# --- the sweep ----------------------------------------------------------------

def default_out_dir() -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = REPO_ROOT / "runs" / f"eval-{stamp}"
    suffix = 1
    while out.exists():
        out = REPO_ROOT / "runs" / f"eval-{stamp}-{suffix}"
        suffix += 1
    return out


def load_done(episodes_dir: Path, jobs: list[Job]) -> dict[str, dict]:
    """Records already written for these jobs; refuses ones from a different sweep."""
    done = {}
    for job in jobs:
        path = episodes_dir / f"{job.key}.json"
        if not path.exists():
            continue
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue                     # a torn write: run it again
        if record.get("eval_duration", job.duration) != job.duration:
            raise EvaluateError(f"{path}: episode was run with --duration "
                                f"{record.get('eval_duration')}, this sweep uses {job.duration}; "
                                "choose another --out")
        done[job.key] = record
    return done


def write_json(path: Path, data) -> None:
    """Write atomically, so an interrupted sweep never leaves half a file behind."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=jsonable))
    tmp.replace(path)


def participant_splits() -> dict[str, str]:
    from give_drake.human_model import load_participants

    return {name: p.split for name, p in load_participants(DIAGRAMS_DIR / "participants.yaml").items()}


def baseline_rate(baseline_dir: Path | None) -> float | None:
    """Episodes/hour per worker of the first run recorded in a baseline sweep folder."""
    if baseline_dir is None:
        return None
    try:
        runs = json.loads((baseline_dir / "results.json").read_text())["meta"]["runs"]
        run = next(r for r in runs if r.get("episodes_per_hour"))
    except (OSError, ValueError, KeyError, StopIteration):
        raise EvaluateError(f"--baseline {baseline_dir}: no results.json with a timed run") from None
    return run["episodes_per_hour"] / run["workers"]


def run_sweep(suite: Suite, jobs: list[Job], out_dir: Path, workers: int = 1,
              executor: str = "local", ray_address: str | None = None,
              baseline: float | None = None, progress: bool = True) -> dict:
    """Run the missing episodes, then write results.json and the report."""
    from tqdm import tqdm

    episodes_dir = out_dir / "episodes"
    episodes_dir.mkdir(parents=True, exist_ok=True)
    done = load_done(episodes_dir, jobs)
    todo = [j for j in jobs if j.key not in done]
    errors: dict[str, str] = {}
    start = time.perf_counter()
    results = (run_ray(todo, workers, ray_address) if executor == "ray" and todo
               else run_local(todo, workers))
    with tqdm(total=len(jobs), initial=len(done), desc="episodes", unit="ep",
              disable=not progress) as bar:
        for job, record, error in results:
            if error:
                errors[job.key] = error
                tqdm.write(f"episode {job.key} failed: {error}", file=sys.stderr)
            else:
                write_json(episodes_dir / f"{job.key}.json", record)
                done[job.key] = record
            bar.update(1)
    wall = time.perf_counter() - start
    ran = [done[j.key] for j in todo if j.key in done]
    run_stats = {
        "executor": executor, "workers": workers, "episodes_run": len(ran),
        "episodes_resumed": len(jobs) - len(todo), "episodes_failed": len(errors),
        "wall_s": wall,
        "episodes_per_hour": 3600.0 * len(ran) / wall if ran and wall > 0 else None,
        "serial_episodes_per_hour_estimate": (
            3600.0 / float(np.mean([r["worker_wall_s"] for r in ran])) if ran else None),
        "baseline_episodes_per_hour_per_worker": baseline,
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    records = [done.get(j.key) or _error_record(j, errors.get(j.key, "not run")) for j in jobs]
    records.sort(key=lambda r: r["trial_key"])
    meta = _results_meta(suite, out_dir, run_stats)
    write_json(out_dir / "results.json", {"meta": meta, "episodes": records})
    report.write_report(out_dir, records, meta["runs"], meta["table_blocks"],
                        meta["participant_splits"], meta["title"])
    return {"records": records, "run": run_stats, "errors": errors}


def _error_record(job: Job, error: str) -> dict:
    return {"trial": job.trial, "trial_key": job.key, "block": job.block,
            "eval_duration": job.duration, "error": error}


def _results_meta(suite: Suite, out_dir: Path, run_stats: dict) -> dict:
    """Sweep description; keeps the throughput of earlier invocations on this folder."""
    previous = []
    try:
        previous = json.loads((out_dir / "results.json").read_text())["meta"]["runs"]
    except (OSError, ValueError, KeyError):
        pass
    return {"suite": dc.asdict(suite), "title": f"GIVE evaluation: {suite.name}",
            "table_blocks": {b.name: list(b.tables) for b in suite.blocks},
            "participant_splits": participant_splits(), "runs": previous + [run_stats]}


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
    if args.duration is not None and args.duration <= 0:
        raise EvaluateError(f"--duration must be positive, got {args.duration}")
    if is_suite_file(args.scenario):
        suite = load_suite(args.scenario)
        if args.trials is not None:
            for block in suite.blocks:
                block.trials, block.trials_per_cell = args.trials, 0
    else:
        suite = scenario_as_suite(args.scenario, args.trials or 1)
    if args.policy:
        suite.policies = [args.policy]
    if args.seed is not None:
        suite.seed = args.seed
    if args.duration is not None:
        suite.duration = args.duration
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
        outcome = run_sweep(suite, jobs, out_dir, args.workers, args.executor, args.ray_address,
                            baseline, progress=not args.no_progress)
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
          f"{run['episodes_failed']} failed); Handover {handover.cell()}")
    print(f"results written to {out_dir}")
    return 1 if outcome["errors"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
