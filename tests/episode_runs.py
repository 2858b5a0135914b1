"""Whole-episode helpers for the integration tests of the non-privileged policies."""

from pydrake.systems.analysis import Simulator

from give_drake.diagram.builder import MakeGiveDiagram

PRIVILEGED = ("body_poses", "human_phase", "palm")


def run_until(scenario, done, limit: float):
    """Simulate in 0.5 s steps until ``done(give, context)`` or ``limit`` s; the policy's
    privileged ports must be unconnected."""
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
