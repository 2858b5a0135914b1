import numpy as np
import pytest

from planning.robot_model import ArmModel
from planning.safety import FilterInputs, FilterMemory, HumanPoints, PalmState, SafetyFilter, SafetyFilterConfig
from planning.safety.barrier import barrier_rate_lower_bound
from planning.safety.constraints.human_clearance import HumanClearance, HumanClearanceConfig, human_distances

DT = 0.01


def clearance_only(arm, **changes):
    cfg = SafetyFilterConfig()
    for name in ("table_clearance", "self_clearance", "above_palm", "speed_separation"):
        getattr(cfg, name).enabled = False
    for key, value in changes.items():
        setattr(cfg.human_clearance, key, value)
    return SafetyFilter(arm, cfg)


def constraint_of(filt):
    return next(c for c in filt.constraints if isinstance(c, HumanClearance))


def cartesian_command(arm, q, velocity):
    v = np.linalg.pinv(arm.frame_jacobian(q)[:3]) @ velocity
    return np.concatenate([q, v, np.zeros(6)])


def min_clearance(filt, q, human):
    """Recomputed from the sphere table and fresh FK."""
    s = filt.spheres.evaluate(q)
    d = np.linalg.norm(s.centres[:, None] - human.points[None], axis=2) - s.radii[:, None] - human.radii[None]
    return d[filt.spheres.groups != "fruit"].min()


def rows_at(filt, q, human, palm=PalmState(), v=np.zeros(6), gripper_state=0.1):
    memory = FilterMemory(np.array(q, float), v, 0.1, True)
    state, context = filt.build_step(memory, FilterInputs(np.zeros(18), np.zeros(12), 0.1, gripper_state,
                                                          human, palm), human, palm)
    return constraint_of(filt).rows(state, context), state, context


def test_a_far_human_leaves_every_row_free(arm):
    filt = clearance_only(arm)
    tcp = arm.tcp_pose(arm.q_home).translation
    human = HumanPoints(np.array([tcp + [1.5, 0, 0]]), np.array([0.05]), True)
    (A, lo, hi), _, _ = rows_at(filt, arm.q_home, human)
    assert np.all(np.isneginf(lo)) and np.all(A == 0)


def test_a_near_human_gives_the_barrier_rows(arm):
    filt = clearance_only(arm)
    tcp = arm.tcp_pose(arm.q_home).translation
    human = HumanPoints(np.array([tcp + [0.2, 0, 0]]), np.array([0.02]), True)
    (A, lo, hi), state, context = rows_at(filt, arm.q_home, human)
    cfg = filt.config.human_clearance
    hd = human_distances(state, context)
    i = int(np.argmin(hd.distances[:, 0]))
    row = i * cfg.points_per_sphere
    expected = barrier_rate_lower_bound(hd.distances[i, 0] - cfg.d_min - cfg.barrier.margin, cfg.barrier, DT)
    assert lo[row] == pytest.approx(expected)
    assert A[row, :6] == pytest.approx(hd.normals[i, 0] @ state.spheres.jacobians[i])


def test_driving_at_a_static_hand_stops_short_of_d_min(arm):
    filt = clearance_only(arm)
    q = arm.q_home.copy()
    filt.reset(q)
    tcp = arm.tcp_pose(q).translation
    human = HumanPoints(np.array([tcp + [0.25, 0, 0]]), np.array([0.03]), True)
    active = set()
    for k in range(150):
        q = filt.memory.q
        out = filt.step(FilterInputs(cartesian_command(arm, q, [0.4, 0, 0]), np.concatenate([q, filt.memory.v]),
                                     0.1, 0.1, human))
        assert min_clearance(filt, out.q_next, human) >= filt.config.human_clearance.d_min
        active.update(out.diagnostics.active)
    assert "human_clearance" in active
    assert min_clearance(filt, filt.memory.q, human) < filt.config.human_clearance.d_min + 0.02   # it got close


@pytest.mark.parametrize("stamped", [True, False])
def test_an_approaching_hand_makes_the_arm_back_away(arm, stamped):
    """With time stamps the filter estimates the hand's velocity and backs
    away in time; without (a frozen stamp) it reacts too late."""
    filt = clearance_only(arm)
    q = arm.q_home.copy()
    filt.reset(q)
    start = arm.tcp_pose(q).translation + [0, -0.25, 0]
    velocity = np.array([0.0, 0.15, 0.0])
    worst = np.inf
    for k in range(120):                      # the hand moves 18 cm towards the gripper
        human = HumanPoints(np.array([start + velocity * k * DT]), np.array([0.03]), True,
                            k * DT if stamped else 0.0)
        q = filt.memory.q
        out = filt.step(FilterInputs(np.concatenate([q, np.zeros(12)]), np.concatenate([q, filt.memory.v]),
                                     0.1, 0.1, human))
        worst = min(worst, min_clearance(filt, out.q_next, human))
    if stamped:
        assert worst >= filt.config.human_clearance.d_min
        assert np.linalg.norm(filt.memory.q - arm.q_home) > 0.05     # it moved out of the way
    else:
        assert worst < filt.config.human_clearance.d_min - 0.02


def test_gripper_is_exempt_inside_the_release_funnel_over_an_open_palm(arm):
    filt = clearance_only(arm)
    tcp = arm.tcp_pose(arm.q_home).translation
    centre = tcp - [0, 0, 0.12]
    human = HumanPoints(np.array([centre]), np.array([0.03]), True)
    open_palm = PalmState(centre, np.array([0, 0, 1.0]), True, True)
    (A, lo, hi), _, context = rows_at(filt, arm.q_home, human, open_palm, gripper_state=0.06)
    exempt_rows = np.repeat(context.exempt, filt.config.human_clearance.points_per_sphere)
    assert context.exempt.any() and np.all(np.isneginf(lo[:-2][exempt_rows]))
    assert np.all(np.isfinite(lo[-2:]))                      # the fruit is held in the funnel instead
    closed = PalmState(centre, np.array([0, 0, 1.0]), False, True)
    (_, lo_closed, _), _, context = rows_at(filt, arm.q_home, human, closed, gripper_state=0.06)
    assert not context.exempt.any() and np.all(np.isneginf(lo_closed[-2:]))


def test_bad_configuration_is_rejected():
    with pytest.raises(ValueError, match="points_per_sphere"):
        HumanClearance(4, HumanClearanceConfig(points_per_sphere=0))


@pytest.mark.parametrize("credit", [False, True])
def test_a_retreating_hand_does_not_license_the_arm_to_follow_it(arm, credit):
    """A hand 1 cm inside the gripper's clearance backs away at 0.3 m/s while the policy
    drives the TCP after it at 0.3 m/s.  While the pair is inside d_min, only with
    ``credit_retreat`` does the arm close on the hand by its own motion (it chases at
    up to 0.25 m/s); by default it backs off until the gap is restored."""
    filt = clearance_only(arm, credit_retreat=credit)
    q = arm.q_home.copy()
    filt.reset(q)
    away = np.array([0.0, -1.0, 0.0])
    start = arm.tcp_pose(q).translation + 0.08 * away
    inside = []
    for k in range(40):
        hand = start + 0.3 * away * k * DT
        human = HumanPoints(np.array([hand]), np.array([0.02]), True, velocities=np.array([0.3 * away]))
        q = filt.memory.q
        out = filt.step(FilterInputs(cartesian_command(arm, q, 0.3 * away), np.concatenate([q, filt.memory.v]),
                                     0.1, 0.1, human))
        kin = filt.spheres.evaluate(q)
        gaps = np.linalg.norm(kin.centres - hand, axis=1) - kin.radii - 0.02
        i = int(np.argmin(gaps))
        n = (kin.centres[i] - hand) / np.linalg.norm(kin.centres[i] - hand)
        if gaps[i] < filt.config.human_clearance.d_min:
            inside.append(-(n @ kin.jacobians[i] @ out.v))          # > 0: the arm moves at the hand
    assert len(inside) > 5
    if credit:
        assert max(inside) > 0.1
    else:
        assert max(inside) < 0.005
