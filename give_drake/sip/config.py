"""Configuration of Semantic Intent Parsing (backend, timing, VLM endpoints)."""

from dataclasses import dataclass, field

from give_drake.hand_types import GESTURES

SIP_BACKENDS = ("rules", "openai", "gemini", "none")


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
    # OpenAI-compatible chat-completions server.
    openai_model: str = "gpt-4o-mini"
    base_url: str = "http://127.0.0.1:8000/v1"
    api_key_env: str = "OPENAI_API_KEY"     # empty: send no Authorization header
    # Google Gemini (google-genai client; the key is read from GEMINI_API_KEY only).
    gemini_model: str = "gemini-2.0-flash"
    gemini_base_url: str = ""               # empty: Google's default endpoint
    # Transport.
    timeout_s: float = 30.0
    max_retries: int = 2                    # retries after the first attempt
    retry_backoff_s: float = 0.5            # doubled after each retry
    image_format: str = "jpeg"              # jpeg | png (images sent to the VLM)
    jpeg_quality: int = 90
    max_output_tokens: int = 300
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
    for name in ("latency_s", "stable_time_s", "retry_backoff_s"):
        if getattr(config, name) < 0:
            raise ValueError(f"PromptConfig.{name} must be >= 0, got {getattr(config, name)}")
    for name in ("update_period_s", "timeout_s"):
        if getattr(config, name) <= 0:
            raise ValueError(f"PromptConfig.{name} must be > 0, got {getattr(config, name)}")
    unknown = [g for g in config.trigger_gestures if g not in GESTURES or g == "none"]
    if unknown:
        raise ValueError(f"PromptConfig.trigger_gestures must be from {GESTURES[:-1]}, "
                         f"got {unknown}")
    if config.max_retries < 0:
        raise ValueError(f"PromptConfig.max_retries must be >= 0, got {config.max_retries}")
