"""The evaluate command: suites, trial expansion, parallel sweeps, reruns and resume.

The sweeps run real 2 s episodes (``run_trial`` via the worker entry point), so
this module takes about a minute.
"""

import collections
import importlib.util
import json
import sys

import pytest

from give_drake import evaluate
from give_drake.evaluation.suite import SUITES_DIR, diagonal_cells, load_suite, suite_jobs

SHORT = ["--trials", "2", "--duration", "2", "--no-progress"]
# Wall-clock measurements differ between runs; everything else must not.
VOLATILE = {"wall_time_s", "real_time_factor", "worker_wall_s", "mean_s", "max_s"}


def stable_part(value):
    """The record without its wall-clock timings (policy compute keeps its chunk count)."""
    if isinstance(value, dict):
        return {k: stable_part(v) for k, v in value.items() if k not in VOLATILE}
    if isinstance(value, list):
        return [stable_part(v) for v in value]
    return value


def results(out_dir) -> list[dict]:
    return json.loads((out_dir / "results.json").read_text())["episodes"]


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    assert evaluate.main(SHORT + ["--workers", "2", "--out", str(out)]) == 0
    return out


# --- the sweep -----------------------------------------------------------------

def test_two_workers_write_results_report_and_plots(sweep_dir):
    episodes = results(sweep_dir)
    keys = [r["trial_key"] for r in episodes]
    assert len(keys) == 2 and keys == sorted(keys) and len(set(keys)) == 2
    for record in episodes:
        assert record["sim_time_s"] == pytest.approx(2.0)
        assert record["trial"]["policy"] == "expert" and record["block"] == "handover"
        assert record["worker_wall_s"] >= record["wall_time_s"] > 0
        saved = json.loads((sweep_dir / "episodes" / f"{record['trial_key']}.json").read_text())
        assert saved == record
    text = (sweep_dir / "report.md").read_text()
    for heading in ("Staged success per setting", "Identify per location x object",
                    "Identify per participant", "Timing per component", "Failure flags",
                    "Sweep throughput"):
        assert f"## {heading}" in text
    assert "| expert | Setting 1 |" in text and "/2 (" in text
    assert "| local | 2 | 2 | 0 |" in text
    for png in ("staged_success.png", "identify_by_participant.png"):
        assert (sweep_dir / png).read_bytes()[:4] == b"\x89PNG"


def test_same_command_twice_gives_identical_results(sweep_dir, tmp_path):
    assert evaluate.main(SHORT + ["--workers", "2", "--out", str(tmp_path)]) == 0
    first, second = results(sweep_dir), results(tmp_path)
    assert [stable_part(r) for r in first] == [stable_part(r) for r in second]
    assert all("stages" in r["metrics"] for r in first)


def test_interrupted_sweep_resumes_from_written_episodes(sweep_dir, tmp_path):
    done = results(sweep_dir)[0]
    (tmp_path / "episodes").mkdir()
    marked = dict(done, resume_marker="written before the restart")
    (tmp_path / "episodes" / f"{done['trial_key']}.json").write_text(json.dumps(marked))
    assert evaluate.main(SHORT + ["--workers", "1", "--out", str(tmp_path)]) == 0
    episodes = {r["trial_key"]: r for r in results(tmp_path)}
    assert episodes[done["trial_key"]]["resume_marker"] == "written before the restart"
    other = next(k for k in episodes if k != done["trial_key"])
    assert "resume_marker" not in episodes[other] and episodes[other]["sim_time_s"] > 0
    run = json.loads((tmp_path / "results.json").read_text())["meta"]["runs"][-1]
    assert (run["episodes_resumed"], run["episodes_run"]) == (1, 1)


def test_report_only_summarises_a_partial_sweep_without_running(sweep_dir, tmp_path, capsys):
    done = results(sweep_dir)[0]
    (tmp_path / "episodes").mkdir()
    (tmp_path / "episodes" / f"{done['trial_key']}.json").write_text(json.dumps(done))
    assert evaluate.main(SHORT + ["--report-only", "--out", str(tmp_path)]) == 0
    assert [r["trial_key"] for r in results(tmp_path)] == [done["trial_key"]]
    run = json.loads((tmp_path / "results.json").read_text())["meta"]["runs"][-1]
    assert (run["executor"], run["episodes_run"], run["episodes_missing"]) == ("report-only", 0, 1)
    assert "| expert | Setting 1 |" in (tmp_path / "report.md").read_text()
    assert "1 missing" in capsys.readouterr().out
    assert len(list((tmp_path / "episodes").iterdir())) == 1          # nothing was run


def test_report_only_needs_a_sweep_folder(tmp_path, capsys):
    assert evaluate.main(SHORT + ["--report-only", "--out", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--report-only" in err


def test_resume_with_other_duration_is_refused(sweep_dir, capsys):
    before = (sweep_dir / "results.json").read_text()
    code = evaluate.main(["--trials", "2", "--duration", "3", "--out", str(sweep_dir)])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--duration" in err and "another --out" in err
    assert (sweep_dir / "results.json").read_text() == before


def test_ray_executor_missing_package_is_one_line_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)      # makes `import ray` fail
    code = evaluate.main(SHORT + ["--executor", "ray", "--out", str(tmp_path)])
    assert code == 2
    assert capsys.readouterr().err.strip() == (
        "error: --executor ray needs the optional 'ray' package (pip install 'give-drake[ray]')")


# --- suites and trial expansion -----------------------------------------------

def test_paper_suite_encodes_the_protocol():
    suite = load_suite(SUITES_DIR / "paper.yaml")
    jobs = suite_jobs(suite)
    by_block = collections.Counter(j.block for j in jobs)
    assert by_block == {"staged": 30, "layouts": 45, "participants": 30}
    staged = [j.trial for j in jobs if j.block == "staged"]
    for setting in (1, 2):
        trials = [t for t in staged if t["setting"] == setting]
        assert len(trials) == 15
        assert collections.Counter(t["location"] for t in trials) == {"A": 5, "B": 5, "C": 5}
        assert collections.Counter(t["target"] for t in trials) == {
            "peach": 5, "mango": 5, "carrot": 5}
    layouts = collections.Counter((j.trial["location"], j.trial["target"])
                                  for j in jobs if j.block == "layouts")
    assert len(layouts) == 9 and set(layouts.values()) == {5}
    people = collections.Counter(j.trial["participant"] for j in jobs if j.block == "participants")
    assert people == {"seen": 10, "unseen_1": 10, "unseen_2": 10}
    far = suite_jobs(suite, ["far_hand"])
    assert len(far) == 30 and all(j.trial["far_hand"] for j in far)
    assert not any(j.trial["far_hand"] for j in jobs)


def test_smoke_suite_has_two_trials():
    jobs = suite_jobs(load_suite(SUITES_DIR / "smoke.yaml"))
    assert len(jobs) == 2 and {j.trial["location"] for j in jobs} == {"A", "B"}


def test_trial_seeds_are_deterministic_distinct_and_shared_by_policies(tmp_path):
    suite = load_suite(SUITES_DIR / "paper.yaml")
    suite.policies = ["expert", "other"]
    jobs = suite_jobs(suite)
    again = suite_jobs(load_suite(SUITES_DIR / "paper.yaml"))
    expert = [j.trial["seed"] for j in jobs if j.trial["policy"] == "expert"]
    assert expert == [j.trial["seed"] for j in again]
    assert expert == [j.trial["seed"] for j in jobs if j.trial["policy"] == "other"]
    assert len(set(expert)) == len(expert)
    suite.seed = 1
    assert [j.trial["seed"] for j in suite_jobs(suite)][::2] != expert


def test_diagonal_cells_cover_every_cell_balanced():
    cells = diagonal_cells(["A", "B", "C"], ["peach", "mango", "carrot"])
    assert len(set(cells)) == 9
    for start in (0, 3, 6):
        run = cells[start:start + 3]
        assert {c[0] for c in run} == {"A", "B", "C"}
        assert {c[1] for c in run} == {"peach", "mango", "carrot"}
    assert len(set(diagonal_cells(["A", "B"], ["peach", "mango", "carrot"]))) == 6


def test_scenario_file_becomes_one_block_of_its_own_trial():
    args = evaluate.parse_args(["--scenario", "diagrams/setting2.yaml", "--trials", "3",
                                "--policy", "expert"])
    jobs = suite_jobs(evaluate.build_suite(args))
    assert len(jobs) == 3
    assert {(j.trial["setting"], j.trial["target"], j.trial["location"], j.trial["policy"])
            for j in jobs} == {(2, "mango", "C", "expert")}
    assert len({j.trial["seed"] for j in jobs}) == 3


BAD_SUITES = {
    "unknown field": ("name: x\nblocks:\n  - {name: a, trials: 1, colour: red}\n",
                      "unknown field 'blocks[0].colour'"),
    "wrong type": ("name: x\nblocks:\n  - {name: a, trials: many}\n",
                   "field 'blocks[0].trials' must be an integer"),
    "bad location": ("name: x\nblocks:\n  - {name: a, trials: 1, locations: [A, D]}\n",
                     "field 'blocks[0].locations': unknown location 'D'"),
    "bad participant": ("name: x\nblocks:\n  - {name: a, trials: 1, participants: [bob]}\n",
                        "field 'blocks[0].participants': unknown participant 'bob'"),
    "bad object": ("name: x\nblocks:\n  - {name: a, trials: 1, objects: [kiwi]}\n",
                   "field 'blocks[0].objects': unknown object 'kiwi'"),
    "bad setting": ("name: x\nblocks:\n  - {name: a, trials: 1, settings: [3]}\n",
                    "field 'blocks[0].settings': unknown setting 3"),
    "two counts": ("name: x\nblocks:\n  - {name: a, trials: 1, trials_per_cell: 2}\n",
                   "field 'blocks[0]': set exactly one of 'trials' and 'trials_per_cell'"),
    "bad table": ("name: x\nblocks:\n  - {name: a, trials: 1, tables: [pies]}\n",
                  "field 'blocks[0].tables': unknown table 'pies'"),
    "duplicate name": ("name: x\nblocks:\n  - {name: a, trials: 1}\n  - {name: a, trials: 2}\n",
                       "field 'blocks[1].name': duplicate block name 'a'"),
    "no blocks": ("name: x\nblocks: []\n", "field 'blocks' must list at least one block"),
}


@pytest.mark.parametrize("case", sorted(BAD_SUITES))
def test_bad_suite_exits_2_naming_file_and_field(case, tmp_path, capsys):
    text, message = BAD_SUITES[case]
    path = tmp_path / "bad_suite.yaml"
    path.write_text(text)
    assert evaluate.main(["--scenario", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith(f"error: {path}: ") and message in err
    assert not (tmp_path / "out").exists()


def test_bad_command_line_values_exit_2(tmp_path, capsys):
    for extra in (["--trials", "0"], ["--workers", "0"], ["--blocks", "nope"]):
        args = ["--scenario", str(SUITES_DIR / "smoke.yaml"), "--out", str(tmp_path)] + extra
        assert evaluate.main(args) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_ray_executor_matches_local(sweep_dir, tmp_path):
    from extras import require_extra
    require_extra("ray")              # in the test extra: a failure in CI when missing
    assert evaluate.main(SHORT + ["--workers", "2", "--executor", "ray",
                                  "--out", str(tmp_path)]) == 0
    assert ([stable_part(r) for r in results(tmp_path)]
            == [stable_part(r) for r in results(sweep_dir)])


def test_set_overrides_reach_every_trial_scenario_and_change_the_keys():
    from give_drake.diagram.episode import TrialSpec, trial_scenario
    base = evaluate.build_suite(evaluate.parse_args(["--scenario", str(SUITES_DIR / "paper.yaml")]))
    args = evaluate.parse_args(["--scenario", str(SUITES_DIR / "paper.yaml"), "--policy", "grounded",
                                "--set", "vgp.mode=keypoints", "--set", "vgp.extension_k=4"])
    jobs = suite_jobs(evaluate.build_suite(args))
    assert jobs and all(j.trial["overrides"] == ["vgp.mode=keypoints", "vgp.extension_k=4"] for j in jobs)
    assert {j.key for j in jobs}.isdisjoint({j.key for j in suite_jobs(base)})
    scenario = trial_scenario(TrialSpec(**jobs[0].trial))
    assert (scenario.vgp.mode, scenario.vgp.extension_k) == ("keypoints", 4.0)
    assert scenario.policy.backend == "grounded"


@pytest.mark.parametrize("setting, message", [("vgp.mode=laser", "VgpConfig.mode must be one of"),
                                              ("vgp.colour=red", "unknown field 'vgp.colour'")])
def test_bad_set_exits_2_with_one_line_and_no_folder(setting, message, tmp_path, capsys):
    out = tmp_path / "out"
    assert evaluate.main(["--scenario", str(SUITES_DIR / "smoke.yaml"), "--set", setting,
                          "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not out.exists()
