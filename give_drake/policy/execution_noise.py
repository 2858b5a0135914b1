"""Execution noise for collecting demonstrations (DART: Laskey et al. 2017).

A policy trained on an expert's demonstrations meets, in closed loop, states the
expert never visited, and there its errors compound.  The learned GIVE nets hover
over the open palm without releasing (BENCHMARKS.md "Flow policy", session 16):
poses near the release that no demonstration shows.  DART perturbs the expert's
executed motion while the dataset records the expert's unperturbed action, so
the demonstrations cover such states with the expert's answer to them.

Here the TCP positions of the expert's executed chunks get an offset o(t), while
the dataset's ``action`` stays the intended chunk (``ExpertBackend.intended_chunk``).
o(t) is piecewise linear between knots every ``period`` s, each knot
o_k ~ N(0, std^2 I) clipped to ``limit`` per axis, drawn from a generator keyed by
(seed, k) so that overlapping chunks agree.  It applies in the expert stages
named in ``stages``, ramping in linearly over ``period`` from the stage's start
(no step in the command), and is zero elsewhere.  The expert's plan streams on
(``MotionPlanner``): the recorded action pulls the perturbed arm back to the plan
and opens the gripper at the planned time, wherever the arm is.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from give_drake.policy.config import ExecutionNoiseConfig
from planning.action_chunk import ActionChunk


class ExecutionNoise:
    def __init__(self, config: ExecutionNoiseConfig, seed: int):
        if config.std < 0 or config.period <= 0 or config.limit < 0:
            raise ValueError(f"expert.execution_noise: std and limit must be >= 0 and period > 0, "
                             f"got std={config.std}, period={config.period}, limit={config.limit}")
        self.config = config
        self.seed = int(seed) % 2**32
        self._knots: dict[int, np.ndarray] = {}

    @property
    def enabled(self) -> bool:
        return self.config.std > 0

    def applies_to(self, stage_name: str) -> bool:
        return self.enabled and stage_name.lower() in [s.lower() for s in self.config.stages]

    def knot(self, k: int) -> np.ndarray:
        if k not in self._knots:
            draw = np.random.default_rng([self.seed, k]).normal(0.0, self.config.std, 3)
            self._knots[k] = np.clip(draw, -self.config.limit, self.config.limit)
        return self._knots[k]

    def offsets(self, times: np.ndarray, since: float) -> np.ndarray:
        """o(t) (len(times), 3) for a stage that began at ``since``."""
        period = self.config.period
        out = np.zeros((len(times), 3))
        for i, t in enumerate(np.asarray(times, dtype=float)):
            k, frac = divmod(t / period, 1.0)
            o = (1.0 - frac) * self.knot(int(k)) + frac * self.knot(int(k) + 1)
            out[i] = o * float(np.clip((t - since) / period, 0.0, 1.0))
        return out

    def perturb(self, chunk: ActionChunk, since: float) -> ActionChunk:
        """``chunk`` with its TCP positions offset (an empty chunk stays empty)."""
        if chunk.is_empty:
            return chunk
        positions = np.asarray(chunk.tcp_positions, dtype=float) + self.offsets(chunk.times(), since)
        return dc.replace(chunk, tcp_positions=positions)
