from give_drake.bench.safety import bench_filter_step, bench_pink_comparison, bench_sphere_scaling


def test_filter_step_benchmark_reports_timings():
    result = bench_filter_step(steps=120)
    assert result["steps"] == 120 and result["safe_stops"] == 0
    for key in ("osqp_solve", "filter_step"):
        assert 0 < result[key]["median_us"] <= result[key]["p99_us"]
    assert result["osqp_solve"]["median_us"] < result["filter_step"]["median_us"]


def test_sphere_scaling_grows_the_qp():
    result = bench_sphere_scaling(counts=(16, 32), steps=40)
    assert result["32"]["qp_rows"] > result["16"]["qp_rows"]


def test_pink_comparison_runs_or_says_why_not():
    result = bench_pink_comparison(steps=30)
    if result["available"]:
        assert result["median_ratio_pink_over_filter"] > 0
    else:
        assert "pink" in result["reason"]


def test_repeated_runs_report_the_fastest_time_per_step():
    result = bench_filter_step(steps=60, repeats=2)
    assert result["repeats"] == 2 and result["rows_pruned_median"] > 0
    for key in ("osqp_solve", "filter_step"):
        assert 0 < result[f"{key}_min_over_repeats"]["median_us"] <= result[key]["p99_us"]
