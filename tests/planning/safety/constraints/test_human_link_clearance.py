"""Human clearance of the shoulder and upper arm on their exact boxes: the rows
are the boxes' clearance rates, and the filter stops a turning link from
sweeping its box corner into a hand the sphere cover cannot see it sweep into."""

import numpy as np
import pytest

from planning.safety import FilterInputs, FilterMemory, HumanPoints, PalmState, SafetyFilter, SafetyFilterConfig
from planning.safety.constraints.human_link_clearance import HumanLinkClearance
from planning.safety.config import HumanLinkClearanceConfig

UPPER_ARM = 1      # index of arm_link2's box among the default frames


def near_corner(probe, q, box, corner, gap):
    """A point ``gap`` m outside ``box``'s edge at ``corner`` (box axes, in [-1, 1])."""
    rotations, centres = probe.links.poses(q, 0.0)
    corner = np.asarray(corner, float)
    out = np.array([0.0, np.sign(corner[1]), np.sign(corner[2])]) / np.sqrt(2)
    return centres[box] + rotations[box] @ (probe.links.half_sizes[box] * corner + gap * out)


def link_filter(arm, on: bool) -> SafetyFilter:
    cfg = SafetyFilterConfig()
    cfg.human_link_clearance.enabled = on
    for name in ("table_clearance", "self_clearance", "above_palm", "speed_separation", "own_arm_clearance",
                 "pinch_guard"):
        getattr(cfg, name).enabled = False
    return SafetyFilter(arm, cfg)


def test_the_boxes_are_the_shoulder_and_upper_arm(arm):
    probe = HumanLinkClearance(arm)
    assert [b.frame for b in probe.links.boxes] == ["arm_link1", "arm_link2"]
    assert probe.num_rows == 2 * probe.config.points_per_box
    with pytest.raises(ValueError, match="points_per_box"):
        HumanLinkClearance(arm, HumanLinkClearanceConfig(points_per_box=0))


@pytest.mark.parametrize("corner", [[0.9, -1, -1], [0.3, 1, 1], [-0.5, 1, -1]])
def test_rows_are_the_boxes_clearance_rates(arm, corner):
    """Each used row's g^T v equals the finite-difference rate of its box's
    clearance to a static point, the link's rotation included."""
    filt = link_filter(arm, True)
    link = next(c for c in filt.row_constraints if isinstance(c, HumanLinkClearance))
    q = arm.q_home.copy()
    point = near_corner(link, q, UPPER_ARM, corner, 0.03)
    human = HumanPoints(point[None], np.array([0.01]), True)
    state, context = filt.build_step(FilterMemory(q, np.zeros(6), 0.1, True),
                                     FilterInputs(np.zeros(18), np.zeros(12), 0.1, 0.1, human, PalmState()),
                                     human, PalmState())
    A, lo, _ = link.rows(state, context)
    used = np.flatnonzero(np.isfinite(lo))
    assert UPPER_ARM in used // link.config.points_per_box   # a single point: one row per box near it
    rng, eps = np.random.default_rng(3), 1e-6
    d0, _ = link.distances(q, human.points, human.radii)
    for v in [np.eye(6)[0], *rng.normal(size=(4, 6))]:
        d1, _ = link.distances(q + eps * v, human.points, human.radii)
        rates = (d1 - d0)[:, 0] / eps
        assert A[used, :6] @ v == pytest.approx(rates[used // link.config.points_per_box], abs=2e-4)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_a_turning_shoulder_does_not_sweep_the_upper_arm_into_a_hand(arm, direction):
    """A hand 1 cm off the upper arm's far corner, inside the sphere cover's
    clearance, and a command that turns joint 1: the sphere rows do not see the
    corner sweep (their distances do not change to first order), the box rows do."""
    probe = HumanLinkClearance(arm)
    q0 = arm.q_home.copy()
    human = HumanPoints(near_corner(probe, q0, UPPER_ARM, [0.9, -1, -1], 0.01)[None], np.array([0.01]), True)
    start = probe.distances(q0, human.points, human.radii)[0].min()
    closest = {}
    for on in (False, True):
        filt = link_filter(arm, on)
        filt.reset(q0)
        v_cmd = direction * np.eye(6)[0]
        closest[on] = start
        for _ in range(40):
            q = filt.memory.q
            out = filt.step(FilterInputs(np.concatenate([q + v_cmd * 0.01, v_cmd, np.zeros(6)]),
                                         np.concatenate([q, filt.memory.v]), 0.1, 0.1, human))
            closest[on] = min(closest[on], probe.distances(out.q_next, human.points, human.radii)[0].min())
    assert closest[True] >= start - 1e-4                    # never closer than it started
    assert closest[False] < start - 5e-4                    # the spheres alone let it sweep in


def test_a_point_moving_away_does_not_lower_the_box_rows(arm):
    """The drift term counts only for an approaching point: one moving away leaves
    a row's bound where a point moving sideways at the same speed (same anticipation,
    no drift) leaves it, unless ``credit_retreat``; one approaching raises it."""
    bounds = {}
    for credit, kind in ((False, "away"), (False, "sideways"), (True, "away"), (False, "towards")):
        filt = link_filter(arm, True)
        filt.config.human_clearance.credit_retreat = credit
        link = next(c for c in filt.row_constraints if isinstance(c, HumanLinkClearance))
        q = arm.q_home.copy()
        point = near_corner(link, q, UPPER_ARM, [0.9, -1, -1], 0.12)
        d, n = link.distances(q, point[None], np.array([0.01]))
        normal = n[UPPER_ARM, 0]                                     # from the box to the point
        side = np.cross(normal, [0.0, 0.0, 1.0])
        direction = {"away": normal, "towards": -normal, "sideways": side / np.linalg.norm(side)}[kind]
        velocity = 0.5 * direction[None]
        human = HumanPoints(point[None], np.array([0.01]), True, velocities=velocity)
        memory = FilterMemory(q, np.zeros(6), 0.1, True, human_velocities=velocity)
        state, context = filt.build_step(memory, FilterInputs(np.zeros(18), np.zeros(12), 0.1, 0.1, human,
                                                              PalmState()), human, PalmState())
        _, lo, _ = link.rows(state, context)
        bounds[credit, kind] = lo[UPPER_ARM * link.config.points_per_box]
    assert bounds[False, "away"] == pytest.approx(bounds[False, "sideways"], abs=0.01)
    assert bounds[True, "away"] < bounds[False, "away"] - 0.3
    assert bounds[False, "towards"] > bounds[False, "away"] + 0.1
