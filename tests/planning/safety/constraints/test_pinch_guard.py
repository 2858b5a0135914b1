"""The pinch guard: a gap between an arm link and the chest with a hand in it
does not close; its rows are the exact gap's rates; a hand near the link alone
(nothing to clamp it against) adds no row."""

import numpy as np
import pytest

from planning.safety import FilterInputs, FilterMemory, HumanPoints, PalmState
from planning.safety.config import PinchGuardConfig
from planning.safety.constraints.pinch_guard import PinchGuard
from tests.safety_helpers import isolated_filter

UPPER_ARM, CHEST = 1, 0        # arm_link2's box among the default frames; the chest among the body boxes


def hand_in_gap(guard, q, link=UPPER_ARM, body=CHEST, radius=0.012):
    """A finger sphere halfway between the link box and the body box at ``q``."""
    poses = guard.links.poses(q, 0.0)
    distance, on_link, normal = guard.gaps.gap(poses, link, body)
    return HumanPoints((on_link - 0.5 * distance * normal)[None], np.array([radius]), True)


def hand_beside_link(guard, q, link=UPPER_ARM, body=CHEST, radius=0.012):
    """A finger sphere 2 cm off the link box on its side away from the body."""
    poses = guard.links.poses(q, 0.0)
    rotations, centres = poses
    _, _, normal = guard.gaps.gap(poses, link, body)
    support = np.abs(rotations[link].T @ normal) @ guard.links.half_sizes[link]   # box extent along n
    return HumanPoints((centres[link] + (support + 0.02 + radius) * normal)[None], np.array([radius]), True)


def gap_closing_velocity(guard, q, link=UPPER_ARM, body=CHEST):
    """The unit joint velocity that closes the link-body gap fastest."""
    poses = guard.links.poses(q, 0.0)
    _, witness, normal = guard.gaps.gap(poses, link, body)
    g = normal @ guard.links.point_jacobian(link, witness, {})
    return -g / np.linalg.norm(g)


def step_inputs(filt, human, v_cmd, q, v=None):
    v = np.zeros(6) if v is None else v
    return FilterInputs(np.concatenate([q + v_cmd * 0.01, v_cmd, np.zeros(6)]),
                        np.concatenate([q, v]), 0.1, 0.1, human, PalmState())


def test_config_is_checked(arm):
    with pytest.raises(ValueError, match="occupancy"):
        PinchGuard(arm, PinchGuardConfig(occupancy=0.0))
    with pytest.raises(ValueError, match="no collision box"):
        PinchGuard(arm, PinchGuardConfig(frames=["no_such_link"]))


def test_rows_are_the_gaps_rates_and_only_for_an_occupied_gap(arm):
    """With a hand in the upper-arm/chest gap, that pair's row is the unit
    gradient of the exact gap distance (finite differences of coal's distance);
    a hand beside the link but away from the chest occupies no gap."""
    filt = isolated_filter(arm, keep=("pinch_guard",))
    guard = next(c for c in filt.row_constraints if isinstance(c, PinchGuard))
    q = arm.q_home.copy()
    human = hand_in_gap(guard, q)
    state, context = filt.build_step(FilterMemory(q, np.zeros(6), 0.1, True),
                                     step_inputs(filt, human, np.zeros(6), q), human, PalmState())
    A, lo, _ = guard.rows(state, context)
    row = UPPER_ARM * len(guard.bodies.centres) + CHEST
    assert guard.occupied[row] and np.isfinite(lo[row])
    assert lo[row] == pytest.approx(0.0)                     # from rest: the gap must not close
    eps, rng = 1e-6, np.random.default_rng(0)
    d0 = guard.gaps.gap(guard.links.poses(q, 0.0), UPPER_ARM, CHEST)[0]
    rates, predicted = [], []
    for v in rng.normal(size=(5, 6)):
        d1 = guard.gaps.gap(guard.links.poses(q + eps * v, 0.0), UPPER_ARM, CHEST)[0]
        rates.append((d1 - d0) / eps)
        predicted.append(A[row, :6] @ v)
    scale = np.linalg.norm(rates) / np.linalg.norm(predicted)     # the row is scaled to unit norm
    assert np.array(predicted) * scale == pytest.approx(np.array(rates), abs=1e-4)

    beside = hand_beside_link(guard, q)
    state, context = filt.build_step(FilterMemory(q, np.zeros(6), 0.1, True),
                                     step_inputs(filt, beside, np.zeros(6), q), beside, PalmState())
    _, lo, _ = guard.rows(state, context)
    assert not guard.occupied.any() and not np.isfinite(lo).any()


@pytest.mark.parametrize("where", ["in_gap", "beside"])
def test_the_arm_does_not_squeeze_a_hand_against_the_chest(arm, where):
    """A command that drives the upper arm into the chest at full speed for 0.4 s:
    with a hand in the gap the gap never closes (beyond the braking from the
    first step's command); with the hand beside the link the arm follows."""
    probe = PinchGuard(arm)
    q0 = arm.q_home.copy()
    human = hand_in_gap(probe, q0) if where == "in_gap" else hand_beside_link(probe, q0)
    v_cmd = 0.5 * gap_closing_velocity(probe, q0)
    filt = isolated_filter(arm, keep=("pinch_guard",))
    filt.reset(q0)
    start = probe.gaps.gap(probe.links.poses(q0, 0.0), UPPER_ARM, CHEST)[0]
    smallest = start
    for _ in range(40):
        q = filt.memory.q
        out = filt.step(step_inputs(filt, human, v_cmd, q, filt.memory.v))
        smallest = min(smallest, probe.gaps.gap(probe.links.poses(out.q_next, 0.0), UPPER_ARM, CHEST)[0])
    if where == "in_gap":
        assert smallest >= start - 1e-4
    else:
        assert smallest < start - 0.01
