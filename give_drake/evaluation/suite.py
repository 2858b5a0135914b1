"""Evaluation suites: the paper's protocol as blocks of trials, and the jobs they expand to.

A suite file (``diagrams/suites/*.yaml``, recognised by its top-level ``blocks``)
lists settings, locations, objects, participants, trial counts and policies; a
plain scenario file becomes a one-block suite of N trials.  Every trial gets a
seed derived from the sweep seed, its block's name and its index in the block, so
a rerun reproduces it; every policy runs the same trials (paired comparison).
A bad suite is an ``EvaluateError`` naming the file and the field.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the suite
# dataclasses' field types at run time.
import dataclasses as dc
import itertools
import zlib
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from give_drake.common.backends import check_backend_name
from give_drake.common.paths import DIAGRAMS_DIR
from give_drake.diagram.episode import SETTING_FILES, TrialSpec
from give_drake.evaluation import report
from give_drake.policy.config import POLICY_BACKENDS
from give_drake.scenario.participants import load_participants, participants_path
from give_drake.scenario import FRUITS, ScenarioError, check_scenario_data, load_scenario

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
    participants_file: str = ""         # replaces the scenario's human.participants_file


@dc.dataclass
class Suite:
    name: str = "suite"
    policies: list[str] = dc.field(default_factory=lambda: ["expert"])
    seed: int = 0
    duration: float = 0.0               # simulated seconds per episode; 0 = the scenario's
    # "section.field=value" applied to every trial's scenario (evaluate --set), e.g. vgp.mode=none
    overrides: list[str] = dc.field(default_factory=list)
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
            for field in ("scenario_file", "participants_file"):     # relative to the suite
                value = getattr(block, field)
                if value and not Path(value).is_absolute():
                    setattr(block, field, str((path.parent / value).resolve()))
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


def block_overrides(block: SuiteBlock, person: str = "") -> list[str]:
    """The ``--set`` lines that make a scenario the block's: its participants file
    and ``person`` (default the block's first), who must be in that file."""
    if not block.participants_file:
        return []
    path = Path(block.participants_file)
    if path.is_relative_to(DIAGRAMS_DIR):        # as scenarios name it: portable keys
        path = path.relative_to(DIAGRAMS_DIR)
    return [f"human.participants_file={path}",
            f"human.participant={person or block.participants[0]}"]


def _setting_scenario(block: SuiteBlock, setting: int):
    path = block.scenario_file or DIAGRAMS_DIR / SETTING_FILES[setting]
    return load_scenario(path, settings=block_overrides(block))


def check_suite(suite: Suite) -> None:
    """Cross-field checks: names exist, counts are positive, block names unique."""
    if not suite.policies:
        raise EvaluateError("field 'policies' must list at least one policy")
    check_policies(suite.policies)
    if not suite.duration >= 0:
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
            known = load_participants(participants_path(scenario))
            for person in block.participants:
                if person not in known:
                    raise EvaluateError(f"field '{where}.participants': unknown participant "
                                        f"'{person}' (known: {', '.join(known)})")


def check_overrides(suite: Suite) -> None:
    """Every override applies to every block's scenario, checked like the YAML."""
    if not suite.overrides:
        return
    for block in suite.blocks:
        for setting in block.settings:
            path = block.scenario_file or DIAGRAMS_DIR / SETTING_FILES[setting]
            try:
                load_scenario(path, settings=block_overrides(block) + suite.overrides)
            except ScenarioError as e:
                raise EvaluateError(str(e)) from None


def check_policies(policies: list[str]) -> None:
    """Every policy name is a known backend (before any episode or folder is made)."""
    for i, name in enumerate(policies):
        try:
            check_backend_name(POLICY_BACKENDS, name, f"policies[{i}]")
        except ValueError as e:
            raise EvaluateError(str(e)) from None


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
                                 far_hand=block.far_hand, scenario_file=block.scenario_file,
                                 overrides=block_overrides(block, person) + list(suite.overrides))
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


def participant_splits(suite: Suite) -> dict[str, str]:
    """name -> "seen" / "unseen" from the participants file of every block's scenario."""
    splits: dict[str, str] = {}
    for block in suite.blocks:
        for setting in block.settings:
            scenario = _setting_scenario(block, setting)
            splits.update({name: p.split for name, p in
                           load_participants(participants_path(scenario)).items()})
    return splits
