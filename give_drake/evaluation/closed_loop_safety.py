"""Closed-loop safety runs: hostile policies and humans through the real diagram.

``ClosedLoopRig`` builds the GIVE diagram once (cameras off: MultibodyPlant with
PD actuation, ChunkSmootherSystem, SafetyFilterSystem, the human model) with a
``HostilePolicy`` as the policy backend and a ``HostileHuman`` as the
participant, and runs ``HostileCase``s on it, each from a fresh context, with a
``SafetyChecker`` sampling the plant at the filter's rate.
"""

from __future__ import annotations

import dataclasses as dc

from pydrake.systems.analysis import Simulator

from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.diagram.builder import MakeGiveDiagram
from give_drake.evaluation.hostile_cases import HostileCase, HostileHuman, HostilePolicy
from give_drake.evaluation.safety_checker import SafetyChecker, SafetyThresholds
from give_drake.scenario import load_scenario
from planning.safety import SafetyFilter
from planning.safety.spheres import ARM_SPHERES


def closed_loop_scenario(safety=None):
    """The default scenario, cameras off, optionally with another SafetyFilterConfig."""
    scenario = load_scenario(DEFAULT_SCENARIO)
    scenario.head_camera.enabled = scenario.wrist_camera.enabled = False
    if safety is not None:
        scenario.safety = safety
    return scenario


def misplaced_spheres(frame: str = "arm_link1") -> tuple:
    """A deliberately wrong sphere table: every sphere at the origin of the
    shoulder link ``frame`` (the filter then believes the arm never leaves the
    shoulder); a fixture for the checker's own tests."""
    return tuple(dc.replace(s, frame=frame, offset=(0.0, 0.0, 0.0)) for s in ARM_SPHERES)


class ClosedLoopRig:
    """One diagram (built once, ~5-15 s) for many cases.  ``spheres`` replaces
    the filter's sphere table (a fixture for a wrong model)."""

    def __init__(self, scenario=None, thresholds: SafetyThresholds | None = None,
                 spheres=None):
        scenario = scenario or closed_loop_scenario()
        self.policy = HostilePolicy()
        self.human = None

        def hostile_human(plant, human, s):
            self.human = HostileHuman(plant, human, s)
            return self.human

        self.give = MakeGiveDiagram(scenario, policy_backend=self.policy,
                                    human_actor_factory=hostile_human)
        self.dt = scenario.safety.dt
        self.checker = SafetyChecker(self.give.plant, thresholds, dt=self.dt)
        self._filter = self.give.system("safety_filter")
        self._scenario = scenario
        if spheres is not None:
            self.use_filter(scenario.safety, spheres)
        self._simulator = Simulator(self.give.diagram)

    def use_filter(self, config=None, spheres=ARM_SPHERES) -> None:
        """Give the SafetyFilterSystem a new filter (config, sphere table) for the
        next runs: fixtures (human rows off, a wrong sphere table) without a rebuild."""
        self._filter.filter = SafetyFilter(self._filter.filter.arm,
                                           config or self._scenario.safety, spheres)

    def run(self, case: HostileCase) -> dict:
        """Simulate ``case`` and return the checker's report (plus the case)."""
        self.policy.configure(case.policy, case.seed)
        self.human.set_path(case.human_waypoints, case.segment_duration)
        context = self.give.diagram.CreateDefaultContext()
        self._simulator.reset_context(context)
        self._simulator.Initialize()
        self.checker.reset()
        filter_context = self._filter.GetMyContextFromRoot(context)
        diagnostics_port = self._filter.GetOutputPort("diagnostics")
        steps = int(round(case.duration / self.dt))
        for k in range(1, steps + 1):
            self._simulator.AdvanceTo(k * self.dt)
            self.checker.sample(context, diagnostics_port.Eval(filter_context))
        return {"case": dc.asdict(case), **self.checker.report()}


def summarise(reports: list[dict]) -> dict:
    """Totals over many runs: steps, violations, active steps per constraint, extremes."""
    out = {"runs": len(reports), "steps": sum(r["steps"] for r in reports),
           "violations": {}, "filter_active_steps": {}}
    for r in reports:
        for group in ("violations", "filter_active_steps"):
            for k, n in r[group].items():
                out[group][k] = out[group].get(k, 0) + n
    out["total_violations"] = sum(out["violations"].values())
    for key in ("human_contact_not_approaching", "human_contact_approaching_at_braking_limit",
                "human_contact_approaching_pinched",
                "human_contact_fixed_body", "human_contact_arm_moving",
                "human_contact_arm_stopped", "pushed_acceleration_steps", "pushed_self_steps",
                "near_human_steps", "safe_stops"):
        out[key] = sum(r[key] for r in reports)
    for key in ("min_human_distance", "min_human_fixed_body_distance", "min_table_distance", "min_self_distance",
                "min_self_own_arm_distance", "min_self_shoulder_distance",
                "min_self_elbow_wrist_distance", "min_position_margin"):
        out[key] = min(r[key] for r in reports)
    for key in ("max_speed_ratio", "max_acceleration", "max_approaching_contact_force"):
        out[key] = max(r[key] for r in reports)
    return out
