"""Whole episodes of the grounded policy: learned perception, cameras, the GIVE
pathways as its only source of intent, the privileged ports unconnected.

Each runs only until what it checks has happened."""

import pytest

from episode_runs import handed_over, run_until
from give_drake.diagram.episode import TrialSpec, trial_scenario
from give_drake.policy.expert import ExpertStage


def test_grounded_reaches_handover_in_the_default_scenario():
    scenario = trial_scenario(TrialSpec(policy="grounded"))
    assert scenario.perception.backend == "learned" and scenario.head_camera.enabled
    give, context = run_until(scenario, handed_over, 28.0)
    results = give.monitor.results(context)
    assert results["stages"] == {"identify": True, "grasp": True, "react": True,
                                 "handover": True}, results
    assert not any(results["flags"].values()), results["flags"]
    assert give.system("policy").backend.target == "peach"
    decision = give.episode_results(context)["policy_decision"]
    assert decision["target"] == "peach" and decision["votes"]["peach"] >= 1
    assert decision["xy_error_m"]["peach"] < 0.02 and decision["palm_estimate"] is not None


def lifted(give, context) -> bool:
    return give.monitor.results(context)["stages"]["grasp"]


@pytest.mark.parametrize("target, location", [("carrot", "C")])
def test_grounded_picks_the_pointed_fruit_not_the_one_nearest_the_hand(target, location):
    # The human's pointing hand is nearest the fruit at B (mango here).
    scenario = trial_scenario(TrialSpec(policy="grounded", target=target, location=location))
    placements = {p.name: p.location for p in scenario.objects}
    assert placements["mango"] == "B"
    give, context = run_until(scenario, lifted, 16.0)
    backend = give.system("policy").backend
    assert backend.target == target and backend.stage >= ExpertStage.GRASP
    assert give.monitor.results(context)["stages"]["grasp"]

