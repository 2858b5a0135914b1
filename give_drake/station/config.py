"""Configuration of the station's human: the scripted actor and the participants (dataclasses only)."""

import dataclasses as dc
import math


@dc.dataclass
class HumanActorConfig:
    """Timings (s), tremor, aim error and pose shaping of the scripted human."""

    initial_relaxed_duration: float = 1.0
    onset_delay_jitter: float = 0.5          # U(0, jitter) added to the relaxed time
    raise_duration: float = 1.0
    point_hold_duration: float = 2.0         # the gesture system needs >= 1 s stable
    lower_duration: float = 1.0
    grasp_wait_duration: float = 8.0         # wait after lowering, robot_has_object unconnected
    grasp_wait_timeout: float = 40.0         # LOWERED time limit when it is connected
    handover_reaction_delay: float = 0.5     # after robot_has_object goes to 1
    reaction_delay_jitter: float = 0.3
    move_to_handover_duration: float = 1.5
    palm_hold_timeout: float = 15.0
    tremor_amplitude: float = 0.001          # m, per axis
    tremor_frequency: float = 2.0            # Hz (each axis drawn in 0.8..1.2 x this)
    aim_error_std_deg: float = 2.0
    far_hand: bool = False                   # point from further away (paper appendix C)
    far_hand_offset: list[float] = dc.field(default_factory=lambda: [0.45, 0.0, 0.15])
    relaxed_offset: list[float] = dc.field(default_factory=lambda: [0.08, 0.0, -0.12])
    relaxed_finger_direction: list[float] = dc.field(default_factory=lambda: [-1.0, 0.0, -0.5])
    pointing_palm_normal: list[float] = dc.field(default_factory=lambda: [0.0, -0.5, -1.0])
    handover_finger_direction: list[float] = dc.field(default_factory=lambda: [-1.0, 0.0, 0.0])
    update_period: float = 0.01

    def validate(self) -> None:
        positive = ("raise_duration", "point_hold_duration", "lower_duration",
                    "grasp_wait_duration", "grasp_wait_timeout", "move_to_handover_duration",
                    "palm_hold_timeout", "tremor_frequency", "update_period")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"HumanActorConfig.{name} must be > 0, got {getattr(self, name)}")
        nonnegative = ("initial_relaxed_duration", "onset_delay_jitter", "handover_reaction_delay",
                       "reaction_delay_jitter", "tremor_amplitude", "aim_error_std_deg")
        for name in nonnegative:
            if not getattr(self, name) >= 0:
                raise ValueError(f"HumanActorConfig.{name} must be >= 0, got {getattr(self, name)}")
        vectors = ("far_hand_offset", "relaxed_offset", "relaxed_finger_direction",
                   "pointing_palm_normal", "handover_finger_direction")
        for name in vectors:
            if len(getattr(self, name)) != 3:
                raise ValueError(f"HumanActorConfig.{name} must be [x, y, z]")
        for name in vectors[2:]:
            if math.hypot(*getattr(self, name)) < 1e-9:
                raise ValueError(f"HumanActorConfig.{name} must not be zero")


CONTACT_MODELS = ("hydroelastic_with_fallback", "hydroelastic", "point")
CONTACT_APPROXIMATIONS = ("sap", "similar", "lagged", "tamsi")


@dc.dataclass
class PlantConfig:
    """The plant's contact settings (Drake's MultibodyPlantConfig fields of the
    same names; the step is the scenario's ``time_step``)."""

    contact_model: str = "hydroelastic_with_fallback"
    discrete_contact_approximation: str = "sap"

    def validate(self) -> None:
        if self.contact_model not in CONTACT_MODELS:
            raise ValueError(f"contact_model must be one of {CONTACT_MODELS}, "
                             f"got '{self.contact_model}'")
        if self.discrete_contact_approximation not in CONTACT_APPROXIMATIONS:
            raise ValueError(f"discrete_contact_approximation must be one of "
                             f"{CONTACT_APPROXIMATIONS}, got '{self.discrete_contact_approximation}'")


SPLITS = ("seen", "unseen")
HAND_SCALE_RANGE = (0.7, 1.3)


@dc.dataclass
class Participant:
    """One person: hand size, skin tone and sleeve colour (RGBA in 0..1)."""

    name: str = "seen"
    split: str = "seen"                  # "seen" (in training data) or "unseen"
    hand_scale: float = 1.0              # multiplies every hand/forearm length
    skin_rgba: list[float] = dc.field(default_factory=lambda: [0.92, 0.76, 0.65, 1.0])
    sleeve_rgba: list[float] = dc.field(default_factory=lambda: [0.15, 0.30, 0.75, 1.0])

    def validate(self) -> None:
        if not self.name:
            raise ValueError("Participant.name must not be empty")
        if self.split not in SPLITS:
            raise ValueError(f"Participant '{self.name}': split must be one of {SPLITS}, "
                             f"got '{self.split}'")
        lo, hi = HAND_SCALE_RANGE
        if not lo <= self.hand_scale <= hi:
            raise ValueError(f"Participant '{self.name}': hand_scale {self.hand_scale} "
                             f"outside [{lo}, {hi}]")
        for label in ("skin_rgba", "sleeve_rgba"):
            rgba = getattr(self, label)
            if len(rgba) != 4 or not all(0.0 <= c <= 1.0 for c in rgba):
                raise ValueError(f"Participant '{self.name}': {label} must be 4 numbers "
                                 f"in [0, 1], got {rgba}")


@dc.dataclass
class ParticipantSet:
    """The YAML file's schema: ``participants: [ {name: ..., ...}, ... ]``."""

    participants: list[Participant] = dc.field(default_factory=list)
