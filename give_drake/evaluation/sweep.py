"""A sweep: run the missing episodes of a suite, resume what a folder holds, write the report.

As each episode finishes it is written to ``DIR/episodes/<trial_key>.json``; a
restart with the same folder skips those.  At the end ``DIR/results.json`` holds
every record sorted by key, and ``DIR/report.md`` plus PNG plots give the paper's
tables (``give_drake.evaluation.report``).
"""

import dataclasses as dc
import json
import sys
import time
from pathlib import Path

import numpy as np

from give_drake.common.records import new_run_dir, write_json_atomic
from give_drake.evaluation import report
from give_drake.evaluation.executors import run_local, run_ray
from give_drake.evaluation.suite import EvaluateError, Job, Suite, participant_splits

# --- the sweep ----------------------------------------------------------------

def default_out_dir() -> Path:
    return new_run_dir("eval-")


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
              baseline: float | None = None, progress: bool = True,
              run_missing: bool = True) -> dict:
    """Run the missing episodes, then write results.json and the report.
    ``run_missing=False``: run nothing; the results and report hold the episodes
    already in ``out_dir`` (an interrupted or partial sweep) and
    ``run["episodes_missing"]`` counts the others."""
    from tqdm import tqdm

    episodes_dir = out_dir / "episodes"
    episodes_dir.mkdir(parents=True, exist_ok=True)
    done = load_done(episodes_dir, jobs)
    missing = [j for j in jobs if j.key not in done]
    todo = missing if run_missing else []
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
                write_json_atomic(episodes_dir / f"{job.key}.json", record)
                done[job.key] = record
            bar.update(1)
    wall = time.perf_counter() - start
    ran = [done[j.key] for j in todo if j.key in done]
    run_stats = {
        "executor": executor if run_missing else "report-only", "workers": workers,
        "episodes_run": len(ran), "episodes_resumed": len(jobs) - len(missing),
        "episodes_failed": len(errors), "episodes_missing": 0 if run_missing else len(missing),
        "wall_s": wall,
        "episodes_per_hour": 3600.0 * len(ran) / wall if ran and wall > 0 else None,
        "serial_episodes_per_hour_estimate": (
            3600.0 / float(np.mean([r["worker_wall_s"] for r in ran])) if ran else None),
        "baseline_episodes_per_hour_per_worker": baseline,
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    records = [done.get(j.key) or _error_record(j, errors.get(j.key, "not run")) for j in jobs
               if run_missing or j.key in done]
    records.sort(key=lambda r: r["trial_key"])
    meta = _results_meta(suite, out_dir, run_stats)
    write_json_atomic(out_dir / "results.json", {"meta": meta, "episodes": records})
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
    overrides = f" ({', '.join(suite.overrides)})" if suite.overrides else ""
    return {"suite": dc.asdict(suite), "title": f"GIVE evaluation: {suite.name}{overrides}",
            "table_blocks": {b.name: list(b.tables) for b in suite.blocks},
            "participant_splits": participant_splits(suite), "runs": previous + [run_stats]}
