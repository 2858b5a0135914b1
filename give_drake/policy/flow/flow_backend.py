"""PolicySystem backend ``flow``: the trained flow-matching policy.

Each replan it reads only what a real robot's policy has -- the augmented head
image, the right wrist image, the 14-d robot state and (for the ``sip``
variants) the instruction port -- never the privileged body poses, human
phase or palm.  It resizes the images to the checkpoint's input sizes,
tokenizes the instruction (base-instruction variants read the checkpoint's
base task text, as in training), samples one chunk with N Euler steps from
noise and emits it as an ``ActionChunk`` starting at the observation time,
one waypoint per dataset frame (``action_step``, 0.1 s at 10 fps).  Before
both cameras have rendered their first frame it emits the hold (empty) chunk.

It replans once per chunk (``replan_period``, default the chunk's span
(H - 1) x step).  The demonstrator holds for a while after the pointing is
visible (its decision delay), and one frame does not show how much of that wait
is left: every chunk sampled inside it holds first and moves later.  Re-asked
every 0.5 s, the policy executed only the holding part, again and again, and
the robot never started (the ``give`` net: timeout at 0.5 and 1.0 s, handover at
1.5 s; BENCHMARKS.md "Flow policy").

The head image must be drawn as the checkpoint was trained: the scenario's
``vgp.mode`` must be the variant's overlay and ``vgp.target_mark_hold_s`` the
checkpoint's (checked at construction).
Inference runs in one torch thread (the process-wide setting) unless
``policy.flow.threads`` says otherwise (``give_drake/policy/flow/config.py``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from give_drake.common.paths import MODELS_DIR, REPO_ROOT
from give_drake.common.weights_manifest import check_weights, file_digest, manifest_path, read_manifest
from give_drake.policy.flow.checkpoint import load_policy
from give_drake.policy.flow.config import FlowBackendConfig
from give_drake.policy.flow.processor_flow import resize_rgb
from planning.action_chunk import ActionChunk

DEFAULT_CHECKPOINT = MODELS_DIR / "flow_give.pt"
RETRAIN = "python -m give_drake.train"


def check_listed_weights(path: Path) -> None:
    """Shipped weights (under ``models/``) must match their manifest entry; elsewhere a
    file is checked when the manifest beside it lists it (``train`` writes one)."""
    path = Path(path)
    manifest = manifest_path(path)
    shipped = path.resolve().parent == MODELS_DIR.resolve()
    if shipped or (manifest.is_file() and path.name in read_manifest(manifest, RETRAIN)):
        check_weights(path, retrain=RETRAIN)


def checkpoint_path(text: str) -> Path:
    """``""`` -> the shipped give weights; a relative path is taken from the repository root
    unless it exists from the working directory."""
    if not text:
        return DEFAULT_CHECKPOINT
    path = Path(text)
    if path.is_absolute() or path.exists():
        return path
    return REPO_ROOT / path


class FlowBackend:
    """``reset()`` / ``act(observation) -> ActionChunk`` over a flow checkpoint."""

    def __init__(self, path: Path, vgp_mode: str | None = None,
                 target_mark_hold_s: float | None = None, seed: int = 0,
                 threads: int = 1, euler_steps: int = 0,
                 noise_scale: float = FlowBackendConfig.noise_scale,
                 replan_period: float = FlowBackendConfig.replan_period):
        check_listed_weights(path)
        self.model, self.vocabulary, payload = load_policy(path)
        self.path = Path(path)
        self.checkpoint_sha256 = file_digest(path)["sha256"]
        self.config = self.model.config
        self.variant = self.config.variant_inputs
        if vgp_mode is not None and vgp_mode != self.variant.overlay:
            raise ValueError(f"policy.checkpoint {path}: variant '{self.config.variant}' was "
                             f"trained on vgp.mode '{self.variant.overlay}', but the scenario "
                             f"draws vgp.mode '{vgp_mode}' (add --set vgp.mode="
                             f"{self.variant.overlay})")
        trained_hold = self.config.target_mark_hold_s
        if target_mark_hold_s is not None and target_mark_hold_s != trained_hold:
            raise ValueError(f"policy.checkpoint {path}: its head images were drawn with "
                             f"vgp.target_mark_hold_s {trained_hold:g}, but the scenario draws "
                             f"{target_mark_hold_s:g} (add --set vgp.target_mark_hold_s="
                             f"{trained_hold:g})")
        self.base_instruction = payload["base_instruction"]
        self.step = float(payload.get("action_step", 0.1))
        self.euler_steps = euler_steps or self.config.euler_steps
        if not noise_scale >= 0.0:
            raise ValueError(f"policy.flow.noise_scale must be >= 0, got {noise_scale}")
        self.noise_scale = float(noise_scale)
        self.replan_period = self.checked_replan_period(replan_period)
        self.seed = seed
        if threads > 0:
            torch.set_num_threads(threads)
        self._generator = torch.Generator().manual_seed(seed)

    def checked_replan_period(self, period: float) -> float:
        """0 -> the chunk's span; a period beyond it would leave the robot without a plan."""
        span = (self.config.horizon - 1) * self.step
        if period == 0.0:
            return span
        if not 0.0 < period <= span + 1e-9:
            raise ValueError(f"policy.flow.replan_period must be in (0, {span:.2f}] s (the "
                             f"chunk's span, {self.config.horizon} waypoints every {self.step} s) "
                             f"or 0 for the whole chunk, got {period}")
        return float(period)

    def model_record(self) -> dict:
        """Which network drove the episode, for its record (``policy_model``): the
        report groups and compares variants by it."""
        return {"backend": "flow", "variant": self.config.variant, "checkpoint": str(self.path),
                "sha256": self.checkpoint_sha256}

    def reset(self) -> None:
        self._generator = torch.Generator().manual_seed(self.seed)

    def instruction(self, observation) -> str:
        if self.variant.instruction == "sip" and observation.instruction:
            return observation.instruction
        return self.base_instruction

    @staticmethod
    def images_rendered(observation) -> bool:
        """False before a camera's first frame (an empty image): the robot holds until
        the policy can see (training never saw a blank frame)."""
        images = (observation.augmented_image, observation.wrist_image)
        return all(image is None or np.asarray(image).size > 0 for image in images)

    def inputs(self, observation) -> dict:
        """The model's batch of one from a PolicyObservation (non-privileged fields only)."""
        missing = [name for name in ("augmented_image", "wrist_image", "robot_state")
                   if getattr(observation, name) is None]
        if missing:
            raise ValueError(f"flow backend: input port(s) {', '.join(missing)} not connected")
        head = resize_rgb(observation.augmented_image, self.config.head_size)
        wrist = resize_rgb(observation.wrist_image, self.config.wrist_size)
        tokens = self.vocabulary.encode(self.instruction(observation), self.config.max_words)
        state = np.asarray(observation.robot_state, dtype=np.float32).reshape(1, -1)
        return {"head": torch.from_numpy(head)[None], "wrist": torch.from_numpy(wrist)[None],
                "tokens": torch.from_numpy(tokens)[None], "state": torch.from_numpy(state)}

    def act(self, observation) -> ActionChunk:
        if not self.images_rendered(observation):
            return ActionChunk.empty(observation.time)
        with torch.inference_mode():
            chunk = self.model.sample(self.inputs(observation), self.euler_steps,
                                      generator=self._generator,
                                      noise_scale=self.noise_scale)[0].numpy()
        return ActionChunk.from_array(chunk.astype(float), observation.time, self.step)


def make_flow_backend(plant, scenario, config) -> FlowBackend:
    """The PolicySystem factory: ``policy.flow`` (FlowBackendConfig) says which weights."""
    flow = config.flow
    return FlowBackend(checkpoint_path(flow.checkpoint), vgp_mode=scenario.vgp.mode,
                       target_mark_hold_s=scenario.vgp.target_mark_hold_s,
                       seed=int(scenario.random_seed), threads=flow.threads,
                       euler_steps=flow.euler_steps, noise_scale=flow.noise_scale,
                       replan_period=flow.replan_period)
