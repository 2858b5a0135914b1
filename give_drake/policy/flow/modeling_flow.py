"""The flow-matching action-chunk policy (torch).

Inputs (a batch of observations):
  head    (B, h, w, 3) uint8   head image, raw or GIVE-augmented by variant
  wrist   (B, h', w', 3) uint8 right wrist image
  tokens  (B, L) int64         instruction word indices (``processor_flow``)
  state   (B, 14) float        observation.state
Output: a chunk of H actions (B, H, 10): right TCP x y z | rot6d | gripper width.

Z = MLP([CNN_head(head), CNN_wrist(wrist), E_text(tokens), norm(state)]).
Each CNN is a stack of stride-2 stages; its feature map is summarised by a
global average and a spatial soft-argmax per channel (expected image
coordinates under softmax(feature map)), which keeps *where* things are --
the ray's end, the gripper over a fruit.  The text encoder averages and
max-pools word embeddings.

Flow matching (paper eq. 3).  With a the normalised action chunk,
eps ~ N(0, I) and tau in [0, 1]::

    a_tau = tau a + (1 - tau) eps
    L = E || v_theta(a_tau, tau, Z) - (a - eps) ||^2

(a - eps = d a_tau / d tau, the straight path's velocity).  ``tau`` is drawn
uniformly (the paper) or from pi0's Beta schedule (``FlowPolicyConfig``).
Sampling integrates d a / d tau = v_theta(a, tau, Z) from a_0 = eps at tau = 0
to tau = 1 with N explicit Euler steps of 1/N; Z is computed once per chunk.

Normalisation: state and actions are standardised with the training data's
per-dimension mean and std (std floored at ``min_std``), stored as buffers so
they travel in the state dict; images are scaled to [-1, 1].
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from give_drake.policy.flow.configuration_flow import FlowPolicyConfig


def embedding_frequencies(dim: int) -> torch.Tensor:
    """w_k = 1000^(k / (dim/2 - 1)), k = 0 .. dim/2 - 1 (1 to 1000 rad per unit tau)."""
    half = dim // 2
    return 1000.0 ** (torch.arange(half, dtype=torch.float32) / max(half - 1, 1))


def sinusoidal_embedding(tau: torch.Tensor, dim: int,
                         freqs: torch.Tensor | None = None) -> torch.Tensor:
    """(B,) in [0, 1] -> (B, dim): [sin(w_k tau), cos(w_k tau)] (zero-padded to ``dim``)."""
    freqs = embedding_frequencies(dim) if freqs is None else freqs
    angles = tau.float()[:, None] * freqs.to(tau.device)[None, :]
    emb = torch.cat([torch.sin(angles), torch.cos(angles)], dim=1)
    return F.pad(emb, (0, dim - emb.shape[1]))


def _group_norm(channels: int) -> nn.GroupNorm:
    groups = math.gcd(channels, 8)
    return nn.GroupNorm(groups, channels)


class ConvEncoder(nn.Module):
    """Image -> feature vector: stride-2 conv stages, then [avg pool, soft-argmax]."""

    def __init__(self, widths: tuple[int, ...], out_dim: int, convs_per_stage: int = 1):
        super().__init__()
        layers, channels = [], 3
        for width in widths:
            for k in range(convs_per_stage):
                layers += [nn.Conv2d(channels, width, 3, stride=2 if k == 0 else 1, padding=1,
                                     bias=False), _group_norm(width), nn.SiLU()]
                channels = width
        self.trunk = nn.Sequential(*layers)
        self.out = nn.Linear(3 * channels, out_dim)

    def forward(self, image_uint8: torch.Tensor) -> torch.Tensor:
        x = image_uint8.permute(0, 3, 1, 2).float() * (2.0 / 255.0) - 1.0
        f = self.trunk(x)
        return self.out(torch.cat([f.mean(dim=(2, 3)), spatial_soft_argmax(f)], dim=1))


def spatial_soft_argmax(features: torch.Tensor) -> torch.Tensor:
    """(B, C, h, w) -> (B, 2C): per channel E[x], E[y] under softmax over the
    h*w positions, coordinates in [-1, 1]."""
    b, c, h, w = features.shape
    weights = torch.softmax(features.reshape(b, c, h * w), dim=-1).reshape(b, c, h, w)
    ys = torch.linspace(-1.0, 1.0, h, device=features.device)
    xs = torch.linspace(-1.0, 1.0, w, device=features.device)
    ex = (weights.sum(dim=2) * xs).sum(dim=-1)
    ey = (weights.sum(dim=3) * ys).sum(dim=-1)
    return torch.cat([ex, ey], dim=1)


class InstructionEncoder(nn.Module):
    """Word indices -> feature: [masked mean, masked max] of embeddings, then linear."""

    def __init__(self, vocab_size: int, dim: int, out_dim: int):
        super().__init__()
        self.embedding = nn.Embedding(vocab_size, dim, padding_idx=0)
        self.out = nn.Linear(2 * dim, out_dim)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        e = self.embedding(tokens)                                 # (B, L, D)
        mask = (tokens != 0).unsqueeze(-1).float()
        count = mask.sum(dim=1).clamp(min=1.0)
        mean = (e * mask).sum(dim=1) / count
        maxed = e.masked_fill(mask == 0, -1e4).max(dim=1).values
        maxed = torch.where(count > 0.5, maxed, torch.zeros_like(maxed))
        return self.out(torch.cat([mean, maxed], dim=1))


class FiLMBlock(nn.Module):
    """h + W2 SiLU(W1 (LN(h + t) (1 + s) + b)): t the tau features, (s, b) from Z."""

    def __init__(self, width: int):
        super().__init__()
        self.norm = nn.LayerNorm(width, elementwise_affine=False)
        self.fc1 = nn.Linear(width, width)
        self.fc2 = nn.Linear(width, width)
        nn.init.zeros_(self.fc2.weight)
        nn.init.zeros_(self.fc2.bias)

    def forward(self, h: torch.Tensor, t: torch.Tensor, scale: torch.Tensor,
                shift: torch.Tensor) -> torch.Tensor:
        x = self.norm(h + t) * (1.0 + scale) + shift
        return h + self.fc2(F.silu(self.fc1(x)))


class FlowMatchingHead(nn.Module):
    """v_theta(a_tau, tau, Z) over a flattened chunk, with the loss and the sampler.

    Works on *normalised* actions (B, H, A) and any context vector Z (B, C).
    Z sets each block's FiLM scale and shift (computed once per chunk: Z does
    not change during sampling); tau enters as features added before each block.
    """

    def __init__(self, horizon: int, action_dim: int, cond_dim: int, hidden: int = 512,
                 blocks: int = 3, time_dim: int = 64, tau_schedule: str = "uniform",
                 beta_alpha: float = 1.5, beta_beta: float = 1.0, tau_max: float = 0.999):
        super().__init__()
        self.horizon, self.action_dim, self.time_dim = horizon, action_dim, time_dim
        self.tau_schedule = tau_schedule
        self.beta_alpha, self.beta_beta, self.tau_max = beta_alpha, beta_beta, tau_max
        flat = horizon * action_dim
        self.inp = nn.Linear(flat, hidden)
        self.time = nn.Sequential(nn.Linear(time_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden))
        self.film = nn.Sequential(nn.Linear(cond_dim, hidden), nn.SiLU(),
                                  nn.Linear(hidden, 2 * blocks * hidden))
        self.blocks = nn.ModuleList(FiLMBlock(hidden) for _ in range(blocks))
        self.out_norm = nn.LayerNorm(hidden)
        self.out = nn.Linear(hidden, flat)
        self.register_buffer("freqs", embedding_frequencies(time_dim), persistent=False)

    def condition(self, z: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per block (scale, shift) from Z."""
        parts = self.film(z).chunk(2 * len(self.blocks), dim=-1)
        return [(parts[2 * i], parts[2 * i + 1]) for i in range(len(self.blocks))]

    def velocity(self, a_tau: torch.Tensor, tau: torch.Tensor, z: torch.Tensor,
                 film: list | None = None) -> torch.Tensor:
        b = a_tau.shape[0]
        film = film if film is not None else self.condition(z)
        t = self.time(sinusoidal_embedding(tau, self.time_dim, self.freqs))
        h = self.inp(a_tau.reshape(b, -1))
        for block, (scale, shift) in zip(self.blocks, film):
            h = block(h, t, scale, shift)
        return self.out(F.silu(self.out_norm(h))).reshape(b, self.horizon, self.action_dim)

    def sample_tau(self, batch: int, device, generator: torch.Generator | None = None):
        """tau ~ U[0, 1] (paper) or tau_max (1 - Beta(alpha, beta)) (pi0)."""
        if self.tau_schedule == "uniform":
            return torch.rand(batch, device=device, generator=generator)
        # Beta via two Gammas (torch's Beta takes no generator): u = X / (X + Y).
        x = _gamma(self.beta_alpha, batch, device, generator)
        y = _gamma(self.beta_beta, batch, device, generator)
        return self.tau_max * (1.0 - x / (x + y))

    def loss(self, actions: torch.Tensor, z: torch.Tensor,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """Eq. 3, mean over the batch and the H x A entries."""
        eps = torch.randn(actions.shape, device=actions.device, generator=generator)
        tau = self.sample_tau(actions.shape[0], actions.device, generator)
        t = tau[:, None, None]
        a_tau = t * actions + (1.0 - t) * eps
        return F.mse_loss(self.velocity(a_tau, tau, z), actions - eps)

    @torch.no_grad()
    def sample(self, z: torch.Tensor, steps: int, noise: torch.Tensor | None = None,
               generator: torch.Generator | None = None,
               noise_scale: float = 1.0) -> torch.Tensor:
        """Euler integration from a_0 = noise (default ``noise_scale`` eps) at tau = 0 to
        tau = 1 in ``steps`` steps."""
        b = z.shape[0]
        a = noise if noise is not None else noise_scale * torch.randn(
            (b, self.horizon, self.action_dim), device=z.device, generator=generator)
        dt = 1.0 / steps
        film = self.condition(z)
        for k in range(steps):
            tau = torch.full((b,), k * dt, device=z.device)
            a = a + dt * self.velocity(a, tau, z, film)
        return a


def _gamma(shape_k: float, batch: int, device, generator) -> torch.Tensor:
    """Gamma(k, 1) samples by Marsaglia-Tsang (k >= 1; k < 1 by the U^(1/k) boost),
    drawn in rounds with ``generator`` so training is reproducible."""
    boost = shape_k < 1.0
    k = shape_k + 1.0 if boost else shape_k
    d = k - 1.0 / 3.0
    c = 1.0 / math.sqrt(9.0 * d)
    out = torch.empty(batch, device=device)
    todo = torch.ones(batch, dtype=torch.bool, device=device)
    while bool(todo.any()):
        n = int(todo.sum())
        x = torch.randn(n, device=device, generator=generator)
        u = torch.rand(n, device=device, generator=generator)
        v = (1.0 + c * x) ** 3
        ok = (v > 0) & (torch.log(u.clamp(min=1e-12)) < 0.5 * x ** 2 + d - d * v
                        + d * torch.log(v.clamp(min=1e-12)))
        idx = todo.nonzero().squeeze(1)
        out[idx[ok]] = (d * v)[ok]
        todo[idx[ok]] = False
    if boost:
        out = out * torch.rand(batch, device=device, generator=generator) ** (1.0 / shape_k)
    return out


class FlowPolicy(nn.Module):
    """Encoders + flow-matching head, with the normalisation statistics as buffers.

    ``stats``: {"state_mean", "state_std", "action_mean", "action_std"} lists
    (14 and 10 values); ``vocab_size`` from the instruction vocabulary.
    """

    def __init__(self, config: FlowPolicyConfig, vocab_size: int, stats: dict | None = None):
        super().__init__()
        self.config = config
        c = config
        quarter = c.context_dim // 4
        self.head_encoder = ConvEncoder(tuple(c.head_widths), c.context_dim // 2,
                                        c.convs_per_stage)
        self.wrist_encoder = ConvEncoder(tuple(c.wrist_widths), quarter, c.convs_per_stage)
        self.text_encoder = InstructionEncoder(vocab_size, c.text_dim, quarter)
        fused = c.context_dim // 2 + 2 * quarter + c.state_dim
        self.fuse = nn.Sequential(nn.Linear(fused, c.context_dim), nn.SiLU(),
                                  nn.Linear(c.context_dim, c.context_dim), nn.SiLU())
        self.flow = FlowMatchingHead(c.horizon, c.action_dim, c.context_dim, c.head_hidden,
                                     c.head_blocks, c.time_dim, c.tau_schedule, c.beta_alpha,
                                     c.beta_beta, c.tau_max)
        stats = stats or {}
        for name, dim in (("state", c.state_dim), ("action", c.action_dim)):
            mean = torch.tensor(stats.get(f"{name}_mean", [0.0] * dim), dtype=torch.float32)
            std = torch.tensor(stats.get(f"{name}_std", [1.0] * dim), dtype=torch.float32)
            if mean.shape != (dim,) or std.shape != (dim,):
                raise ValueError(f"FlowPolicy stats: {name}_mean/{name}_std must have {dim} "
                                 f"values, got {tuple(mean.shape)} / {tuple(std.shape)}")
            self.register_buffer(f"{name}_mean", mean)
            self.register_buffer(f"{name}_std", std.clamp(min=c.min_std))

    def normalise_actions(self, actions: torch.Tensor) -> torch.Tensor:
        return (actions - self.action_mean) / self.action_std

    def unnormalise_actions(self, actions: torch.Tensor) -> torch.Tensor:
        return actions * self.action_std + self.action_mean

    def encode(self, head, wrist, tokens, state) -> torch.Tensor:
        """Z (B, context_dim)."""
        s = (state.float() - self.state_mean) / self.state_std
        return self.fuse(torch.cat([self.head_encoder(head), self.wrist_encoder(wrist),
                                    self.text_encoder(tokens), s], dim=1))

    def loss(self, batch: dict, generator: torch.Generator | None = None) -> torch.Tensor:
        z = self.encode(batch["head"], batch["wrist"], batch["tokens"], batch["state"])
        return self.flow.loss(self.normalise_actions(batch["actions"].float()), z, generator)

    @torch.no_grad()
    def sample(self, batch: dict, steps: int | None = None,
               generator: torch.Generator | None = None,
               noise_scale: float = 1.0) -> torch.Tensor:
        """(B, H, A) action chunks in the data's units.  ``noise_scale`` < 1 starts the
        integration from a_0 = s eps (a sampling temperature): nearer the conditional
        mean, so consecutive chunks jitter less (s = 0: deterministic)."""
        z = self.encode(batch["head"], batch["wrist"], batch["tokens"], batch["state"])
        a = self.flow.sample(z, steps or self.config.euler_steps, generator=generator,
                             noise_scale=noise_scale)
        return self.unnormalise_actions(a)
