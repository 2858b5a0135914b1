"""``profile`` section: where a default episode's time goes, by system.

Runs ``python -m give_drake.simulate`` (the default scenario, its run folder in
a temporary directory) under py-spy (``--native --idle``: C++ frames of Drake
and the renderer, and the main thread's waits for the renderer's threads),
once with both cameras and once with them off, and groups the samples with
``give_drake.bench.profile_groups``.  py-spy comes with the ``bench`` extra.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from give_drake.bench.profile_groups import ProfileSummary, markdown_table, summarize_file
from give_drake.common.paths import REPO_ROOT

# py-spy's native unwinding costs ~10 ms of CPU per sample here (at 50 Hz it
# used 4x the episode's own CPU); 10 Hz keeps it near 10% and a 30 s episode
# still gives thousands of samples.
SAMPLES_PER_S = 10
CAMERAS_OFF = ("head_camera.enabled=false", "wrist_camera.enabled=false")


def py_spy() -> str:
    """The py-spy executable beside this interpreter, or on PATH."""
    beside = Path(sys.executable).with_name("py-spy")
    found = str(beside) if beside.exists() else shutil.which("py-spy")
    if not found:
        raise RuntimeError("profile: py-spy is not installed (pip install -e '.[bench]')")
    return found


def profile_episode(settings=(), duration: float | None = None, out_dir: Path | None = None,
                    rate: int = SAMPLES_PER_S) -> tuple[ProfileSummary, float]:
    """(summary, wall seconds) of one profiled ``simulate`` run with ``--set`` ``settings``."""
    with tempfile.TemporaryDirectory(prefix="give-profile-") as tmp:
        tmp = Path(tmp)
        raw = (out_dir or tmp) / f"profile-{'-'.join(s.split('.')[0] for s in settings) or 'default'}.txt"
        command = [py_spy(), "record", "--native", "--idle", "-r", str(rate), "-f", "raw",
                   "-o", str(raw), "--", sys.executable, "-m", "give_drake.simulate",
                   "--out", str(tmp / "run"), "--no-progress"]
        command += [a for s in settings for a in ("--set", s)]
        if duration:
            command += ["--duration", str(duration)]
        start = time.perf_counter()
        subprocess.run(command, cwd=REPO_ROOT, check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - start
        return summarize_file(raw, rate), wall


def _section(summary: ProfileSummary, wall: float, top: int = 12) -> dict:
    total = max(1, sum(summary.phases.values()))
    return {
        "wall_s": wall,
        "phase_share": {p: n / total for p, n in summary.phases.items()},
        "simulation_seconds_sampled": summary.seconds(summary.simulation_samples),
        "group_share": summary.shares(),
        "physics_part_share": {p: n / max(1, summary.simulation_samples)
                               for p, n in summary.physics_parts.items()},
        "state_copy_share": summary.state_copies / max(1, summary.simulation_samples),
        "top_self": {name: n / max(1, summary.simulation_samples)
                     for name, n in summary.top_functions[:top]},
    }


def run_all(duration: float | None = None, out_dir: Path | None = None) -> dict:
    """Both profiles (cameras on, cameras off); prints the table of group shares."""
    on, wall_on = profile_episode((), duration, out_dir)
    off, wall_off = profile_episode(CAMERAS_OFF, duration, out_dir)
    print(markdown_table({"cameras on": on, "cameras off": off}), flush=True)
    return {"cameras_on": _section(on, wall_on), "cameras_off": _section(off, wall_off)}
