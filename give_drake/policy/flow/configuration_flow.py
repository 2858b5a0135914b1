"""What a user sets for the flow-matching action-chunk policy (dataclasses only).

The network (``modeling_flow.py``) reads this; reading a config never imports
torch.  A variant (paper Table 3) only chooses the policy's *inputs*: how the
head image is drawn and which instruction text it reads; the architecture is
the same for every variant.

===============  ====================  ==============================
variant          head image overlay    instruction text
===============  ====================  ==============================
``baseline``     none (raw frame)      base instruction, whole task
``vgp_keypoints`` hand skeleton        base instruction
``vgp_ray``      skeleton + fixed-K    base instruction
``give``         skeleton + fixed-K    base + SIP tuple (after latency)
``give_adaptive`` skeleton + depth-    base + SIP tuple
                 adaptive ray
===============  ====================  ==============================

The overlay names are ``VgpConfig.mode`` values, so a run-time scenario draws
the augmented image a checkpoint was trained on by setting ``vgp.mode`` to the
variant's ``overlay``.
"""

from __future__ import annotations

import dataclasses as dc

TAU_SCHEDULES = ("uniform", "beta")


@dc.dataclass(frozen=True)
class FlowVariant:
    """The inputs of one ablation variant."""

    name: str
    overlay: str            # VgpConfig.mode: none | keypoints | ray | depth_adaptive
    instruction: str        # "base" | "sip"


VARIANTS: dict[str, FlowVariant] = {v.name: v for v in (
    FlowVariant("baseline", "none", "base"),
    FlowVariant("vgp_keypoints", "keypoints", "base"),
    FlowVariant("vgp_ray", "ray", "base"),
    FlowVariant("give", "ray", "sip"),
    FlowVariant("give_adaptive", "depth_adaptive", "sip"),
)}


@dc.dataclass
class FlowPolicyConfig:
    """Sizes of the network and of the flow-matching schedule.

    ``tau_schedule``: ``uniform`` is the paper's tau ~ U[0, 1] (eq. 3);
    ``beta`` is pi0's: u ~ Beta(beta_alpha, beta_beta), tau = tau_max (1 - u),
    which puts more training weight near the noise end (tau = 0).
    """

    variant: str = "give"
    head_size: tuple[int, int] = (96, 128)        # (height, width) of the head image input
    wrist_size: tuple[int, int] = (48, 64)        # (height, width) of the wrist image input
    head_widths: tuple[int, ...] = (16, 32, 64, 64)   # conv stage widths (each stage halves)
    wrist_widths: tuple[int, ...] = (16, 32, 32)
    convs_per_stage: int = 1                      # 3x3 convs per stage (the first strides 2)
    text_dim: int = 64                            # word embedding width
    max_words: int = 96                           # instruction tokens kept (SIP texts: <= 75 words)
    state_dim: int = 14                           # observation.state (R1-Lite openpi order)
    context_dim: int = 256                        # Z, the fused observation
    horizon: int = 16                             # H actions per chunk
    action_dim: int = 10                          # x y z | rot6d | gripper width
    head_hidden: int = 256                        # velocity network width
    head_blocks: int = 3                          # residual blocks of the velocity network
    time_dim: int = 64                            # sinusoidal embedding of tau
    euler_steps: int = 10                         # N integration steps at inference
    tau_schedule: str = "uniform"
    beta_alpha: float = 1.5
    beta_beta: float = 1.0
    tau_max: float = 0.999
    min_std: float = 1e-2                         # floor on normalisation std (units of the data)
    # The head images' target mark (VgpConfig.target_mark_hold_s, prompt/target_mark.py;
    # the other mark settings at their defaults): 0 off, as in the paper.
    target_mark_hold_s: float = 0.0

    def __post_init__(self):
        validate_config(self)

    @property
    def variant_inputs(self) -> FlowVariant:
        return VARIANTS[self.variant]


def validate_config(config: FlowPolicyConfig) -> None:
    """Raise ValueError naming the field and the value that is wrong."""
    if config.variant not in VARIANTS:
        raise ValueError(f"FlowPolicyConfig.variant must be one of {', '.join(VARIANTS)}, "
                         f"got '{config.variant}'")
    if config.tau_schedule not in TAU_SCHEDULES:
        raise ValueError(f"FlowPolicyConfig.tau_schedule must be one of "
                         f"{', '.join(TAU_SCHEDULES)}, got '{config.tau_schedule}'")
    for name in ("horizon", "action_dim", "euler_steps", "state_dim", "context_dim",
                 "head_hidden", "head_blocks", "convs_per_stage", "time_dim", "text_dim", "max_words"):
        if int(getattr(config, name)) < 1:
            raise ValueError(f"FlowPolicyConfig.{name} must be >= 1, got {getattr(config, name)}")
    for name in ("head_size", "wrist_size"):
        size = tuple(getattr(config, name))
        if len(size) != 2 or min(size) < 8:
            raise ValueError(f"FlowPolicyConfig.{name} must be (height, width) >= 8 px, "
                             f"got {size}")
    if not 0.0 < config.tau_max <= 1.0:
        raise ValueError(f"FlowPolicyConfig.tau_max must be in (0, 1], got {config.tau_max}")
    if config.min_std <= 0:
        raise ValueError(f"FlowPolicyConfig.min_std must be > 0, got {config.min_std}")
    if not config.target_mark_hold_s >= 0:
        raise ValueError(f"FlowPolicyConfig.target_mark_hold_s must be >= 0 (0: off), "
                         f"got {config.target_mark_hold_s}")


def config_to_dict(config: FlowPolicyConfig) -> dict:
    """Plain types only (lists, numbers, strings): what a checkpoint stores."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dc.asdict(config).items()}


def config_from_dict(values: dict) -> FlowPolicyConfig:
    known = {f.name: f for f in dc.fields(FlowPolicyConfig)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"FlowPolicyConfig: unknown field(s) {', '.join(unknown)}")
    fixed = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    return FlowPolicyConfig(**fixed)
