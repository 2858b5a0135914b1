"""One trial of the experiment protocol, as data, and the function that runs it.

A ``TrialSpec`` names what varies between the paper's trials -- setting
(scenario file), target object, the location it sits at, participant, policy,
seed -- and ``trial_scenario`` turns it into a Scenario: the target goes to its
location and the two other fruits fill the remaining locations in a fixed order.

``run_trial(spec, out_dir=None)`` simulates it and returns the episode record
(the same dict ``python -m give_drake.simulate`` writes to ``episode.json``);
with ``out_dir=None`` no media are written (sweeps), otherwise the run folder
gets the replay, video and keyframes too.  ``cameras=False`` skips rendering
(and with it perception and prompting): the privileged expert does not look
at the images, so its sweeps run several times faster without them.
"""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

from give_drake.paths import DIAGRAMS_DIR
from give_drake.scenario import FRUITS, ObjectPlacement, Scenario, ScenarioError, load_scenario

SETTING_FILES = {1: "handover.yaml", 2: "setting2.yaml"}


@dc.dataclass
class TrialSpec:
    setting: int = 1
    target: str = "peach"
    location: str = "A"
    participant: str = "seen"
    policy: str = "expert"
    seed: int = 0
    far_hand: bool = False
    scenario_file: str = ""            # overrides the setting's default file
    cameras: bool = True               # False: no rendering (privileged policies only)

    def key(self) -> str:
        """Stable identifier (used to resume interrupted sweeps)."""
        far = "-far" if self.far_hand else ""
        nocam = "" if self.cameras else "-nocam"
        return (f"s{self.setting}-{self.target}-{self.location}-{self.participant}"
                f"-{self.policy}{far}{nocam}-seed{self.seed}")


def trial_scenario(spec: TrialSpec) -> Scenario:
    path = Path(spec.scenario_file) if spec.scenario_file else DIAGRAMS_DIR / SETTING_FILES[spec.setting]
    scenario = load_scenario(path)
    if spec.target not in FRUITS:
        raise ScenarioError(f"trial {spec.key()}: unknown target '{spec.target}'")
    if spec.location not in scenario.locations:
        raise ScenarioError(f"trial {spec.key()}: unknown location '{spec.location}'")
    others = [f for f in FRUITS if f != spec.target]
    free = [loc for loc in sorted(scenario.locations) if loc != spec.location]
    scenario.objects = [ObjectPlacement(spec.target, spec.location)] + [
        ObjectPlacement(name, loc) for name, loc in zip(others, free)]
    scenario.target = spec.target
    scenario.setting = spec.setting
    scenario.random_seed = spec.seed
    scenario.human.participant = spec.participant
    scenario.human.far_hand = spec.far_hand
    scenario.human_actor.far_hand = spec.far_hand
    scenario.policy.backend = spec.policy
    scenario.head_camera.enabled = scenario.wrist_camera.enabled = spec.cameras
    return scenario


def run_trial(spec: TrialSpec, out_dir: Path | None = None,
              duration: float | None = None) -> dict:
    """Simulate ``spec`` (for ``duration`` s, default the scenario's)."""
    from give_drake.simulate import run_episode

    scenario = trial_scenario(spec)
    if duration:
        scenario.duration = duration
    record = run_episode(scenario, out_dir)
    record["trial"] = dc.asdict(spec)
    record["trial_key"] = spec.key()
    return record
