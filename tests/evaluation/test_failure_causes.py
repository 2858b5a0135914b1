"""Failure attribution along the GIVE pathway from an episode's give record,
policy decision and monitor flags."""

import pytest

from give_drake.evaluation.failure_causes import pathway_cause
from give_drake.evaluation.report import failure_cause_table

STAGES_OK = {"identify": True, "grasp": True, "react": True, "handover": True}
NO_FLAGS = dict.fromkeys(["wrong_target", "grasp_miss", "drop", "premature_move",
                          "premature_release", "human_contact", "safety_stop", "policy_error",
                          "timeout", "unreachable"], False)


def record(stages=None, flags=(), target="peach", decision="default", pointing_s=5.0,
           palm_s=5.0, pointing_accuracy=1.0, palm_accuracy=1.0, policy="grounded", overrides=()):
    stages = dict(STAGES_OK, **(stages or {}))
    r = {"trial": {"policy": policy, "target": target, "overrides": list(overrides)},
         "metrics": {"target": target, "stages": stages,
                     "flags": dict(NO_FLAGS, **dict.fromkeys(flags, True))},
         "give": {"summary": {"gesture_accuracy": {"POINTING": {"accuracy": pointing_accuracy},
                                                   "PALM_OPEN": {"accuracy": palm_accuracy}},
                              "gesture_to_instruction_s": {"pointing": pointing_s,
                                                           "open_palm": palm_s}}}}
    if decision == "default":
        decision = {"target": target, "xy_error_m": {target: 0.005}}
    if decision is not None:
        r["policy_decision"] = decision
    return r


FAILED = {"handover": False}


@pytest.mark.parametrize("case, r, cause", [
    ("success", record(), "handover"),
    ("evaluation error", {"trial": {}, "error": "boom"}, "error"),
    ("pointing never read", record({"identify": False, **FAILED}, ["timeout"],
                                   decision={"target": None}, pointing_s=None,
                                   pointing_accuracy=0.2), "gesture"),
    ("other object chosen", record({"identify": False, **FAILED}, ["wrong_target"],
                                   decision={"target": "mango"}), "grounding"),
    ("pointing read, the ray grounded nothing", record({"identify": False, **FAILED}, ["timeout"],
                                                       decision={"target": None}), "grounding"),
    ("expert at another fruit", record({"identify": False, **FAILED}, ["wrong_target"],
                                       decision=None, policy="expert"), "grounding"),
    ("right object, bad estimate", record({"grasp": False, **FAILED}, ["grasp_miss"],
                                          decision={"target": "peach",
                                                    "xy_error_m": {"peach": 0.05}}), "localisation"),
    ("right object, good estimate", record({"grasp": False, **FAILED}, ["grasp_miss"]), "motion"),
    ("moved before the palm", record({"react": False, **FAILED}, ["premature_move"]), "phase"),
    ("palm read, no instruction", record({"react": False, **FAILED}, ["timeout"], palm_s=None), "phase"),
    ("palm never read", record({"react": False, **FAILED}, ["timeout"], palm_s=None,
                               palm_accuracy=0.0), "gesture"),
    ("dropped", record(FAILED, ["drop"]), "motion"),
])
def test_first_broken_link(case, r, cause):
    assert pathway_cause(r) == cause, case


def test_table_counts_per_method_with_overrides_in_the_label():
    records = [record(overrides=["vgp.mode=none"]),
               record({"identify": False, **FAILED}, ["wrong_target"], decision={"target": "mango"},
                      overrides=["vgp.mode=none"]),
               record()]
    table = failure_cause_table(records)
    row = next(line for line in table.splitlines() if "vgp.mode=none" in line)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[0] == "grounded (vgp.mode=none)"
    assert cells[1:4] == ["1/2", "0/2", "1/2"]       # handover, gesture, grounding
    assert any(line.startswith("| grounded |") for line in table.splitlines())
