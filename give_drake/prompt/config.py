"""Configuration of Semantic Intent Parsing (backend, timing, VLM endpoints)."""

import math
from dataclasses import dataclass, field

from give_drake.common.hand_types import GESTURES

# name -> "module:factory" (config, **options) -> SipBackend; imported only when chosen.
SIP_BACKEND_FACTORIES = {
    "rules": "give_drake.prompt.sip_backends:make_rules_backend",
    "openai": "give_drake.prompt.openai_backend:OpenAIBackend",
    "gemini": "give_drake.prompt.gemini_backend:GeminiBackend",
    "none": "give_drake.prompt.sip_backends:make_none_backend",
}
SIP_BACKENDS = tuple(SIP_BACKEND_FACTORIES)
SIP_FALLBACKS = ("rules", "none")
GEMINI_THINKING_LEVELS = ("minimal", "low", "medium", "high")
DEFAULT_OPENAI_MODEL = "gpt-5.4-mini"        # for the OpenAI API; a local server names its own
OPENAI_API_URL = "https://api.openai.com/v1"


# No "from __future__ import annotations" here: yaml_load_typed needs the real types.
@dataclass
class PromptConfig:
    """SIP settings.  API keys are never stored here, only the names of the
    environment variables that hold them."""

    backend: str = "rules"                  # rules | openai | gemini | none
    # Simulated VLM latency: a reply becomes visible this long (simulated time)
    # after the query, and not before the real query has finished (paper: 4.65 s).
    latency_s: float = 4.65
    stable_time_s: float = 1.0              # gesture must hold this long to trigger
    update_period_s: float = 0.05           # how often the gesture is checked
    # Stable gestures that start a phase (one query each); "none" never does.
    trigger_gestures: list[str] = field(default_factory=lambda: ["pointing", "open_palm", "other"])
    base_instruction: str = ("Pick up the target object the human points at, then hand it "
                             "over above the human's open palm.")
    # A phase whose reply fails (backend error, unparsable) is queried once more
    # after ``retry_backoff_s``; if that fails too, ``fallback`` answers it:
    # "rules" (the offline reading of the same request) or "none" (the previous
    # phase's S stays in force).
    reply_retries: int = 1
    fallback: str = "rules"                 # rules | none
    # OpenAI-compatible chat-completions server.  Empty base_url: the
    # OPENAI_BASE_URL environment variable, else the OpenAI API.  Empty
    # openai_model: DEFAULT_OPENAI_MODEL on the OpenAI API, else the model the
    # server lists first under GET {base_url}/models.
    openai_model: str = ""
    base_url: str = ""
    api_key_env: str = "OPENAI_API_KEY"     # empty: send no Authorization header
    # Google Gemini (google-genai client; the key is read from GEMINI_API_KEY only).
    # Gemini 3 models take a thinking level; 2.5 models a token budget (used
    # when the level is empty; 0 turns thinking off).  Thinking tokens count
    # against max_output_tokens, which must leave room for the reply.
    gemini_model: str = "gemini-3.8-flash"
    gemini_thinking_level: str = "low"      # minimal | low | medium | high | "" (use the budget)
    gemini_thinking_budget: int = 512
    gemini_base_url: str = ""               # empty: Google's default endpoint
    # Transport.
    timeout_s: float = 30.0
    max_retries: int = 2                    # transport retries after the first attempt
    retry_backoff_s: float = 0.5            # doubled after each retry
    max_retry_after_s: float = 20.0         # a longer Retry-After ends the query at once
    image_format: str = "jpeg"              # jpeg | png (images sent to the VLM)
    jpeg_quality: int = 90
    max_output_tokens: int = 2048           # thinking/reasoning tokens + the reply
    temperature: float = 0.0

    def __post_init__(self):
        validate_prompt_config(self)


def validate_prompt_config(config: PromptConfig) -> None:
    if config.backend not in SIP_BACKENDS:
        raise ValueError(f"PromptConfig.backend must be one of {SIP_BACKENDS}, "
                         f"got {config.backend!r}")
    if config.image_format not in ("jpeg", "png"):
        raise ValueError(f"PromptConfig.image_format must be 'jpeg' or 'png', "
                         f"got {config.image_format!r}")
    for name in ("latency_s", "stable_time_s", "retry_backoff_s", "max_retry_after_s"):
        if getattr(config, name) < 0:
            raise ValueError(f"PromptConfig.{name} must be >= 0, got {getattr(config, name)}")
    for name in ("update_period_s", "timeout_s"):
        if getattr(config, name) <= 0:
            raise ValueError(f"PromptConfig.{name} must be > 0, got {getattr(config, name)}")
    unknown = [g for g in config.trigger_gestures if g not in GESTURES or g == "none"]
    if unknown:
        raise ValueError(f"PromptConfig.trigger_gestures must be from {GESTURES[:-1]}, "
                         f"got {unknown}")
    for name in ("max_retries", "reply_retries"):
        if getattr(config, name) < 0:
            raise ValueError(f"PromptConfig.{name} must be >= 0, got {getattr(config, name)}")
    if config.fallback not in SIP_FALLBACKS:
        raise ValueError(f"PromptConfig.fallback must be one of {SIP_FALLBACKS}, "
                         f"got {config.fallback!r}")
    _validate_output_tokens(config)


REPLY_TOKENS = 256          # room the three-field reply needs besides any thinking


def _validate_output_tokens(config: PromptConfig) -> None:
    level = config.gemini_thinking_level
    if level and level not in GEMINI_THINKING_LEVELS:
        raise ValueError(f"PromptConfig.gemini_thinking_level must be one of "
                         f"{GEMINI_THINKING_LEVELS} or '', got {level!r}")
    if config.max_output_tokens < REPLY_TOKENS:
        raise ValueError(f"PromptConfig.max_output_tokens must be >= {REPLY_TOKENS} (the "
                         f"reply's room), got {config.max_output_tokens}")
    budget = config.gemini_thinking_budget
    if not level and not 0 <= budget <= config.max_output_tokens - REPLY_TOKENS:
        raise ValueError(f"PromptConfig.gemini_thinking_budget must be in [0, "
                         f"max_output_tokens - {REPLY_TOKENS}] = "
                         f"[0, {config.max_output_tokens - REPLY_TOKENS}] to leave room for "
                         f"the reply, got {budget}")


VGP_MODES = ("none", "keypoints", "ray", "depth_adaptive")
TABLE_FRAMES = ("world", "camera", "none")


@dataclass
class VgpConfig:
    """How the visual prompt is drawn.  Colours are RGB, 0..255."""

    mode: str = "ray"                     # none | keypoints | ray | depth_adaptive
    # Extension factor K (paper eq. 1-2): the best fixed K on rendered pointing
    # scenes (`python -m give_drake.bench --only ray`: 3 locations x 3
    # participants, hit = within 15 px of the fruit; K=6 best at 33%, see
    # BENCHMARKS.md); the synthetic sweep (bench_prompt.sweep_extension_k) gave 7.
    extension_k: float = 6.0
    bone_color: list[int] = field(default_factory=lambda: [0, 255, 0])
    joint_color: list[int] = field(default_factory=lambda: [255, 0, 0])
    ray_color: list[int] = field(default_factory=lambda: [255, 0, 255])
    bone_thickness: int = 2
    joint_radius: int = 3
    ray_thickness: int = 3
    endpoint_marker_radius: int = 0       # 0: no circle at the ray's end
    min_keypoint_confidence: float = 0.0
    # Depth-adaptive ray.
    table_frame: str = "world"            # world | camera | none (no plane hit)
    table_point: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.72])
    table_normal: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.0])
    ray_max_length_m: float = 2.0
    ray_step_m: float = 0.005
    ray_start_offset_m: float = 0.03
    occlusion_margin_m: float = 0.02
    hand_exclusion_radius_m: float = 0.12
    depth_window_px: int = 3
    finger_inlier_tolerance_m: float = 0.015
    # Snap a scene hit to the pointed object's visible centre (see snap_to_object).
    object_snap: bool = True
    object_window_px: int = 60            # half size of the search window around the hit
    object_depth_step_m: float = 0.01     # depth continuity between neighbouring pixels
    object_min_height_m: float = 0.008    # above the table plane: part of an object
    # Target mark (prompt/target_mark.py, beyond the paper): a ring at the median end
    # of the latest pointing run, kept this long after its last ray; 0: off.
    target_mark_hold_s: float = 0.0
    target_mark_gap_s: float = 1.0        # a longer break in the rays starts a new run
    target_mark_min_rays: int = 3         # ends a run needs before it is marked
    target_mark_radius: int = 20          # px at the camera's resolution
    target_mark_thickness: int = 4

    def __post_init__(self):
        validate_config(self)


def validate_config(config: VgpConfig) -> None:
    if config.mode not in VGP_MODES:
        raise ValueError(f"VgpConfig.mode must be one of {VGP_MODES}, got {config.mode!r}")
    if config.table_frame not in TABLE_FRAMES:
        raise ValueError(f"VgpConfig.table_frame must be one of {TABLE_FRAMES}, "
                         f"got {config.table_frame!r}")
    for name in ("bone_color", "joint_color", "ray_color"):
        colour = getattr(config, name)
        if len(colour) != 3 or any(not 0 <= c <= 255 for c in colour):
            raise ValueError(f"VgpConfig.{name} must be 3 values in 0..255, got {colour}")
    if not math.isfinite(config.extension_k) or config.extension_k <= 1.0:
        raise ValueError(f"VgpConfig.extension_k must be > 1 (an extension), "
                         f"got {config.extension_k}")
    if config.ray_step_m <= 0 or config.ray_max_length_m <= 0:
        raise ValueError("VgpConfig.ray_step_m and ray_max_length_m must be > 0")
    if math.hypot(*config.table_normal) < 1e-9:
        raise ValueError("VgpConfig.table_normal must be non-zero")
    _validate_target_mark(config)


def _validate_target_mark(config: VgpConfig) -> None:
    if not config.target_mark_hold_s >= 0:
        raise ValueError(f"VgpConfig.target_mark_hold_s must be >= 0 (0: off), "
                         f"got {config.target_mark_hold_s}")
    if not config.target_mark_gap_s > 0:
        raise ValueError(f"VgpConfig.target_mark_gap_s must be > 0, got {config.target_mark_gap_s}")
    for name in ("target_mark_min_rays", "target_mark_radius", "target_mark_thickness"):
        if int(getattr(config, name)) < 1:
            raise ValueError(f"VgpConfig.{name} must be >= 1, got {getattr(config, name)}")
