"""``physics`` section: what a plant step costs, by contact model and step size.

The default scenario with the cameras off (physics, the expert, smoother,
safety filter, monitor, recorder) runs ``duration`` simulated seconds per
variant, timed by process CPU time; the variants run in turn, ``rounds``
times, and each keeps its fastest round (the machine is shared: the minimum
is the least disturbed).  How that time splits between the plant step, the
monitor and the recorder is the ``profile`` section's cameras-off profile.

Variants change only the plant (``plant.contact_model``, ``time_step``);
this measures cost, not whether the grasp still works (the grasp-physics
tests and the expert's paper protocol judge that).
"""

from __future__ import annotations

import time

from give_drake.common.paths import DEFAULT_SCENARIO

VARIANTS = {
    "hydroelastic_with_fallback, 5 ms (default)": {},
    "point, 5 ms": {"plant.contact_model": "point"},
    "hydroelastic_with_fallback, 2.5 ms": {"time_step": 0.0025},
    "hydroelastic_with_fallback, 10 ms": {"time_step": 0.01},
}


def _scenario(duration: float, overrides: dict):
    from give_drake.scenario import load_scenario

    settings = [f"{k}={v}" for k, v in overrides.items()]
    scenario = load_scenario(DEFAULT_SCENARIO, {"duration": duration}, settings)
    scenario.head_camera.enabled = scenario.wrist_camera.enabled = False
    return scenario


def _episode(duration: float, overrides: dict):
    from pydrake.systems.analysis import Simulator

    from give_drake.diagram.builder import MakeGiveDiagram

    scenario = _scenario(duration, overrides)
    give = MakeGiveDiagram(scenario)
    simulator = Simulator(give.diagram)
    simulator.Initialize()
    start = time.process_time()
    simulator.AdvanceTo(duration)
    cpu = time.process_time() - start
    return give, cpu, round(duration / scenario.time_step)


def run_all(duration: float = 10.0, rounds: int = 2) -> dict:
    """Per variant: CPU s for ``duration`` s, CPU per plant step, real-time factor by CPU."""
    best = {}
    for _ in range(rounds):
        for name, overrides in VARIANTS.items():
            _, cpu, steps = _episode(duration, overrides)
            if name not in best or cpu < best[name][0]:
                best[name] = (cpu, steps)
    return {name: {"cpu_s": cpu, "cpu_per_step_ms": 1e3 * cpu / steps,
                   "cpu_real_time_factor": duration / cpu}
            for name, (cpu, steps) in best.items()}
