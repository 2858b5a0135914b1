"""The evaluation report: the paper's tables and bar charts from episode records.

    python -m give_drake.evaluation.report DIR      # rebuild DIR/report.md and plots from DIR/results.json

Input is a list of episode records (``give_drake.diagram.episode.run_trial`` plus the
``block`` and ``worker_wall_s`` that ``give_drake.evaluate`` adds).  A record's
``metrics`` (``EpisodeMonitor.results``: ``stages``, ``flags``, ``failure``,
``timings``) holds the paper's four staged outcomes, the failure flags and the
timings; every lookup tolerates missing keys, so an episode without metrics (or
one that failed to run, with ``error``) counts as a failure at every stage.

Staged success is cumulative, as in the paper: an episode passes stage k only if
it passed stages 1..k (Grasp SR counts grasps given correct identification, and
so on), and every rate is over all episodes of the group.

Rates carry 95% Wilson score intervals.  For k successes in n trials, p = k/n and
z = 1.96 (the 97.5% normal quantile)::

    centre    = (p + z^2 / 2n) / (1 + z^2 / n)
    halfwidth = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2)

which stays inside [0, 1] and is sensible at k = 0 and k = n, unlike p +- z se.
"""

from __future__ import annotations

import json
import math
import statistics
from dataclasses import dataclass
from pathlib import Path

from give_drake.evaluation import paper_results as paper
from give_drake.evaluation.failure_causes import CAUSES, pathway_cause

STAGES = ("identify", "grasp", "react", "handover")
STAGE_TITLES = {"identify": "Identify SR", "grasp": "Grasp SR", "react": "React SR",
                "handover": "Handover SR"}
TABLES = ("staged", "location_object", "participant", "timing", "flags")
Z_95 = 1.959963984540054
EVALUATION_ERROR = "evaluation_error"     # the episode raised; no metrics
NO_METRICS = "no_metrics"                 # the episode ran but reported no metrics


# --- rates --------------------------------------------------------------------

def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """95% (by default) Wilson score interval for a binomial proportion."""
    if trials <= 0:
        raise ValueError(f"wilson_interval: trials must be positive, got {trials}")
    if not 0 <= successes <= trials:
        raise ValueError(f"wilson_interval: successes must be in [0, {trials}], got {successes}")
    p = successes / trials
    z2 = z * z
    denominator = 1.0 + z2 / trials
    centre = (p + z2 / (2 * trials)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials))
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class Rate:
    successes: int
    trials: int

    @property
    def fraction(self) -> float:
        return self.successes / self.trials if self.trials else float("nan")

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.trials) if self.trials else (math.nan, math.nan)

    def count(self) -> str:
        return f"{self.successes}/{self.trials}"

    def cell(self) -> str:
        """``24/30 (80.0% [62.7, 90.5])``: count, percentage and 95% Wilson interval."""
        if not self.trials:
            return "-"
        lo, hi = self.interval
        return f"{self.count()} ({100 * self.fraction:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}])"


# --- reading records ----------------------------------------------------------

def trial_of(record: dict) -> dict:
    return record.get("trial") or {}


def method_of(record: dict) -> str:
    """The record's ``method`` label (``report --labels``) if it has one, else the policy
    with the trial's scenario overrides (``evaluate --set``) if any:
    ``grounded (vgp.mode=none)``."""
    if record.get("method"):
        return str(record["method"])
    trial = trial_of(record)
    overrides = trial.get("overrides") or []
    policy = str(trial.get("policy", "unknown"))
    return f"{policy} ({', '.join(overrides)})" if overrides else policy


def variant_of(record: dict) -> str | None:
    """The flow variant behind a record, when the paper has a row for it: the policy's
    own ``policy_model`` record (new episodes), else a ``method`` label naming one."""
    variant = (record.get("policy_model") or {}).get("variant") or record.get("method")
    return variant if variant in paper.PAPER_NAMES else None


def metrics_of(record: dict) -> dict:
    """The monitor's results: under ``metrics``, or merged into the record itself."""
    metrics = record.get("metrics")
    if isinstance(metrics, dict):
        return metrics
    return record if isinstance(record.get("stages"), dict) else {}


def staged_outcomes(record: dict) -> dict[str, bool]:
    """Cumulative stage outcomes: a stage passes only if every earlier one did."""
    metrics = metrics_of(record)
    stages = metrics.get("stages")
    stages = stages if isinstance(stages, dict) else metrics
    passed = True
    outcomes = {}
    for stage in STAGES:
        passed = passed and bool(stages.get(stage, False))
        outcomes[stage] = passed
    return outcomes


def first_failure(record: dict) -> str:
    """Why the episode failed: the monitor's earliest flag, or ``handover`` on success."""
    if record.get("error"):
        return EVALUATION_ERROR
    metrics = metrics_of(record)
    if not metrics:
        return NO_METRICS
    if staged_outcomes(record)["handover"]:
        return "handover"
    return str(metrics.get("failure") or "unknown")


def failure_flags(record: dict) -> dict[str, bool]:
    """The monitor's flags, plus ``evaluation_error`` / ``no_metrics`` when those apply."""
    if record.get("error"):
        return {EVALUATION_ERROR: True}
    metrics = metrics_of(record)
    if not metrics:
        return {NO_METRICS: True}
    flags = metrics.get("flags") or {}
    return {name: bool(value) for name, value in flags.items()}


def stage_rates(records: list[dict]) -> dict[str, Rate]:
    outcomes = [staged_outcomes(r) for r in records]
    return {stage: Rate(sum(o[stage] for o in outcomes), len(outcomes)) for stage in STAGES}


def group_by(records: list[dict], key) -> dict:
    groups: dict = {}
    for record in records:
        groups.setdefault(key(record), []).append(record)
    return dict(sorted(groups.items(), key=lambda item: _sort_key(item[0])))


def _sort_key(value):
    return tuple(map(str, value)) if isinstance(value, tuple) else (str(value),)


def setting_label(record: dict) -> str:
    trial = trial_of(record)
    label = f"Setting {trial.get('setting', '?')}"
    return label + " (far hand)" if trial.get("far_hand") else label


# --- markdown tables ----------------------------------------------------------

def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def staged_success_table(records: list[dict]) -> str:
    """Paper Table 1: per method, a row per setting and an overall row."""
    rows = []
    for method, method_records in group_by(records, method_of).items():
        by_setting = group_by(method_records, setting_label)
        for i, (label, group) in enumerate(by_setting.items()):
            rates = stage_rates(group)
            rows.append([method if i == 0 else "", label] + [rates[s].cell() for s in STAGES])
        overall = stage_rates(method_records)
        rows.append(["", "**Overall**"] + [overall[s].cell() for s in STAGES])
        rows += paper_setting_rows(method_variant(method_records))
    return markdown_table(["Method", "Setting"] + [STAGE_TITLES[s] for s in STAGES], rows)


def method_variant(records: list[dict]) -> str | None:
    """The one paper variant all of a method's records share, else None; None too
    when a record has the far hand (the paper's staged numbers are near-hand trials,
    and it gives no far-hand counts)."""
    if any(trial_of(r).get("far_hand") for r in records):
        return None
    variants = {variant_of(r) for r in records}
    return variants.pop() if len(variants) == 1 else None


def paper_cells(counts: tuple[int, ...], trials: int) -> list[str]:
    return [Rate(k, trials).cell() for k in counts]


def paper_setting_rows(variant: str | None) -> list[list[str]]:
    """The paper's Table 2 rows (and its Table 3 overall) for a variant it ran."""
    if variant not in paper.PER_SETTING:
        return []
    label = f"*paper: {paper.PAPER_NAMES[variant]}*"
    rows = [[label if i == 0 else "", f"Setting {setting}"] + paper_cells(counts, paper.SETTING_TRIALS)
            for i, (setting, counts) in enumerate(paper.PER_SETTING[variant].items())]
    return rows + [["", "**Overall**"] + paper_cells(paper.ABLATION[variant], paper.ABLATION_TRIALS)]


def ablation_table(records: list[dict]) -> str:
    """Paper Table 3 layout: each method whose variant the paper ran, in the paper's
    order, its overall staged rates and the paper's beneath them."""
    order = list(paper.PAPER_NAMES)
    methods = [(method_variant(group), method, group)
               for method, group in group_by(records, method_of).items()]
    rows = []
    for variant, method, group in sorted((m for m in methods if m[0]), key=lambda m: order.index(m[0])):
        ours = stage_rates(group)
        rows.append([method, "ours"] + [ours[s].cell() for s in STAGES])
        rows.append(["", f"paper: {paper.PAPER_NAMES[variant]}"]
                    + paper_cells(paper.ABLATION[variant], paper.ABLATION_TRIALS))
    return markdown_table(["Method", ""] + [STAGE_TITLES[s] for s in STAGES], rows)


def location_object_table(records: list[dict], stage: str) -> str:
    """Paper Table 3 layout: rows are locations, columns object x method."""
    methods = list(group_by(records, method_of))
    objects = [o for o, _ in group_by(records, lambda r: trial_of(r).get("target", "?")).items()]
    locations = list(group_by(records, lambda r: trial_of(r).get("location", "?")))
    cells = group_by(records, lambda r: (trial_of(r).get("location", "?"),
                                         trial_of(r).get("target", "?"), method_of(r)))
    header = ["Location"] + [f"{obj.capitalize()} ({m})" for obj in objects for m in methods]
    rows = []
    for loc in locations:
        row = [loc]
        for obj in objects:
            for m in methods:
                group = cells.get((loc, obj, m), [])
                row.append(stage_rates(group)[stage].count() if group else "-")
        rows.append(row)
    return markdown_table(header, rows)


def participant_split(name: str, splits: dict[str, str] | None) -> str:
    if splits and name in splits:
        return splits[name]
    return "unseen" if name.startswith("unseen") else "seen"


def participant_table(records: list[dict], splits: dict[str, str] | None = None) -> str:
    """Paper Table 4 layout: Identify SR per method for seen then unseen participants."""
    names = sorted(group_by(records, lambda r: trial_of(r).get("participant", "?")),
                   key=lambda n: (participant_split(n, splits) != "seen", n))
    header = ["Method"] + [f"{participant_split(n, splits).capitalize()}: {n}" for n in names]
    rows = []
    for method, group in group_by(records, method_of).items():
        by_participant = group_by(group, lambda r: trial_of(r).get("participant", "?"))
        row = [method]
        for n in names:
            people = by_participant.get(n, [])
            row.append(stage_rates(people)["identify"].cell() if people else "-")
        rows.append(row)
        variant = method_variant(group)
        if variant in paper.PARTICIPANTS:
            rows.append([f"*paper: {paper.PAPER_NAMES[variant]}*"]
                        + paper_participant_cells(paper.PARTICIPANTS[variant], names, splits))
    return markdown_table(header, rows)


def paper_participant_cells(counts: tuple[int, int, int], names: list[str],
                            splits: dict[str, str] | None) -> list[str]:
    """The paper's seen participant under our first seen one, its unseen A and B under
    our first two unseen ones (in name order); '-' elsewhere."""
    seen = [n for n in names if participant_split(n, splits) == "seen"][:1]
    unseen = [n for n in names if participant_split(n, splits) != "seen"][:2]
    column = dict(zip(seen, counts[:1])) | dict(zip(unseen, counts[1:]))
    return [Rate(column[n], paper.PARTICIPANT_TRIALS).cell() if n in column else "-" for n in names]


def _timing_values(records: list[dict]) -> dict[str, list[float]]:
    """Samples per timing component, one per episode that has it."""
    values = {key: [] for key, *_ in TIMING_ROWS}
    for record in records:
        timings = metrics_of(record).get("timings") or {}
        for key, name in (("grasp", "time_to_grasp"), ("react", "time_to_react"),
                          ("handover", "time_to_handover")):
            if _is_number(timings.get(name)):
                values[key].append(float(timings[name]))
        for key, name in (("wall", "wall_time_s"), ("worker", "worker_wall_s"),
                          ("rtf", "real_time_factor")):
            if _is_number(record.get(name)):
                values[key].append(float(record[name]))
    return values


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def policy_compute_cell(records: list[dict]) -> str:
    """Mean policy compute time per chunk over all chunks (episode means weighted by
    their chunk counts) and the slowest chunk, from ``timings.policy_compute_time``
    = {chunks, mean_s, max_s}."""
    chunks, total, slowest = 0, 0.0, 0.0
    for record in records:
        compute = (metrics_of(record).get("timings") or {}).get("policy_compute_time")
        if isinstance(compute, dict) and compute.get("chunks"):
            chunks += int(compute["chunks"])
            total += float(compute["mean_s"]) * int(compute["chunks"])
            slowest = max(slowest, float(compute.get("max_s", compute["mean_s"])))
    if not chunks:
        return "-"
    return f"{1000 * total / chunks:.3g} (max {1000 * slowest:.3g}; {chunks} chunks)"


TIMING_ROWS = (("grasp", "Time to grasp (s, sim)", 1.0),
               ("react", "Time to react after the palm (s, sim)", 1.0),
               ("handover", "Time to handover after the palm (s, sim)", 1.0),
               ("wall", "Episode wall time, simulation (s)", 1.0),
               ("worker", "Episode wall time, build + simulation (s)", 1.0),
               ("rtf", "Real-time factor (sim s / wall s)", 1.0))


def mean_std(samples: list[float], scale: float = 1.0) -> str:
    if not samples:
        return "-"
    mean = statistics.fmean(samples) * scale
    std = statistics.stdev(samples) * scale if len(samples) > 1 else 0.0
    return f"{mean:.3g} ± {std:.2g} (n={len(samples)})"


def timing_table(records: list[dict]) -> str:
    """Paper Table 6 analogue: mean ± std (n episodes) per component and method."""
    methods = group_by(records, method_of)
    by_method = {m: _timing_values(g) for m, g in methods.items()}
    header = ["Component"] + list(methods)
    rows = [["Policy compute per chunk (ms)"] + [policy_compute_cell(g) for g in methods.values()]]
    rows += [[title] + [mean_std(v[key], scale) for v in by_method.values()]
             for key, title, scale in TIMING_ROWS]
    return markdown_table(header, rows)


def failure_cause_table(records: list[dict]) -> str:
    """Episodes per first broken link of the GIVE pathway
    (``failure_causes.CAUSES``), one row per method (k/N)."""
    rows = []
    for method, group in group_by(records, method_of).items():
        causes = [pathway_cause(r) for r in group]
        rows.append([method] + [f"{causes.count(c)}/{len(group)}" for c in CAUSES])
    return markdown_table(["Method"] + list(CAUSES), rows)


def outcome_cells(records: list[dict], outcomes: list[str]) -> list[str]:
    """k/N of ``records`` per outcome (``first_failure``), in the order given."""
    counts = [first_failure(r) for r in records]
    return [f"{counts.count(n)}/{len(records)}" for n in outcomes]


def first_failure_table(records: list[dict]) -> str:
    """Episodes per outcome: ``handover`` (success) or the earliest failure flag."""
    reasons = sorted({first_failure(r) for r in records}, key=lambda n: (n != "handover", n))
    rows = [[method] + outcome_cells(group, reasons)
            for method, group in group_by(records, method_of).items()]
    return markdown_table(["Method"] + reasons, rows)


def location_outcome_table(records: list[dict]) -> str:
    """Outcomes per target location, one row per (method, location): Handover
    as a rate with its interval, then the episodes per earliest failure.  A policy
    that fails mostly where the arm reaches furthest shows up here, not in the
    per-setting totals."""
    reasons = sorted({first_failure(r) for r in records} - {"handover"})
    rows = []
    for method, group in group_by(records, method_of).items():
        by_location = group_by(group, lambda r: trial_of(r).get("location", "?"))
        for k, (location, cell) in enumerate(by_location.items()):
            rows.append([method if k == 0 else "", str(location),
                         stage_rates(cell)["handover"].cell()] + outcome_cells(cell, reasons))
    return markdown_table(["Method", "Location", "Handover SR"] + reasons, rows)


def failure_flag_table(records: list[dict]) -> str:
    """Episodes with each failure flag raised, per method (k/N)."""
    flag_names = sorted({name for r in records for name in failure_flags(r)})
    if not flag_names:
        return "No failure flags were reported."
    rows = []
    for method, group in group_by(records, method_of).items():
        flags = [failure_flags(r) for r in group]
        rows.append([method] + [f"{sum(f.get(n, False) for f in flags)}/{len(group)}"
                                for n in flag_names])
    return markdown_table(["Method"] + flag_names, rows)


DROP_PLACES = ("before the palm", "over the palm, never released", "after a release")


def drop_place(record: dict) -> str | None:
    """Where a dropped fruit fell: before the React stage (in transit), after it
    with the gripper never opened (the policy hovered over the open palm), or
    after a release; None without a drop."""
    metrics = metrics_of(record)
    if not (metrics.get("flags") or {}).get("drop"):
        return None
    events = metrics.get("events") or {}
    if events.get("release_time") is not None:
        return DROP_PLACES[2]
    return DROP_PLACES[1] if events.get("react_time") is not None else DROP_PLACES[0]


def drop_table(records: list[dict]) -> str:
    """Drops per place (``drop_place``) and the episodes whose filter held a
    release back (the TCP outside the release funnel), per method (k/N; "-" for
    records from before the filter counted it)."""
    rows = []
    for method, group in group_by(records, method_of).items():
        places = [drop_place(r) for r in group]
        blocked = [(r.get("safety") or {}).get("release_blocked_steps") for r in group]
        held = (f"{sum(1 for b in blocked if b)}/{len(group)}"
                if any(b is not None for b in blocked) else "-")
        rows.append([method] + [f"{places.count(p)}/{len(group)}" for p in DROP_PLACES] + [held])
    return markdown_table(["Method"] + [f"drop {p}" for p in DROP_PLACES]
                          + ["a release held back by the interlock"], rows)


def throughput_table(runs: list[dict]) -> str:
    """One row per evaluate invocation: episodes/hour and scaling efficiency.

    Scaling efficiency E = (episodes/hour with K workers) / (K x serial
    episodes/hour).  The serial rate is taken from ``baseline`` (a measured run,
    scaled to one worker) when given, else estimated as 3600 / (mean in-worker
    episode time) -- an estimate that misses contention between workers, so it
    flatters E when the workers share cores.
    """
    if not runs:
        return "No timing of the sweep itself was recorded."
    rows = []
    for run in runs:
        rate = run.get("episodes_per_hour")
        workers = run.get("workers", 1)
        base = run.get("baseline_episodes_per_hour_per_worker")
        serial = base if base else run.get("serial_episodes_per_hour_estimate")
        efficiency = rate / (workers * serial) if rate and serial else None
        rows.append([run.get("executor", "?"), str(workers), str(run.get("episodes_run", 0)),
                     str(run.get("episodes_resumed", 0)), f"{run.get('wall_s', 0.0):.1f}",
                     f"{rate:.1f}" if rate else "-",
                     (f"{efficiency:.2f} ({'vs baseline' if base else 'estimated'})"
                      if efficiency else "-")])
    return markdown_table(["Executor", "Workers", "Episodes run", "Resumed", "Sweep wall (s)",
                           "Episodes/hour", "Scaling efficiency"], rows)


# --- plots --------------------------------------------------------------------

def _error_bars(rates: list[Rate]) -> list[list[float]]:
    """Wilson intervals as (below, above) percentage distances from each rate;
    max(0, ...) because at 0% or 100% the bound can round a hair inside p."""
    below = [max(0.0, 100 * (r.fraction - r.interval[0])) if r.trials else 0.0 for r in rates]
    above = [max(0.0, 100 * (r.interval[1] - r.fraction)) if r.trials else 0.0 for r in rates]
    return [below, above]


def _bar_chart(ax, groups: dict[str, dict[str, Rate]], title: str) -> None:
    """Grouped bars: x = stages, one bar per group, Wilson intervals as error bars."""
    import numpy as np

    width = 0.8 / max(len(groups), 1)
    x = np.arange(len(STAGES))
    for i, (name, rates) in enumerate(groups.items()):
        heights = [100 * rates[s].fraction for s in STAGES]
        ax.bar(x + (i - (len(groups) - 1) / 2) * width, heights, width, label=name,
               yerr=_error_bars([rates[s] for s in STAGES]), capsize=3)
    ax.set_xticks(x, [STAGE_TITLES[s] for s in STAGES])
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate (%)")
    ax.set_title(title)
    ax.legend(fontsize="small")


def plot_staged_success(records: list[dict], path: Path) -> Path:
    """Staged rates per method, overall (left) and per setting (one panel each)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    settings = group_by(records, setting_label)
    panels = [("Overall", records)] + list(settings.items())
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4), squeeze=False)
    for ax, (title, group) in zip(axes[0], panels):
        methods = {m: stage_rates(g) for m, g in group_by(group, method_of).items()}
        _bar_chart(ax, methods, f"{title} (n per method: "
                                f"{', '.join(str(r['identify'].trials) for r in methods.values())})")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_identify_by_participant(records: list[dict], path: Path,
                                 splits: dict[str, str] | None = None) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    people = sorted(group_by(records, lambda r: trial_of(r).get("participant", "?")),
                    key=lambda n: (participant_split(n, splits) != "seen", n))
    methods = group_by(records, method_of)
    fig, ax = plt.subplots(figsize=(6, 4))
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(people))
    for i, (method, group) in enumerate(methods.items()):
        by_person = group_by(group, lambda r: trial_of(r).get("participant", "?"))
        rates = [stage_rates(by_person.get(p, []))["identify"] for p in people]
        heights = [100 * r.fraction if r.trials else 0.0 for r in rates]
        ax.bar(x + (i - (len(methods) - 1) / 2) * width, heights, width, label=method,
               yerr=_error_bars(rates), capsize=3)
    ax.set_xticks(x, [f"{p}\n({participant_split(p, splits)})" for p in people])
    ax.set_ylim(0, 105)
    ax.set_ylabel("Identify SR (%)")
    ax.set_title("Identify SR per participant")
    ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# --- the whole report ---------------------------------------------------------

def records_for(records: list[dict], table: str, table_blocks: dict[str, list[str]] | None):
    """Records feeding ``table``: those of the blocks that list it (all without a map)."""
    if not table_blocks:
        return records
    blocks = {b for b, tables in table_blocks.items() if table in tables}
    return [r for r in records if r.get("block") in blocks]


def report_markdown(records: list[dict], runs: list[dict] | None = None,
                    table_blocks: dict[str, list[str]] | None = None,
                    splits: dict[str, str] | None = None, title: str = "GIVE evaluation") -> str:
    parts = [f"# {title}", "",
             f"{len(records)} episodes; methods: {', '.join(group_by(records, method_of)) or '-'}. "
             "Rates are cumulative (a stage counts only if every earlier stage passed), "
             "shown as successes/trials (percentage [95% Wilson score interval])."]
    missing = sum(1 for r in records if not metrics_of(r))
    if missing:
        parts.append(f"\n**{missing} episode(s) have no metrics** (counted as failures).")

    def section(heading: str, table: str, render) -> None:
        chosen = records_for(records, table, table_blocks)
        parts.extend(["", f"## {heading}", "",
                      render(chosen) if chosen else "No episodes in this table's blocks."])

    section("Staged success per setting", "staged", staged_success_table)
    if any(method_variant(group) for group in group_by(records, method_of).values()):
        section("Ablation beside the paper (its Table 3)", "staged", ablation_table)
    section("Identify per location x object", "location_object",
            lambda rs: location_object_table(rs, "identify"))
    section("Identify & Grasp per location x object", "location_object",
            lambda rs: location_object_table(rs, "grasp"))
    section("Identify per participant", "participant", lambda rs: participant_table(rs, splits))
    section("Timing per component", "timing", timing_table)
    section("Failure flags (episodes with the flag raised)", "flags", failure_flag_table)
    section("Outcome (success, or the earliest failure flag)", "flags", first_failure_table)
    section("Outcome per target location", "flags", location_outcome_table)
    section("Where failures come from (first broken link of the GIVE pathway)", "flags",
            failure_cause_table)
    section("Where the fruit was dropped", "flags", drop_table)
    parts.extend(["", "## Sweep throughput", "", throughput_table(runs or []), "",
                  "Plots: staged_success.png, identify_by_participant.png.", ""])
    return "\n".join(parts)


def write_report(out_dir: Path, records: list[dict], runs: list[dict] | None = None,
                 table_blocks: dict[str, list[str]] | None = None,
                 splits: dict[str, str] | None = None, title: str = "GIVE evaluation") -> Path:
    """Write report.md, staged_success.png and identify_by_participant.png into out_dir."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "report.md"
    path.write_text(report_markdown(records, runs, table_blocks, splits, title))
    staged = records_for(records, "staged", table_blocks) or records
    plot_staged_success(staged, out_dir / "staged_success.png")
    people = records_for(records, "participant", table_blocks) or records
    plot_identify_by_participant(people, out_dir / "identify_by_participant.png", splits)
    return path


def write_report_from_results(out_dir: Path) -> Path:
    """Rebuild the report from ``out_dir/results.json`` (as ``evaluate`` wrote it)."""
    results = json.loads((Path(out_dir) / "results.json").read_text())
    meta = results.get("meta", {})
    return write_report(out_dir, results.get("episodes", []), meta.get("runs"),
                        meta.get("table_blocks"), meta.get("participant_splits"),
                        meta.get("title", "GIVE evaluation"))


def merge_results(folders: list[Path], labels: list[str] | None = None) -> dict:
    """One results dict from several ``evaluate`` folders (e.g. one sweep per VGP
    mode, or one per block): the episodes side by side, each method (policy +
    its ``--set`` overrides, or the folder's entry in ``labels``: a flow variant's
    name there brings the paper's numbers beside it) its own column.  An episode
    that two folders both hold (same method and trial key) is taken from the
    later folder, and ``meta["replaced"]`` counts them; the blocks behind each
    table and the participant splits are the union of the folders'."""
    if labels is not None and len(labels) != len(folders):
        raise ValueError(f"--labels: {len(labels)} label(s) for {len(folders)} folder(s)")
    episodes, runs, blocks, splits = {}, [], {}, {}
    replaced = 0
    for i, folder in enumerate(folders):
        try:
            results = json.loads((Path(folder) / "results.json").read_text())
        except (OSError, ValueError) as e:
            raise ValueError(f"{folder}: cannot read results.json ({e})") from None
        meta = results.get("meta", {})
        for record in results.get("episodes", []):
            if labels is not None:
                record["method"] = labels[i]
            key = (method_of(record), record.get("trial_key") or json.dumps(trial_of(record), sort_keys=True))
            replaced += key in episodes
            episodes[key] = record
        runs += [dict(run, folder=str(folder)) for run in meta.get("runs") or []]
        for table, names in (meta.get("table_blocks") or {}).items():
            blocks.setdefault(table, [])
            blocks[table] += [n for n in names if n not in blocks[table]]
        splits.update(meta.get("participant_splits") or {})
    return {"episodes": list(episodes.values()),
            "meta": {"runs": runs, "table_blocks": blocks or None, "participant_splits": splits or None,
                     "folders": [str(f) for f in folders], "replaced": replaced}}


def write_comparison(out_dir: Path, folders: list[Path], title: str = "GIVE evaluation: comparison",
                     labels: list[str] | None = None) -> Path:
    """``merge_results`` of ``folders`` written as ``out_dir``'s results.json and report."""
    merged = merge_results(folders, labels)
    merged["meta"]["title"] = title
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.json").write_text(json.dumps(merged, indent=1))
    return write_report_from_results(out_dir)
