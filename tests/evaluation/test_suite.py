"""Suites take participants' splits from the participants file their scenarios name."""

import pytest
import yaml

from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.evaluation.suite import participant_splits, scenario_as_suite


def test_a_custom_participants_file_gives_the_report_its_splits(tmp_path):
    people = tmp_path / "people.yaml"
    people.write_text("participants:\n  - {name: ada, split: unseen, hand_scale: 0.8}\n"
                      "  - {name: bo, split: seen}\n")
    raw = yaml.safe_load(DEFAULT_SCENARIO.read_text())
    raw.setdefault("human", {}).update(participants_file=str(people), participant="ada")
    scenario = tmp_path / "custom.yaml"
    scenario.write_text(yaml.safe_dump(raw))
    splits = participant_splits(scenario_as_suite(scenario, trials=1))
    assert splits == {"ada": "unseen", "bo": "seen"}


def _people_suite(tmp_path, participants="[ada, bo]"):
    tmp_path.mkdir(exist_ok=True)
    (tmp_path / "people.yaml").write_text(
        "participants:\n  - {name: ada, split: seen, hand_scale: 0.8}\n"
        "  - {name: bo, split: seen, hand_scale: 1.2}\n")
    suite = tmp_path / "suites" / "people.yaml"
    suite.parent.mkdir()
    suite.write_text("name: people\nblocks:\n  - name: people\n    settings: [1, 2]\n"
                     f"    participants: {participants}\n"
                     "    participants_file: ../people.yaml\n    trials: 2\n")
    return suite


def test_a_block_participants_file_reaches_every_trial(tmp_path):
    from give_drake.datasets.collection import load_conditions
    from give_drake.diagram.episode import TrialSpec, trial_scenario
    from give_drake.evaluation.suite import load_suite, suite_jobs
    from give_drake.scenario.participants import scenario_participant

    suite = load_suite(_people_suite(tmp_path))
    people = str((tmp_path / "people.yaml").resolve())
    assert suite.blocks[0].participants_file == people      # relative to the suite file
    jobs = suite_jobs(suite)
    assert len(jobs) == 8                                    # 2 settings x 2 people x 2 trials
    for job in jobs:
        scenario = trial_scenario(TrialSpec(**job.trial))
        person = scenario_participant(scenario)
        assert person.name == job.trial["participant"]
        assert person.hand_scale == {"ada": 0.8, "bo": 1.2}[person.name]
    assert participant_splits(suite) == {"ada": "seen", "bo": "seen"}
    conditions = load_conditions(None, _people_suite(tmp_path / "c"))     # collection too
    assert {c["participant"] for c in conditions} == {"ada", "bo"} and len(conditions) == 36
    assert all(f"human.participant={c['participant']}" in c["overrides"] for c in conditions)


def test_a_participant_missing_from_the_block_file_is_one_line(tmp_path):
    from give_drake.evaluation.suite import EvaluateError, load_suite

    with pytest.raises(EvaluateError, match=r"blocks\[0\].participants': unknown participant "
                                            r"'seen' \(known: ada, bo\)"):
        load_suite(_people_suite(tmp_path, participants="[ada, seen]"))


def test_a_participants_file_under_diagrams_is_named_as_scenarios_name_it():
    from give_drake.common.paths import DIAGRAMS_DIR
    from give_drake.evaluation.suite import block_overrides, load_suite

    suite = load_suite(DIAGRAMS_DIR / "suites" / "collect_people.yaml")
    assert block_overrides(suite.blocks[0], "demo_03") == [
        "human.participants_file=demo_participants.yaml", "human.participant=demo_03"]
