"""The scenario's ``perception`` section (dataclasses only; no torch, cv2 or Drake)."""

import dataclasses as dc
from pathlib import Path

from give_drake.common.paths import REPO_ROOT

# name -> "module:factory" of each hand backend; imported only when chosen.
BACKEND_FACTORIES = {
    "learned": "give_drake.perception.hand_gesture_system:LearnedBackend",
    "mediapipe": "give_drake.perception.hand_gesture_system:MediaPipeBackend",
    "oracle": "give_drake.perception.hand_gesture_system:OracleBackend",
}
BACKENDS = tuple(BACKEND_FACTORIES)


@dc.dataclass
class GestureThresholds:
    """Ramp ends of the extension and facing scores (see the module docstring)."""

    straight_lo: float = 0.50      # S0
    straight_hi: float = 0.75      # S1
    bend_lo_deg: float = 35.0      # B0: full score below
    bend_hi_deg: float = 70.0      # B1: zero score above
    reach_lo: float = 0.45         # R0
    reach_hi: float = 0.65         # R1
    facing_lo: float = -0.05       # F0
    facing_hi: float = 0.15        # F1


@dc.dataclass
class PerceptionConfig:
    """The scenario's ``perception`` section."""

    backend: str = "learned"                 # learned | mediapipe | oracle
    weights: str = "models/hand_net.pt"      # learned: relative to the repo root, or absolute
    detection_threshold: float = 0.3         # learned: detector centre score
    presence_threshold: float = 0.5          # learned: keypoint-net presence score
    tracking: bool = True                    # learned: crop from the previous keypoints
    refine_passes: int = 1                   # learned: re-crops after a detection
    recrop_shift: float = 0.25               # learned: re-crop a tracked hand that moved this far (x extent)
    recrop_scale: float = 1.33               # learned: ... or whose extent changed by this factor
    torch_threads: int = 1                   # learned: torch.set_num_threads at construction (0: leave)
    mediapipe_model_complexity: int = 1
    mediapipe_min_detection_confidence: float = 0.5
    mediapipe_min_tracking_confidence: float = 0.5
    oracle_noise_px: float = 2.0             # std of the Gaussian pixel noise
    oracle_keypoint_dropout: float = 0.0     # probability a keypoint is missing
    oracle_frame_dropout: float = 0.0        # probability the whole hand is missed
    oracle_seed: int = 0
    depth_window_px: int = 2
    depth_offset_m: float = 0.008
    update_period: float = 0.1               # s, the head camera's period
    update_offset: float = 0.005             # s after each camera tick
    gesture: GestureThresholds = dc.field(default_factory=GestureThresholds)

    def validate(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"PerceptionConfig.backend: unknown backend '{self.backend}' "
                             f"(known: {', '.join(BACKENDS)})")
        for name in ("oracle_keypoint_dropout", "oracle_frame_dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"PerceptionConfig.{name} must be in [0, 1], "
                                 f"got {getattr(self, name)}")
        if self.oracle_noise_px < 0:
            raise ValueError(f"PerceptionConfig.oracle_noise_px must be >= 0, "
                             f"got {self.oracle_noise_px}")
        if not self.update_period > 0 or self.update_offset < 0:
            raise ValueError("PerceptionConfig.update_period must be > 0 and "
                             "update_offset >= 0")
        if self.depth_window_px < 0 or self.refine_passes < 0 or not self.recrop_shift >= 0:
            raise ValueError("PerceptionConfig.depth_window_px, refine_passes and recrop_shift "
                             "must be >= 0")
        if not self.recrop_scale >= 1.0:
            raise ValueError(f"PerceptionConfig.recrop_scale must be >= 1, got {self.recrop_scale}")

    def weights_path(self) -> Path:
        path = Path(self.weights)
        return path if path.is_absolute() else REPO_ROOT / path
