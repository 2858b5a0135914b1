"""Scenario files' dataclasses: the schema behind ``diagrams/*.yaml``.

A scenario says where everything is and how the episode runs: seed, setting,
table, fruit placements (named table locations A, B, C or explicit poses), the
target, the participant and the human's pointing / handover positions, cameras,
the simulation step and duration, and one section per subsystem (perception,
vgp, prompt, policy, expert, smoother, safety, monitor), each the config
dataclass of the subpackage that reads it.

This module and the config modules it imports hold dataclasses only, so
reading a scenario loads no Drake systems, torch, OpenCV, OSQP or TOPP-RA.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the field
# types at run time and needs them as real types, not strings.
import dataclasses as dc

from give_drake.monitoring.config import MonitorConfig
from give_drake.perception.config import PerceptionConfig
from give_drake.policy.config import ExpertConfig, GroundedConfig, PolicyConfig
from give_drake.prompt.config import PromptConfig, VgpConfig
from give_drake.station.config import HumanActorConfig, PlantConfig
from planning.config import ChunkSmootherConfig
from planning.safety.config import SafetyFilterConfig


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names file, field and value."""


@dc.dataclass
class TableConfig:
    height: float = 0.72                 # table top above the floor (m)
    center_xy: list[float] = dc.field(default_factory=lambda: [0.82, -0.10])
    size_xy: list[float] = dc.field(default_factory=lambda: [0.60, 1.20])
    thickness: float = 0.04


@dc.dataclass
class ObjectPlacement:
    """One fruit on the table: at a named location, or at an explicit x, y."""

    name: str = "peach"
    location: str = ""                   # "A", "B", "C", or "" with xy given
    xy: list[float] = dc.field(default_factory=list)
    yaw: float = 0.0                     # rotation about world z (rad)


@dc.dataclass
class HumanConfig:
    participant: str = "seen"            # a name from participants_file
    participants_file: str = "participants.yaml"   # relative to diagrams/
    pointing_hand_position: list[float] = dc.field(default_factory=lambda: [1.10, -0.15, 1.00])
    handover_palm_position: list[float] = dc.field(default_factory=lambda: [0.92, -0.30, 0.94])
    far_hand: bool = False


@dc.dataclass
class CameraConfig:
    width: int = 640
    height: int = 480
    fov_y_deg: float = 73.51
    rate_hz: float = 10.0
    near: float = 0.05
    far: float = 5.0
    enabled: bool = True
    # Render only when a system reads the image (the wrist camera: a policy that
    # looks at it; the head camera is always read by perception).  Recorders of
    # every image (dataset collection) set this false.
    only_when_consumed: bool = True
    label_image: bool = False            # render the label image too (tests, datasets)
    # Head camera: render depth only at the frames that read it (after a
    # pointing frame, for the depth-adaptive ray); false renders it every frame
    # (dataset collection; the grounded policy always gets it).
    depth_on_demand: bool = True


def _default_locations() -> dict[str, list[float]]:
    return {"A": [0.68, 0.02], "B": [0.72, -0.20], "C": [0.68, -0.42]}


def _default_objects() -> list[ObjectPlacement]:
    return [ObjectPlacement("peach", "A"), ObjectPlacement("mango", "B"),
            ObjectPlacement("carrot", "C")]


@dc.dataclass
class Scenario:
    random_seed: int = 0
    setting: int = 1
    table: TableConfig = dc.field(default_factory=TableConfig)
    locations: dict[str, list[float]] = dc.field(default_factory=_default_locations)
    objects: list[ObjectPlacement] = dc.field(default_factory=_default_objects)
    target: str = "peach"
    human: HumanConfig = dc.field(default_factory=HumanConfig)
    human_actor: HumanActorConfig = dc.field(default_factory=HumanActorConfig)
    perception: PerceptionConfig = dc.field(default_factory=PerceptionConfig)
    vgp: VgpConfig = dc.field(default_factory=VgpConfig)
    prompt: PromptConfig = dc.field(default_factory=PromptConfig)
    policy: PolicyConfig = dc.field(default_factory=PolicyConfig)
    expert: ExpertConfig = dc.field(default_factory=ExpertConfig)
    grounded: GroundedConfig = dc.field(default_factory=GroundedConfig)
    smoother: ChunkSmootherConfig = dc.field(default_factory=ChunkSmootherConfig)
    safety: SafetyFilterConfig = dc.field(default_factory=SafetyFilterConfig)
    monitor: MonitorConfig = dc.field(default_factory=MonitorConfig)
    head_camera: CameraConfig = dc.field(default_factory=CameraConfig)
    wrist_camera: CameraConfig = dc.field(
        default_factory=lambda: CameraConfig(width=320, height=240, fov_y_deg=58.0))
    time_step: float = 0.005
    plant: PlantConfig = dc.field(default_factory=PlantConfig)
    duration: float = 20.0
    # End the episode this long after the handover completed (the fruit rested on
    # the palm): nothing later changes the stages, so sweeps stop paying for idle
    # seconds.  Negative: always run the whole duration.
    end_after_handover_s: float = 1.0
    control_period: float = 0.01

    def object_xy(self, placement) -> list:
        return list(placement.xy) if placement.xy else list(self.locations[placement.location])

    def target_placement(self):
        return next(p for p in self.objects if p.name == self.target)
