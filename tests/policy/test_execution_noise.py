"""DART execution noise: smooth, bounded, reproducible offsets in the named
expert stages only, ramping in from the stage's start; the expert keeps the
unperturbed chunk as the one the dataset records."""

import numpy as np
import pytest

from give_drake.policy.config import ExecutionNoiseConfig
from give_drake.policy.execution_noise import ExecutionNoise
from planning.action_chunk import ActionChunk


def chunk_at(t0: float, horizon: int = 16) -> ActionChunk:
    return ActionChunk(t0, 0.1, np.tile([0.5, -0.3, 1.0], (horizon, 1)), np.tile(np.eye(3), (horizon, 1, 1)),
                       np.zeros(horizon))


def test_offsets_are_bounded_continuous_reproducible_and_ramp_in():
    noise = ExecutionNoise(ExecutionNoiseConfig(std=0.02, limit=0.03), seed=7)
    times = np.arange(0.0, 10.0, 0.01)
    o = noise.offsets(times, since=2.0)
    assert np.abs(o).max() <= 0.03 + 1e-12
    assert np.abs(o[times <= 2.0]).max() == 0.0                       # nothing before the stage
    assert np.abs(np.diff(o, axis=0)).max() < 0.03 * 0.01 / 0.5 * 3    # piecewise linear: no steps
    assert np.abs(o[times > 3.0]).max() > 0.005                       # it does move the arm
    again = ExecutionNoise(ExecutionNoiseConfig(std=0.02, limit=0.03), seed=7).offsets(times[::7], 2.0)
    assert again == pytest.approx(o[::7])                              # overlapping chunks agree
    other = ExecutionNoise(ExecutionNoiseConfig(std=0.02, limit=0.03), seed=8).offsets(times, 2.0)
    assert not np.allclose(other, o)


def test_perturb_moves_positions_only_and_keeps_an_empty_chunk():
    noise = ExecutionNoise(ExecutionNoiseConfig(std=0.02), seed=1)
    chunk = chunk_at(3.0)
    moved = noise.perturb(chunk, since=0.0)
    assert moved.tcp_positions - chunk.tcp_positions == pytest.approx(noise.offsets(chunk.times(), 0.0))
    assert moved.tcp_rotations == pytest.approx(chunk.tcp_rotations) and moved.gripper == pytest.approx(chunk.gripper)
    assert noise.perturb(ActionChunk.empty(1.0), 0.0).is_empty


def test_stages_and_off_by_default():
    assert not ExecutionNoise(ExecutionNoiseConfig(), 0).applies_to("DELIVER")
    on = ExecutionNoise(ExecutionNoiseConfig(std=0.01), 0)
    assert on.applies_to("DELIVER") and not on.applies_to("GRASP")
    with pytest.raises(ValueError, match="execution_noise"):
        ExecutionNoise(ExecutionNoiseConfig(std=-0.01), 0)
