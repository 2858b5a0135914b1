"""Configuration of the ``openpi`` policy backend and of ``serve_policy`` (dataclasses only).

The defaults follow the R1-Lite convention of public openpi fine-tuning configs
(``shared/reference/r1_lite_facts.yaml``, ``openpi_r1_lite_convention``): state 14
(left arm 6, left gripper, right arm 6, right gripper; grippers as widths in m),
actions 17 (those 14 + chassis 3), images ``base_0_rgb`` (head, the GIVE-augmented
image), ``left_wrist_0_rgb``, ``right_wrist_0_rgb`` at 240 x 424 HWC uint8, and
``prompt`` (the GIVE instruction), sent ALOHA-style as ``{"images": {...}, "state",
"prompt"}`` (``images_key: ""`` puts the image keys at the top level, DROID-style).
The station moves only the right arm, so only the right-arm and right-gripper
columns of an action are executed.

GIVE extras (``give_extras``): the raw head RGB-D frame, the head camera pose, the
hand observation and the VGP ray, under ``give/`` keys beside the convention's
(convention.py lists them).  ``auto`` sends them only to a server whose metadata
asks for them (``"give_extras": true``: ``serve_policy`` serving a backend that
reads them, e.g. ``grounded``); a real openpi server does not ask, so it gets the
plain convention.  ``always`` / ``never`` override the metadata.
"""

from __future__ import annotations

import dataclasses as dc

ACTION_SPACES = ("joint_absolute", "joint_delta", "tcp")
IMAGE_LAYOUTS = ("HWC", "CHW")
IMAGE_SOURCES = ("head", "right_wrist", "left_wrist")
GIVE_EXTRAS_MODES = ("auto", "always", "never")
R1_LITE_IMAGES = {"base_0_rgb": "head", "left_wrist_0_rgb": "left_wrist",
                  "right_wrist_0_rgb": "right_wrist"}


@dc.dataclass
class OpenpiConfig:
    # Where the policy server listens and how long to wait for it.
    host: str = "127.0.0.1"
    port: int = 8000
    api_key_env: str = ""              # name of the environment variable holding the key
    connect_timeout_s: float = 2.0     # one connection attempt (TCP + handshake + metadata)
    reply_timeout_s: float = 2.0       # one infer round trip
    reconnect_attempts: int = 2        # after a lost connection, before the backend fails
    reconnect_backoff_s: float = 0.2   # first wait; doubles each attempt
    # Policy schedule: a new request once this many chunk steps have been executed.
    steps_per_chunk: int = 5
    # Observation mapping.  openpi image key -> source; empty means R1_LITE_IMAGES (an empty default, because
    # Drake's YAML loader merges a file's map into a non-empty default instead of replacing it).
    images: dict[str, str] = dc.field(default_factory=dict)
    image_size_hw: list[int] = dc.field(default_factory=lambda: [240, 424])
    image_layout: str = "HWC"
    images_key: str = "images"              # images nested under this key; "" puts them at the top
    state_key: str = "state"
    prompt_key: str = "prompt"
    time_key: str = "give_drake/sim_time"    # extra key with the simulation time; "" to omit
    give_extras: str = "auto"                # auto (when the server's metadata asks) | always | never
    # Action mapping.
    actions_key: str = "actions"
    action_space: str = "joint_absolute"     # joint_absolute | joint_delta | tcp
    action_dim: int = 17                     # joint spaces; tcp rows are 8, 10 or 13 wide
    right_arm_columns: list[int] = dc.field(default_factory=lambda: [7, 8, 9, 10, 11, 12])
    right_gripper_column: int = 13
    joint_limit_tolerance: float = 0.05      # rad past the URDF limits before a reply is refused
    # Server side (serve_policy): how an ActionChunk becomes joint actions.
    serve_horizon: int = 0                   # rows per reply; 0: the backend's horizon

    def image_sources(self) -> dict[str, str]:
        """openpi image key -> source (head, right_wrist, left_wrist)."""
        return dict(self.images or R1_LITE_IMAGES)

    def validation_error(self) -> str | None:
        """One-line description of the first invalid field, or None."""
        checks = [
            (self.action_space in ACTION_SPACES,
             f"action_space: '{self.action_space}' is not one of {', '.join(ACTION_SPACES)}"),
            (self.give_extras in GIVE_EXTRAS_MODES,
             f"give_extras: '{self.give_extras}' is not one of {', '.join(GIVE_EXTRAS_MODES)}"),
            (self.image_layout in IMAGE_LAYOUTS,
             f"image_layout: '{self.image_layout}' is not one of {', '.join(IMAGE_LAYOUTS)}"),
            (all(v in IMAGE_SOURCES for v in self.image_sources().values()),
             f"images: sources {sorted(self.image_sources().values())} must be among "
             f"{', '.join(IMAGE_SOURCES)}"),
            (len(self.image_size_hw) == 2 and all(int(n) > 0 for n in self.image_size_hw),
             f"image_size_hw: {self.image_size_hw} must be two positive ints"),
            (0 < self.port < 65536, f"port: {self.port} is not a TCP port"),
            (self.connect_timeout_s > 0, f"connect_timeout_s: {self.connect_timeout_s} must be > 0"),
            (self.reply_timeout_s > 0, f"reply_timeout_s: {self.reply_timeout_s} must be > 0"),
            (self.reconnect_attempts >= 0, f"reconnect_attempts: {self.reconnect_attempts} must be >= 0"),
            (self.steps_per_chunk >= 1, f"steps_per_chunk: {self.steps_per_chunk} must be >= 1"),
            (len(self.right_arm_columns) == 6,
             f"right_arm_columns: {self.right_arm_columns} must name 6 columns"),
            (all(0 <= c < self.action_dim for c in [*self.right_arm_columns, self.right_gripper_column])
             or self.action_space == "tcp",
             f"right_arm_columns/right_gripper_column must be < action_dim {self.action_dim}"),
        ]
        return next((message for ok, message in checks if not ok), None)
