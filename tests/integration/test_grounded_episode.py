"""Whole episodes of the grounded policy: learned perception, cameras, the GIVE
pathways as its only source of intent, the privileged ports unconnected.

Each runs only until what it checks has happened."""

import pytest
from pydrake.systems.analysis import Simulator

from give_drake.diagram.builder import MakeGiveDiagram
from give_drake.diagram.episode import TrialSpec, trial_scenario
from give_drake.policy.expert import ExpertStage

PRIVILEGED = ("body_poses", "human_phase", "palm")


def run_until(scenario, done, limit: float):
    """Simulate in 0.5 s steps until ``done(give, context)`` or ``limit`` s."""
    give = MakeGiveDiagram(scenario)
    simulator = Simulator(give.diagram)
    simulator.Initialize()
    context = simulator.get_context()
    policy = give.system("policy")
    policy_context = policy.GetMyContextFromRoot(context)
    assert not any(policy.GetInputPort(p).HasValue(policy_context) for p in PRIVILEGED)
    while context.get_time() < limit and not done(give, context):
        simulator.AdvanceTo(context.get_time() + 0.5)
    return give, context


def handed_over(give, context) -> bool:
    return give.monitor.results(context)["stages"]["handover"]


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

