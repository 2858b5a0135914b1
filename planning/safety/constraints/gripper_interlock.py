"""Gripper interlock: a rule on the gripper command, not a QP row.

While an object is held, the gripper may open beyond its last commanded
width (a release) only when the held object's point (the TCP) is inside the
release funnel over a valid, open palm and at most ``release_max_height``
above it (the funnel's top is higher: its rows guide the descent, but a
fruit let go 25 cm up falls onto the hand); otherwise the last command is
kept, so the grip force stays.  Opening an empty gripper is always allowed.

No gripping a person: while part of the person is between the finger pads
(``planning.safety.jaws``), the gripper may open but not close; a closing
command is held at the wider of the last command and the measured width
(``limit_closing``), so the fingers stop where they are.

Holding: the robot is delivering, or the gripper is squeezing, i.e. the last
command is below the measured width by ``squeeze_tolerance`` while the
measured width is at least ``hold_width_min`` (an empty gripper closes fully).
"""


import numpy as np

from planning.safety.inputs import PalmState
from planning.safety.palm_funnel import ReleaseFunnel
from planning.safety.config import GripperInterlockConfig




def is_holding(last_command: float, measured: float, delivering: bool,
               config: GripperInterlockConfig) -> bool:
    squeezing = measured >= config.hold_width_min and last_command <= measured - config.squeeze_tolerance
    return bool(delivering or squeezing)


def in_release_zone(tcp: np.ndarray, palm: PalmState, funnel: ReleaseFunnel | None,
                    max_height: float = np.inf) -> bool:
    if funnel is None or not (palm.valid and palm.is_open) or not funnel.contains(tcp):
        return False
    return funnel.height_and_lateral(tcp)[0] <= max_height


class GripperInterlock:
    name = "gripper_interlock"

    def __init__(self, config: GripperInterlockConfig | None = None):
        self.config = config or GripperInterlockConfig()

    def apply(self, command: float, last_command: float, holding: bool,
              release_allowed: bool) -> tuple[float, bool]:
        """(width to send, blocked?) for a desired ``command`` width."""
        command = float(min(max(float(command), 0.0), self.config.max_width))
        opening = command > last_command + self.config.open_tolerance
        if self.config.enabled and holding and opening and not release_allowed:
            return float(last_command), True
        return command, False

    def limit_closing(self, command: float, last_command: float, measured: float,
                      person_in_jaws: bool) -> tuple[float, bool]:
        """(width to send, blocked?): ``command`` unless it closes the gripper while
        ``person_in_jaws``; then the fingers stop, max(last_command, measured)."""
        closing = command < last_command - self.config.open_tolerance
        if self.config.enabled and self.config.guard_jaws and person_in_jaws and closing:
            return float(max(last_command, measured)), True
        return float(command), False
