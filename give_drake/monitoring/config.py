"""``MonitorConfig``: the EpisodeMonitor's thresholds (see give_drake/episode_monitor.py).

Kept apart from the monitor so the scenario schema can include it without an
import cycle (the monitor reads the scenario).  No ``from __future__ import
annotations`` needed either way: scenario loading resolves annotations.
"""

import dataclasses as dc


@dc.dataclass
class MonitorConfig:
    """Thresholds of the staged metrics (m, s, m/s); see the module docstring."""

    update_period: float = 0.02
    approach_radius: float = 0.05        # TCP to fruit centre: "approached" (Identify)
    close_width_drop: float = 0.01       # width below the widest seen: gripper closed
    grasp_lift_timeout: float = 4.0      # first close at the target -> lift, else grasp_miss
    lift_height: float = 0.05            # above the rest height (the paper's 5 cm)
    hold_radius: float = 0.06            # TCP to target centre while held
    hold_duration: float = 1.0           # lifted and held this long: Grasp
    drop_distance: float = 0.04          # target moved this far in the gripper, unreleased: drop
    react_motion_threshold: float = 0.05  # TCP closer to the palm by this: started moving
    react_time_bound: float = 5.0        # after the palm became visible (or Grasp, if later)
    release_width_increase: float = 0.015  # opening beyond the narrowest hold width
    release_onset_width: float = 0.002   # fingers parting: beyond the hold's jitter (< 0.3 mm)
    release_slip_window: float = 0.3     # s: a slip this soon after the fingers closed again is still the release
    release_zone_radius: float = 0.08    # release zone: cylinder over the palm centre
    release_zone_min_height: float = 0.0   # fruit centre above the palm surface
    release_zone_max_height: float = 0.15
    palm_footprint_radius: float = 0.06  # resting: fruit centre within this of the palm axis
    rest_min_height: float = -0.01
    rest_max_height: float = 0.08
    rest_max_speed: float = 0.05
    rest_duration: float = 1.0
    signal_threshold: float = 0.5        # safety_stop / policy_error inputs
    tcp_frame: str = "right_gripper_tcp"
    robot_model: str = "r1_lite"
    human_model: str = "human"

    def validate(self) -> None:
        positive = ("update_period", "approach_radius", "close_width_drop", "grasp_lift_timeout",
                    "lift_height", "hold_radius", "hold_duration", "drop_distance",
                    "react_motion_threshold", "react_time_bound", "release_width_increase",
                    "release_onset_width", "release_slip_window",
                    "release_zone_radius", "palm_footprint_radius", "rest_max_speed",
                    "rest_duration")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"MonitorConfig.{name} must be > 0, got {value}")
        for low, high in (("release_zone_min_height", "release_zone_max_height"),
                          ("rest_min_height", "rest_max_height"),
                          ("release_onset_width", "release_width_increase")):
            if not getattr(self, low) < getattr(self, high):
                raise ValueError(f"MonitorConfig.{low} ({getattr(self, low)}) must be below "
                                 f"{high} ({getattr(self, high)})")
