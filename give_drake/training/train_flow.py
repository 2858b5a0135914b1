"""Train the flow policy on a collected dataset, into one run folder.

    OUT/checkpoint.pt    latest state: weights, optimizer, step, losses (resumable)
    OUT/policy.pt        the final weights alone (float32); policy_fp16.pt: float16
    OUT/weights_manifest.json  size and SHA-256 of both (``common.weights_manifest``)
    OUT/log.jsonl        every ``log_every`` steps: step, mean train loss since the last
                         line, val loss (every ``val_every`` steps, else null), wall s
    OUT/curve.png        training and validation loss against the step
    OUT/train.json       options, dataset size, episode split, wall time

Optimiser: AdamW, learning rate warmed up linearly over ``warmup`` steps then
cosine-decayed to 10 % at ``steps``::

    lr(s) = lr0 min(1, (s+1)/warmup) (0.1 + 0.9 (1 + cos(pi s / steps)) / 2)

so a resumed run continues the same schedule from its step.  Images get a
random shift of up to ``shift_px`` pixels (edge-padded), the same for the
whole batch row, in training only; the state gets Gaussian noise of
``state_noise`` times its std (``Trainer.noisy_state`` says why).  With
``cue_lead`` > 0 s the chunks of the frames that wait for a start while its cue
(pointing, open palm) is visible are the start's own (``flow_data``,
"Cue-aligned starts"), training and held-out alike.  With ``color_jitter`` > 0
the head images are recoloured per sample, the drawn overlay kept
(``color_jitter``), in training only.  Validation:
the eq. 3 loss on held-out episodes with a fixed noise seed (comparable
between validations).
"""

from __future__ import annotations

import dataclasses as dc
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from give_drake.common.weights_manifest import record_weights
from give_drake.policy.flow.checkpoint import load_policy, read_checkpoint, save_checkpoint
from give_drake.policy.flow.configuration_flow import (FlowPolicyConfig, config_from_dict,
                                                       config_to_dict)
from give_drake.policy.flow.modeling_flow import FlowPolicy
from give_drake.policy.flow.processor_flow import WordVocabulary
from give_drake.training.flow_data import (all_texts, check_dataset, dataset_stats, load_samples,
                                           split_episodes)

CHECKPOINT, FINAL, FINAL_FP16 = "checkpoint.pt", "policy.pt", "policy_fp16.pt"
# Options that runs from before they were recorded trained with (so those still resume).
OPTIONS_BEFORE_RECORDED = {"state_noise": 0.0, "cue_lead": 0.0, "color_jitter": 0.0}


class TrainError(ValueError):
    """Bad options or a run folder that does not fit them; one line."""


@dc.dataclass
class TrainOptions:
    dataset: Path | list[Path]    # one folder, or several trained on end to end
    out: Path
    variant: str = "give"
    steps: int = 3000
    device: str = "cpu"
    batch_size: int = 32
    lr: float = 3e-4
    weight_decay: float = 1e-4
    warmup: int = 100
    val_every: int = 250
    log_every: int = 50           # train-loss points on the curve
    val_batches: int = 8
    checkpoint_every: int = 250
    val_fraction: float = 0.1
    shift_px: int = 4
    state_noise: float = 0.0      # std of the state's training noise, in units of its std
    cue_lead: float = 0.0         # s of a start's wait relabelled with it (flow_data: cue-aligned)
    color_jitter: float = 0.0     # 0..1: head-image colour jitter, overlay kept (``color_jitter``)
    seed: int = 0
    threads: int = 0              # 0: torch's default
    quiet: bool = False

    @property
    def dataset_paths(self) -> list[Path]:
        if isinstance(self.dataset, (list, tuple)):
            return [Path(d) for d in self.dataset]
        return [Path(self.dataset)]

    def recorded(self) -> dict:
        """What must match when a run is resumed (one dataset: its folder, as before
        several could be given; several: the list)."""
        folders = [str(d.resolve()) for d in self.dataset_paths]
        return {"dataset": folders[0] if len(folders) == 1 else folders, "variant": self.variant,
                "batch_size": self.batch_size, "lr": self.lr, "seed": self.seed,
                "state_noise": self.state_noise, "cue_lead": self.cue_lead,
                "color_jitter": self.color_jitter}


def check_options(opts: TrainOptions) -> None:
    if opts.steps < 1:
        raise TrainError(f"--steps must be >= 1, got {opts.steps}")
    if opts.batch_size < 1:
        raise TrainError(f"--batch-size must be >= 1, got {opts.batch_size}")
    if not (opts.lr > 0 and math.isfinite(opts.lr)):
        raise TrainError(f"--lr must be a positive number, got {opts.lr}")
    if opts.device not in ("cpu", "cuda"):
        raise TrainError(f"--device must be cpu or cuda, got '{opts.device}'")
    if opts.device == "cuda" and not torch.cuda.is_available():
        raise TrainError("--device cuda: torch sees no CUDA device")
    if not opts.dataset_paths:
        raise TrainError("--dataset: give at least one folder")
    for folder in opts.dataset_paths:
        if not folder.is_dir():
            raise TrainError(f"--dataset {folder}: no such folder")
    if not (opts.state_noise >= 0 and math.isfinite(opts.state_noise)):
        raise TrainError(f"--state-noise must be a number >= 0, got {opts.state_noise}")
    if not (opts.cue_lead >= 0 and math.isfinite(opts.cue_lead)):
        raise TrainError(f"--cue-lead must be a number of seconds >= 0, got {opts.cue_lead}")
    if not 0.0 <= opts.color_jitter <= 1.0:
        raise TrainError(f"--color-jitter must be in [0, 1], got {opts.color_jitter}")
    if opts.val_every < 1 or opts.checkpoint_every < 1:
        raise TrainError("--val-every and --checkpoint-every must be >= 1")


def learning_rate(opts: TrainOptions, step: int) -> float:
    warm = min(1.0, (step + 1) / max(opts.warmup, 1))
    cosine = 0.5 * (1.0 + math.cos(math.pi * min(step, opts.steps) / opts.steps))
    return opts.lr * warm * (0.1 + 0.9 * cosine)


def random_shift(images: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """(B, H, W, 3) uint8, each row shifted by up to ``pad`` px (edge-padded)."""
    if pad <= 0:
        return images
    b, h, w, _ = images.shape
    x = images.permute(0, 3, 1, 2).float()
    x = F.pad(x, (pad, pad, pad, pad), mode="replicate")
    dx = torch.randint(0, 2 * pad + 1, (b,), generator=generator)
    dy = torch.randint(0, 2 * pad + 1, (b,), generator=generator)
    rows = torch.arange(h)[None, :] + dy[:, None]               # (B, H)
    cols = torch.arange(w)[None, :] + dx[:, None]               # (B, W)
    out = x[torch.arange(b)[:, None, None, None], torch.arange(3)[None, :, None, None],
            rows[:, None, :, None], cols[:, None, None, :]]
    return out.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous()


def jitter_matrices(angle: torch.Tensor, saturation: torch.Tensor,
                    brightness: torch.Tensor) -> torch.Tensor:
    """(B,) each -> (B, 3, 3) colour maps M = b (P + s (R - P)) on linear RGB.

    R is the rotation by ``angle`` about the grey axis u = (1, 1, 1)/sqrt 3 (Rodrigues:
    R = cos a I + sin a [u]x + (1 - cos a) u u^T), a hue rotation; P = u u^T projects on
    grey, so R - P turns the colour part only and s scales it (saturation); b scales
    all (brightness).  Greys stay grey; a = 2 pi / 3 takes red to green."""
    u = torch.full((3,), 1.0 / math.sqrt(3.0))
    cross = torch.tensor([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    grey = torch.outer(u, u)
    c, s_ = torch.cos(angle)[:, None, None], torch.sin(angle)[:, None, None]
    rotation = c * torch.eye(3) + s_ * cross + (1.0 - c) * grey
    return brightness[:, None, None] * (grey + saturation[:, None, None] * (rotation - grey))


def color_jitter(images: torch.Tensor, keep: torch.Tensor | None, strength: float,
                 generator: torch.Generator) -> torch.Tensor:
    """(B, H, W, 3) uint8, each image recoloured by ``jitter_matrices`` with a hue
    rotation of up to +-180 deg x strength, saturation x U[1 -+ strength/2] and
    brightness x U[1 -+ 0.3 strength]; pixels in ``keep`` (B, H, W), the drawn
    overlay, are left as drawn.  The demonstrations have one participant (one
    sleeve, one skin tone): without it the net reads the person, not the prompt."""
    if strength <= 0:
        return images
    b = images.shape[0]

    def spread(half_width: float) -> torch.Tensor:
        return (torch.rand(b, generator=generator) * 2.0 - 1.0) * half_width

    maps = jitter_matrices(spread(math.pi * strength), 1.0 + spread(0.5 * strength),
                           1.0 + spread(0.3 * strength))
    out = torch.einsum("bij,bhwj->bhwi", maps, images.float()).round().clamp(0, 255)
    out = out.to(torch.uint8)
    if keep is not None:
        out = torch.where(keep.to(images.device)[..., None], images, out)
    return out


class Trainer:
    """Holds the data, the model and the optimizer of one run."""

    def __init__(self, opts: TrainOptions, reader, config: FlowPolicyConfig | None = None):
        check_options(opts)
        self.opts = opts
        self.out = Path(opts.out)
        self.device = torch.device(opts.device)
        if opts.threads:
            torch.set_num_threads(opts.threads)
        resume = self.out / CHECKPOINT
        self.payload = read_checkpoint(resume) if resume.exists() else None
        self.config = self._config(config)
        self.reader = reader
        check_dataset(reader, self.config.variant_inputs.overlay, opts.cue_lead > 0)
        self.train_episodes, self.val_episodes = split_episodes(self.reader.num_episodes,
                                                                opts.val_fraction)
        self.base_instruction = self.reader.episodes[0].get("task", "")
        self.vocabulary = self._vocabulary()
        self.train_data = self._load(self.train_episodes)
        self.val_data = self._load(self.val_episodes) if self.val_episodes else None
        self.model = FlowPolicy(self.config, self.vocabulary.size,
                                dataset_stats(self.train_data)).to(self.device)
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=opts.lr,
                                           weight_decay=opts.weight_decay, foreach=True)
        self.step, self.history, self.wall_s = 0, [], 0.0
        if self.payload is not None:
            self._restore()
        self.generator = torch.Generator().manual_seed(opts.seed * 1_000_003 + self.step)
        self.rng = np.random.default_rng([opts.seed, self.step])

    def _config(self, config: FlowPolicyConfig | None) -> FlowPolicyConfig:
        if self.payload is None:
            config = config or FlowPolicyConfig()
            return dc.replace(config, variant=self.opts.variant)
        recorded = {**OPTIONS_BEFORE_RECORDED, **self.payload.get("training", {}).get("options", {})}
        for key, value in self.opts.recorded().items():
            if recorded.get(key) != value:
                raise TrainError(f"--out {self.out} holds a run with {key} = {recorded.get(key)}, "
                                 f"not {value}; use the same options or another --out")
        return config_from_dict(self.payload["config"])

    def _vocabulary(self) -> WordVocabulary:
        if self.payload is not None:
            return WordVocabulary(self.payload["vocabulary"])
        episodes = self.train_episodes + self.val_episodes
        texts = all_texts(self.reader, episodes, self.config.variant_inputs.instruction)
        return WordVocabulary.build(texts + [self.base_instruction])

    def _load(self, episodes: list[int]):
        from tqdm import tqdm

        bar = tqdm(total=len(episodes), desc="decoding episodes", disable=self.opts.quiet,
                   leave=False)
        samples = load_samples(self.reader, episodes, self.config, self.vocabulary,
                               progress=lambda e: bar.update(1),
                               cue_lead_frames=int(round(self.opts.cue_lead * self.reader.fps)))
        bar.close()
        return samples

    def _restore(self) -> None:
        payload = self.payload
        state = {k: v.float() if v.is_floating_point() else v for k, v in payload["model"].items()}
        self.model.load_state_dict(state)
        training = payload["training"]
        self.optimizer.load_state_dict(training["optimizer"])
        self.step = int(training["step"])
        self.history = list(training["history"])
        self.wall_s = float(training["wall_s"])

    # --- one step, validation, saving ---------------------------------------------

    def _to_device(self, batch: dict) -> dict:
        return {k: torch.from_numpy(np.ascontiguousarray(v)).to(self.device)
                for k, v in batch.items()}

    def train_step(self) -> float:
        index = self.rng.integers(0, len(self.train_data), self.opts.batch_size)
        batch = self._to_device(self.train_data.batch(index))
        head = color_jitter(batch["head"].cpu(), batch.pop("overlay", None),
                            self.opts.color_jitter, self.generator)
        batch["head"] = random_shift(head.cpu(), self.opts.shift_px, self.generator).to(self.device)
        batch["wrist"] = random_shift(batch["wrist"].cpu(), self.opts.shift_px,
                                      self.generator).to(self.device)
        batch["state"] = self.noisy_state(batch["state"])
        for group in self.optimizer.param_groups:
            group["lr"] = learning_rate(self.opts, self.step)
        self.model.train()
        loss = self.model.loss(batch, self._device_generator())
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), 1.0)
        self.optimizer.step()
        self.step += 1
        return float(loss.item())

    def noisy_state(self, state: torch.Tensor) -> torch.Tensor:
        """state + state_noise * std * N(0, I): the demonstrator holds still for seconds,
        where the action equals the measured pose, so a net that may read the exact state
        learns to copy it, and closed loop its small errors random-walk the arm."""
        if self.opts.state_noise <= 0:
            return state
        noise = torch.randn(state.shape, generator=self.generator).to(self.device)
        return state.float() + self.opts.state_noise * self.model.state_std * noise

    def _device_generator(self):
        if self.device.type == "cpu":
            return self.generator
        return None                     # CUDA draws from the global CUDA generator

    @torch.no_grad()
    def validation_loss(self) -> float | None:
        if self.val_data is None:
            return None
        self.model.eval()
        generator = torch.Generator().manual_seed(12345) if self.device.type == "cpu" else None
        if generator is None:
            torch.manual_seed(12345)
        n = len(self.val_data)
        size = self.opts.batch_size
        starts = np.linspace(0, max(n - size, 0), min(self.opts.val_batches, max(n // size, 1)))
        losses = []
        for start in starts.astype(int):
            index = np.arange(start, min(start + size, n))
            batch = self._to_device(self.val_data.batch(index))
            losses.append(float(self.model.loss(batch, generator).item()))
        return float(np.mean(losses))

    def save(self) -> None:
        training = {"step": self.step, "optimizer": self.optimizer.state_dict(),
                    "history": self.history, "wall_s": self.wall_s,
                    "options": self.opts.recorded()}
        save_checkpoint(self.out / CHECKPOINT, self.model, self.vocabulary,
                        self.base_instruction, training, action_step=1.0 / self.reader.fps)

    def save_final(self) -> None:
        """Both final files, each with its entry in the run folder's weights manifest
        (so a copy into ``models/`` is checked like the shipped weights)."""
        for name, half in ((FINAL, False), (FINAL_FP16, True)):
            save_checkpoint(self.out / name, self.model, self.vocabulary,
                            self.base_instruction, half=half, action_step=1.0 / self.reader.fps)
            record_weights(self.out / name)


def train(opts: TrainOptions, reader, config: FlowPolicyConfig | None = None) -> dict:
    """Run (or resume) training to ``opts.steps`` on ``reader`` (a LeRobotDatasetReader of
    ``opts.dataset``, or a DatasetUnion of several); returns the run summary."""
    from tqdm import tqdm

    trainer = Trainer(opts, reader, config)
    trainer.out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(total=opts.steps, initial=min(trainer.step, opts.steps), desc=opts.variant,
               disable=opts.quiet, mininterval=1.0 if sys.stderr.isatty() else 30.0)
    recent: list[float] = []
    started = time.perf_counter() - trainer.wall_s
    while trainer.step < opts.steps:
        recent.append(trainer.train_step())
        bar.update(1)
        validate = trainer.step % opts.val_every == 0 or trainer.step == opts.steps
        if validate or trainer.step % opts.log_every == 0:
            _record(trainer, recent, started, validate)
            bar.set_postfix(train=f"{trainer.history[-1]['train_loss']:.4f}",
                            val=_fmt(trainer.history[-1]["val_loss"]))
            recent = []
        if trainer.step % opts.checkpoint_every == 0 or trainer.step == opts.steps:
            trainer.wall_s = time.perf_counter() - started
            trainer.save()
    bar.close()
    trainer.wall_s = time.perf_counter() - started
    trainer.save()
    trainer.save_final()
    plot_curve(trainer.history, trainer.out / "curve.png", opts.variant)
    return _summary(trainer)


def _record(trainer: Trainer, recent: list[float], started: float, validate: bool) -> None:
    row = {"step": trainer.step, "train_loss": float(np.mean(recent)) if recent else None,
           "val_loss": trainer.validation_loss() if validate else None,
           "wall_s": time.perf_counter() - started}
    trainer.history.append(row)
    with open(trainer.out / "log.jsonl", "a") as f:
        f.write(json.dumps(row) + "\n")


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.4f}"


def _summary(trainer: Trainer) -> dict:
    summary = {"options": {k: _jsonable(v) for k, v in dc.asdict(trainer.opts).items()},
               "config": config_to_dict(trainer.config),
               "dataset": {"episodes": trainer.reader.num_episodes,
                           "frames": trainer.reader.num_frames,
                           "train_episodes": trainer.train_episodes,
                           "val_episodes": trainer.val_episodes,
                           "train_frames": len(trainer.train_data),
                           "parts": _dataset_parts(trainer.reader)},
               "steps": trainer.step, "wall_s": trainer.wall_s,
               "final": trainer.history[-1] if trainer.history else None,
               "parameters": sum(p.numel() for p in trainer.model.parameters())}
    (trainer.out / "train.json").write_text(json.dumps(summary, indent=2))
    return summary


def _jsonable(value):
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return str(value) if isinstance(value, Path) else value


def _dataset_parts(reader) -> list[dict]:
    """Folder, episodes and frames of each dataset trained on (a union's ``parts``, or
    the one reader)."""
    return [{"dataset": str(Path(part.root).resolve()), "episodes": part.num_episodes,
             "frames": part.num_frames} for part in getattr(reader, "parts", [reader])]


def plot_curve(history: list[dict], path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    trained = [(h["step"], h["train_loss"]) for h in history if h["train_loss"] is not None]
    if trained:
        ax.plot(*zip(*trained), label="train (mean since last point)")
    val = [(h["step"], h["val_loss"]) for h in history if h["val_loss"] is not None]
    if val:
        ax.plot(*zip(*val), marker="o", label="validation (held-out episodes)")
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("flow-matching loss (eq. 3)")
    ax.set_title(f"flow policy: {title}")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def load_trained(out: Path):
    """The final weights of a run folder (model, vocabulary, payload)."""
    return load_policy(Path(out) / FINAL)
