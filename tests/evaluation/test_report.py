"""Report tables and plots on synthetic episode records (no simulation)."""

import json
import math

import pytest

from give_drake import report as report_cli
from give_drake.evaluation import report
from give_drake.evaluation.report import Rate, wilson_interval


def make_record(policy="expert", setting=1, location="A", target="peach", participant="seen",
                stages=(True, True, True, True), flags=None, timings=None, far_hand=False):
    # The shape of EpisodeMonitor.results.
    metrics = {"stages": dict(zip(report.STAGES, stages)), "flags": flags or {},
               "failure": None if all(stages) else next(
                   (k for k, v in (flags or {}).items() if v), "timeout"),
               "timings": timings or {}}
    trial = {"setting": setting, "target": target, "location": location,
             "participant": participant, "policy": policy, "seed": 0, "far_hand": far_hand}
    return {"trial": trial, "trial_key": f"{policy}-{setting}-{location}-{target}-{participant}",
            "metrics": metrics, "wall_time_s": 10.0, "real_time_factor": 2.0,
            "worker_wall_s": 12.0}


# --- Wilson intervals ------------------------------------------------------------

def test_wilson_interval_known_values():
    # Closed forms: 0/n -> [0, z^2/(n+z^2)], n/n -> [n/(n+z^2), 1].
    z2 = report.Z_95 ** 2
    assert wilson_interval(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))
    assert wilson_interval(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + z2), 1.0))
    # Published values (e.g. statsmodels proportion_confint(method="wilson")).
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(24, 30) == pytest.approx((0.6269, 0.9049), abs=1e-4)


def test_wilson_interval_agrees_with_scipy():
    from scipy.stats import binomtest

    for k, n in [(1, 15), (6, 15), (13, 15), (3, 10), (0, 30), (29, 30)]:
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_wilson_interval_contains_estimate_and_narrows_with_n():
    for k, n in [(0, 1), (1, 3), (7, 9), (50, 100)]:
        lo, hi = wilson_interval(k, n)
        assert 0.0 <= lo <= k / n <= hi <= 1.0
    assert (wilson_interval(80, 100)[1] - wilson_interval(80, 100)[0]
            < wilson_interval(8, 10)[1] - wilson_interval(8, 10)[0])


@pytest.mark.parametrize("k, n", [(1, 0), (-1, 5), (6, 5)])
def test_wilson_interval_rejects_bad_counts(k, n):
    with pytest.raises(ValueError, match="wilson_interval"):
        wilson_interval(k, n)


def test_rate_cell_format():
    assert Rate(24, 30).cell() == "24/30 (80.0% [62.7, 90.5])"
    assert Rate(0, 0).cell() == "-"


# --- stage logic ---------------------------------------------------------------

def test_staged_outcomes_are_cumulative():
    record = make_record(stages=(False, True, True, True))
    assert report.staged_outcomes(record) == dict.fromkeys(report.STAGES, False)
    record = make_record(stages=(True, True, False, True))
    assert report.staged_outcomes(record) == {"identify": True, "grasp": True,
                                              "react": False, "handover": False}


def test_metrics_may_be_flat_or_merged_into_the_record():
    flat = {"trial": {"policy": "p"}, "metrics": {"identify": True, "grasp": True,
                                                  "react": False, "handover": False}}
    merged = {"trial": {"policy": "p"}, "stages": {"identify": True, "grasp": False},
              "flags": {"grasp_miss": True}, "failure": "grasp_miss"}
    assert [report.staged_outcomes(flat)[s] for s in report.STAGES] == [True, True, False, False]
    assert [report.staged_outcomes(merged)[s] for s in report.STAGES] == [True] + [False] * 3
    assert report.failure_flags(merged) == {"grasp_miss": True}
    assert report.first_failure(merged) == "grasp_miss"


def test_missing_metrics_count_as_failures_and_are_flagged():
    no_metrics = {"trial": {"policy": "expert", "setting": 1}, "trial_key": "x"}
    errored = {"trial": {"policy": "expert"}, "trial_key": "y", "error": "RuntimeError: boom"}
    partial = make_record()
    del partial["metrics"]["stages"]["react"]
    assert not any(report.staged_outcomes(no_metrics).values())
    assert report.staged_outcomes(partial)["grasp"] and not report.staged_outcomes(partial)["react"]
    assert report.failure_flags(no_metrics) == {report.NO_METRICS: True}
    assert report.failure_flags(errored) == {report.EVALUATION_ERROR: True}
    text = report.report_markdown([no_metrics, errored, partial])
    assert "2 episode(s) have no metrics" in text


# --- tables --------------------------------------------------------------------

def paper_like_records():
    """GIVE's Table 1 numbers: setting 1 12/11/11/11 of 15, setting 2 14/13/13/13 of 15."""
    records = []
    for setting, (identified, grasped) in {1: (12, 11), 2: (14, 13)}.items():
        for i in range(15):
            ok_id, ok_grasp = i < identified, i < grasped
            records.append(make_record(policy="give", setting=setting,
                                       stages=(ok_id, ok_grasp, ok_grasp, ok_grasp)))
    return records


def test_staged_success_table_matches_paper_layout():
    table = report.staged_success_table(paper_like_records())
    lines = table.splitlines()
    assert lines[0] == "| Method | Setting | Identify SR | Grasp SR | React SR | Handover SR |"
    assert lines[2].startswith("| give | Setting 1 | 12/15 (80.0%")
    assert lines[3].startswith("|  | Setting 2 | 14/15 (93.3%")
    assert "26/30 (86.7%" in lines[4] and "24/30 (80.0% [62.7, 90.5])" in lines[4]
    assert "**Overall**" in lines[4]


def test_staged_success_table_separates_methods_and_far_hand():
    records = paper_like_records() + [make_record(policy="pi05", stages=(True, False, False, False))
                                      for _ in range(3)]
    records.append(make_record(policy="pi05", far_hand=True, stages=(False,) * 4))
    table = report.staged_success_table(records)
    assert "| pi05 | Setting 1 | 3/3 (100.0%" in table
    assert "Setting 1 (far hand) | 0/1 (0.0%" in table
    assert table.count("**Overall**") == 2


def test_location_object_table_counts_per_cell():
    records = []
    for location, target, successes in [("A", "peach", 4), ("B", "mango", 5), ("C", "carrot", 2)]:
        for i in range(5):
            records.append(make_record(location=location, target=target,
                                       stages=(True, i < successes, False, False)))
    identify = report.location_object_table(records, "identify")
    grasp = report.location_object_table(records, "grasp")
    assert identify.splitlines()[0] == ("| Location | Carrot (expert) | Mango (expert) "
                                        "| Peach (expert) |")
    assert "| A | - | - | 5/5 |" in identify
    assert "| A | - | - | 4/5 |" in grasp
    assert "| C | 2/5 | - | - |" in grasp


def test_participant_table_orders_seen_first():
    records = ([make_record(participant="seen") for _ in range(10)]
               + [make_record(participant="alice", stages=(i < 6, False, False, False))
                  for i in range(10)])
    table = report.participant_table(records, {"seen": "seen", "alice": "unseen"})
    assert table.splitlines()[0] == "| Method | Seen: seen | Unseen: alice |"
    assert "10/10 (100.0%" in table and "6/10 (60.0%" in table


def test_timing_table_means_and_per_chunk_compute():
    records = [make_record(timings={"policy_compute_time": {"chunks": 3, "mean_s": 0.010,
                                                            "max_s": 0.030},
                                    "time_to_grasp": 4.0, "time_to_handover": 9.0}),
               make_record(timings={"policy_compute_time": {"chunks": 1, "mean_s": 0.050,
                                                            "max_s": 0.050},
                                    "time_to_grasp": 6.0, "time_to_handover": None}),
               make_record(timings={"policy_compute_time": None})]
    table = report.timing_table(records)
    # (3 x 10 ms + 1 x 50 ms) / 4 chunks = 20 ms.
    assert "| Policy compute per chunk (ms) | 20 (max 50; 4 chunks) |" in table
    assert "| Time to grasp (s, sim) | 5 ± 1.4 (n=2) |" in table
    assert "| Time to handover after the palm (s, sim) | 9 ± 0 (n=1) |" in table
    assert "| Time to react after the palm (s, sim) | - |" in table
    assert "| Real-time factor (sim s / wall s) | 2 ± 0 (n=3) |" in table


def test_first_failure_table_counts_outcomes():
    records = [make_record(), make_record(stages=(False,) * 4, flags={"wrong_target": True}),
               make_record(stages=(True, False, False, False), flags={"grasp_miss": True}),
               make_record(stages=(True, False, False, False), flags={"grasp_miss": True}),
               {"trial": {"policy": "expert"}, "trial_key": "z", "error": "boom"}]
    table = report.first_failure_table(records)
    assert table.splitlines()[0] == ("| Method | handover | evaluation_error | grasp_miss "
                                     "| wrong_target |")
    assert "| expert | 1/5 | 1/5 | 2/5 | 1/5 |" in table


def test_location_outcome_table_splits_outcomes_by_target_location():
    records = [make_record(location="A"),
               make_record(location="A", stages=(False,) * 4, flags={"timeout": True}),
               make_record(location="B"),
               make_record(location="B", stages=(True, False, False, False),
                           flags={"grasp_miss": True}),
               make_record(location="B", stages=(True, False, False, False),
                           flags={"grasp_miss": True})]
    lines = report.location_outcome_table(records).splitlines()
    assert lines[0] == "| Method | Location | Handover SR | grasp_miss | timeout |"
    assert lines[2].startswith("| expert | A | 1/2 (50.0% [")
    assert lines[2].endswith("| 0/2 | 1/2 |")
    assert lines[3].startswith("|  | B | 1/3 (33.3% [")
    assert lines[3].endswith("| 2/3 | 0/3 |")


def test_failure_flag_table_counts_raised_flags():
    records = [make_record(flags={"wrong_target": True, "drop": False}),
               make_record(flags={"wrong_target": False, "drop": False}),
               {"trial": {"policy": "expert"}, "trial_key": "z", "error": "boom"}]
    table = report.failure_flag_table(records)
    assert table.splitlines()[0] == "| Method | drop | evaluation_error | wrong_target |"
    assert "| expert | 0/3 | 1/3 | 1/3 |" in table


def test_drop_table_says_where_the_fruit_fell():
    def dropped(react=None, release=None, blocked=0):
        record = make_record(stages=(True, True, react is not None, False), flags={"drop": True})
        record["metrics"]["events"] = {"react_time": react, "release_time": release}
        record["safety"] = {"release_blocked_steps": blocked}
        return record
    records = [dropped(), dropped(react=11.0), dropped(react=11.0, blocked=3), dropped(react=11.0, release=14.0),
               make_record()]
    assert [report.drop_place(r) for r in records] == ["before the palm", "over the palm, never released",
                                                      "over the palm, never released", "after a release", None]
    table = report.drop_table(records)
    assert "| expert | 1/5 | 2/5 | 1/5 | 1/5 |" in table
    assert "Where the fruit was dropped" in report.report_markdown(records)
    assert report.drop_table([make_record()]).splitlines()[-1].endswith("| 0/1 | - |")   # no safety record: not measured


def test_throughput_table_scaling_efficiency():
    runs = [{"executor": "local", "workers": 2, "episodes_run": 10, "wall_s": 100.0,
             "episodes_per_hour": 360.0, "serial_episodes_per_hour_estimate": 200.0},
            {"executor": "ray", "workers": 2, "episodes_run": 10, "wall_s": 100.0,
             "episodes_per_hour": 360.0, "serial_episodes_per_hour_estimate": 200.0,
             "baseline_episodes_per_hour_per_worker": 240.0}]
    table = report.throughput_table(runs)
    assert "| 360.0 | 0.90 (estimated) |" in table
    assert "| 360.0 | 0.75 (vs baseline) |" in table


def test_tables_use_only_their_blocks():
    staged = paper_like_records()
    for r in staged:
        r["block"] = "staged"
    people = [make_record(participant="unseen_1", stages=(False,) * 4) for _ in range(4)]
    for r in people:
        r["block"] = "participants"
    text = report.report_markdown(staged + people, table_blocks={
        "staged": ["staged"], "participants": ["participant"]})
    staged_section = text.split("## Staged success per setting")[1].split("##")[0]
    people_section = text.split("## Identify per participant")[1].split("##")[0]
    assert "26/30" in staged_section and "/34" not in staged_section
    assert "0/4 (0.0%" in people_section and "Seen" not in people_section
    assert "No episodes in this table's blocks." in text      # location x object


# --- files ---------------------------------------------------------------------

def test_write_report_files_and_rebuild_from_results(tmp_path):
    records = paper_like_records() + [make_record(policy="pi05", participant="unseen_2",
                                                  stages=(True, False, False, False))]
    path = report.write_report(tmp_path, records, title="synthetic")
    assert path.read_text().startswith("# synthetic")
    for png in ("staged_success.png", "identify_by_participant.png"):
        data = (tmp_path / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    (tmp_path / "report.md").unlink()
    (tmp_path / "results.json").write_text(json.dumps({"meta": {"title": "again"},
                                                       "episodes": records}))
    assert report_cli.main([str(tmp_path)]) == 0
    assert (tmp_path / "report.md").read_text().startswith("# again")
    assert not math.isnan(Rate(1, 2).fraction)


def test_report_cli_without_results_exits_2(tmp_path, capsys):
    assert report_cli.main([str(tmp_path)]) == 2
    assert "results.json" in capsys.readouterr().err


def test_plots_survive_all_success_and_all_failure(tmp_path):
    """At 0% and 100% the Wilson bound can round a hair inside p; the error
    bars must still be drawable (a 105/105 expert sweep once crashed here)."""
    records = ([make_record(stages=(True, True, True, True), participant=p)
                for p in ("seen", "unseen_1", "unseen_2") for _ in range(35)]
               + [make_record(policy="baseline", stages=(False, False, False, False))
                  for _ in range(30)])
    report.write_report(tmp_path, records, title="extremes")
    assert (tmp_path / "staged_success.png").read_bytes()[:4] == b"\x89PNG"


def _sweep_folder(path, records, blocks):
    path.mkdir()
    (path / "results.json").write_text(json.dumps({"meta": {"table_blocks": blocks, "runs": [
        {"executor": "local", "workers": 2, "episodes_run": len(records), "episodes_resumed": 0,
         "wall_s": 60.0, "episodes_per_hour": 60.0}]}, "episodes": records}))
    return path


def test_comparison_report_puts_each_folders_method_side_by_side(tmp_path):
    def grounded(mode, location, stages):
        r = make_record(policy="grounded", location=location, stages=stages)
        r["trial"]["overrides"] = [f"vgp.mode={mode}"]
        r["block"] = "staged"
        return r
    adaptive = _sweep_folder(tmp_path / "da", [grounded("depth_adaptive", loc, (True,) * 4)
                                               for loc in "ABC"], {"staged": ["staged"]})
    ray = _sweep_folder(tmp_path / "ray", [grounded("ray", "A", (False,) * 4),
                                           grounded("ray", "B", (True,) * 4)], {"staged": ["staged"]})
    rerun = _sweep_folder(tmp_path / "ray2", [grounded("ray", "A", (True,) * 4)], {"staged": ["staged"]})
    merged = report.merge_results([adaptive, ray, rerun])
    assert len(merged["episodes"]) == 5 and merged["meta"]["replaced"] == 1
    assert merged["meta"]["table_blocks"] == {"staged": ["staged"]} and len(merged["meta"]["runs"]) == 3
    assert report_cli.main([str(adaptive), str(ray), str(rerun), "--out", str(tmp_path / "cmp")]) == 0
    text = (tmp_path / "cmp" / "report.md").read_text()
    staged = text.split("## Staged success per setting")[1].split("##")[0]
    assert "grounded (vgp.mode=depth_adaptive)" in staged and "3/3" in staged
    assert "grounded (vgp.mode=ray)" in staged and "2/2" in staged      # the rerun replaced the miss


def test_comparison_needs_out_and_names_a_bad_folder(tmp_path, capsys):
    good = _sweep_folder(tmp_path / "good", [make_record()], {})
    assert report_cli.main([str(good), str(tmp_path / "missing")]) == 2
    assert "--out" in capsys.readouterr().err
    assert report_cli.main([str(good), str(tmp_path / "missing"), "--out", str(tmp_path / "c")]) == 2
    assert "missing: cannot read results.json" in capsys.readouterr().err


# --- the paper beside ours -------------------------------------------------------

def _flow_records(variant, identified, handed_over, trials=30, via_model=True):
    records = []
    for i in range(trials):
        r = make_record(policy="flow", setting=1 + i % 2,
                        stages=(i < identified, i < handed_over, i < handed_over, i < handed_over))
        r["trial"]["overrides"] = [f"policy.flow.checkpoint={variant}.pt"]
        r["trial_key"] += f"-{i}"
        if via_model:
            r["policy_model"] = {"backend": "flow", "variant": variant}
        records.append(r)
    return records


def test_ablation_table_puts_the_papers_row_under_each_variant_in_its_order():
    records = _flow_records("give", 28, 23) + _flow_records("baseline", 12, 0)
    records += [make_record(policy="expert") for _ in range(3)]          # no paper row
    table = report.ablation_table(records)
    lines = table.splitlines()[2:]
    assert len(lines) == 4                           # two variants x (ours, paper); no expert
    assert "baseline.pt" in lines[0] and "| ours | 12/30 (40.0%" in lines[0]
    assert "paper: pi0.5 | 14/30 (46.7%" in lines[1] and "0/30 (0.0%" in lines[1]
    assert "give.pt" in lines[2] and "28/30 (93.3%" in lines[2] and "23/30 (76.7%" in lines[2]
    assert "paper: + VGP & SIP (GIVE) | 26/30 (86.7% [70.3, 94.7])" in lines[3]
    assert "24/30 (80.0% [62.7, 90.5])" in lines[3]


def test_far_hand_runs_get_no_paper_rows():
    """The paper's staged counts are near-hand trials; it reports no far-hand counts."""
    records = _flow_records("give", 13, 3)
    for r in records:
        r["trial"]["far_hand"] = True
    assert "paper" not in report.staged_success_table(records)
    assert report.ablation_table(records).count("\n") == 1      # header and rule only


def test_staged_and_participant_tables_carry_the_papers_rows_for_give():
    staged = report.staged_success_table(_flow_records("give", 28, 23))
    assert "| *paper: + VGP & SIP (GIVE)* | Setting 1 | 12/15 (80.0%" in staged
    assert "|  | Setting 2 | 14/15 (93.3%" in staged and staged.count("**Overall**") == 2
    records = [make_record(policy="flow", participant=p, stages=(i < 9, False, False, False))
               for p in ("unseen_2", "seen", "unseen_1") for i in range(10)]
    for r in records:
        r["policy_model"] = {"variant": "give"}
    table = report.participant_table(records)
    paper_row = [line for line in table.splitlines() if "paper" in line]
    assert paper_row == ["| *paper: + VGP & SIP (GIVE)* | 8/10 (80.0% [49.0, 94.3]) "
                         "| 8/10 (80.0% [49.0, 94.3]) | 6/10 (60.0% [31.3, 83.2]) |"]
    assert "paper" not in report.participant_table(
        [make_record(participant="seen")])           # an expert run has no paper row


def test_comparison_labels_name_each_folders_method_and_bring_the_papers_numbers(tmp_path):
    def old_folder(name, variant, identified, handed_over):   # records from before policy_model
        records = _flow_records(variant, identified, handed_over, via_model=False)
        for r in records:
            r["block"] = "staged"
        return _sweep_folder(tmp_path / name, records, {"staged": ["staged"]})
    folders = [old_folder("b", "baseline", 10, 0), old_folder("r", "vgp_ray", 20, 5)]
    out = tmp_path / "cmp"
    assert report_cli.main([*map(str, folders), "--out", str(out), "--labels", "baseline,vgp_ray"]) == 0
    text = (out / "report.md").read_text()
    ablation = text.split("## Ablation beside the paper (its Table 3)")[1].split("##")[0]
    assert "| baseline | ours | 10/30" in ablation and "| vgp_ray | ours | 20/30" in ablation
    assert "paper: + VGP (keypoints + ray) | 21/30 (70.0%" in ablation
    assert report_cli.main([*map(str, folders), "--out", str(out), "--labels", "one"]) == 2
    assert report_cli.main([str(folders[0]), "--labels", "give"]) == 2


def test_the_papers_counts_are_its_percentages():
    from give_drake.evaluation import paper_results as paper
    table3 = {"baseline": (46.7, 6.7, 3.3, 0.0), "vgp_keypoints": (56.7, 30.0, 13.3, 3.3),
              "vgp_ray": (70.0, 60.0, 23.3, 20.0), "give": (86.7, 80.0, 80.0, 80.0)}
    for variant, percentages in table3.items():
        assert [round(100 * k / 30, 1) for k in paper.ABLATION[variant]] == list(percentages)
    for variant, settings in paper.PER_SETTING.items():       # Table 2 sums to Table 3
        assert tuple(map(sum, zip(*settings.values()))) == paper.ABLATION[variant]
