import numpy as np
import pytest

from planning.safety import (FilterInputs, FilterMemory, HumanPoints, PalmState, SafetyFilter,
                             SafetyFilterConfig)

DT = 0.01


def moving_filter(arm, v0):
    filt = SafetyFilter(arm)
    filt.reset(arm.q_home, v0, gripper=0.1)
    return filt


def hold_command(q):
    return np.concatenate([q, np.zeros(12)])


def test_first_step_starts_from_the_measured_state(arm):
    filt = SafetyFilter(arm)
    q = arm.q_home - 0.05      # (at + 0.05 the open finger pads are inside the chest margin)
    out = filt.step(FilterInputs(hold_command(q), np.r_[q, np.zeros(6)], 0.1, 0.1))
    assert filt.memory.initialized and out.q_next == pytest.approx(q, abs=1e-6)


def test_reference_velocity_feeds_forward_and_corrects_with_a_cap(arm):
    filt = SafetyFilter(arm, SafetyFilterConfig(kp=10.0, correction_max=0.5))
    q = arm.q_home
    cmd = np.concatenate([q + 0.01, np.full(6, 0.2), np.full(6, 1.0)])
    assert filt.reference_velocity(q, cmd) == pytest.approx(0.2 + 0.5 * 1.0 * DT + 0.1)
    cmd[:6] = q + 1.0
    assert filt.reference_velocity(q, cmd) == pytest.approx(0.2 + 0.005 + 0.5)


@pytest.mark.parametrize("field, index", [("arm_command", 3), ("arm_state", 7), ("gripper_command", None),
                                          ("human_points", None), ("palm", None), ("delivering", None)])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_input_gives_a_safe_stop(arm, field, index, bad):
    v0 = np.array([0.5, -0.5, -0.3, 0.2, 0.0, 0.1])
    filt = moving_filter(arm, v0)
    q = filt.memory.q
    inputs = FilterInputs(hold_command(q), np.r_[q, v0], 0.1, 0.1)
    if field == "arm_command":
        inputs.arm_command[index] = bad
    elif field == "arm_state":
        inputs.arm_state[index] = bad
    elif field == "human_points":
        inputs.human = HumanPoints(np.array([[bad, 0, 1]]), np.array([0.05]), True)
    elif field == "palm":
        inputs.palm = PalmState(np.array([0.5, bad, 1.0]), np.array([0, 0, 1.0]), True, True)
    else:
        setattr(inputs, field, bad)
    out = filt.step(inputs)
    name = "human_points" if field == "human_points" else field
    assert out.diagnostics.safe_stop_reason == f"non-finite {name}"
    step = arm.limits.a_max * DT
    assert out.v == pytest.approx(v0 - np.clip(v0, -step, step))      # braking at a_max
    assert out.gripper == 0.1                                          # gripper keeps its command


def test_safe_stop_brakes_to_rest_and_holds(arm):
    v0 = np.array([0.5, -0.5, -0.3, 0.2, 0.0, 0.1])
    filt = moving_filter(arm, v0)
    bad = np.full(18, np.nan)
    for _ in range(40):
        q = filt.memory.q
        out = filt.step(FilterInputs(bad, np.r_[q, filt.memory.v], 0.1, 0.1))
    held = out.q_next.copy()
    assert np.all(out.v == 0)
    out = filt.step(FilterInputs(bad, np.r_[held, np.zeros(6)], 0.1, 0.1))
    assert np.all(out.q_next == held)


def test_unknown_human_stops_when_configured(arm):
    filt = SafetyFilter(arm, SafetyFilterConfig(stop_when_human_unknown=True))
    filt.reset(arm.q_home)
    out = filt.step(FilterInputs(hold_command(arm.q_home), np.r_[arm.q_home, np.zeros(6)]))
    assert out.diagnostics.safe_stop_reason == "human not perceived"


def test_far_measured_state_re_syncs_the_command_state(arm):
    filt = SafetyFilter(arm)
    filt.reset(arm.q_home)
    far = arm.q_home + np.array([0.3, 0, 0, 0, 0, 0])
    out = filt.step(FilterInputs(hold_command(far), np.r_[far, np.zeros(6)], 0.1, 0.1))
    assert out.diagnostics.resynced and out.q_next == pytest.approx(far, abs=1e-3)   # one step from it
    far = out.q_next
    near = filt.memory.q + 0.05
    out = filt.step(FilterInputs(hold_command(filt.memory.q), np.r_[near, np.zeros(6)], 0.1, 0.1))
    assert not out.diagnostics.resynced                        # own state kept, not the measured one
    assert np.max(np.abs(out.q_next - far)) < 1e-3 and np.max(np.abs(out.q_next - near)) > 0.04


def test_a_re_sync_to_a_pushed_joint_adopts_no_more_than_the_joint_may_do(arm):
    """A push drove joint 5 to 4 rad/s, 0.1 rad short of its upper limit: the
    re-synced command moves no faster than v_max and, tracked perfectly, never
    passes the limit (adopting the measured 4 rad/s would brake at a_max from it
    and cross the limit by ~2 rad)."""
    filt = SafetyFilter(arm)
    filt.reset(arm.q_home)
    q_max = arm.limits.q_max[4]
    q, v = arm.q_home.copy(), np.zeros(6)
    q[4], v[4] = q_max - 0.1, 4.0
    out = filt.step(FilterInputs(hold_command(q), np.r_[q, v], 0.1, 0.1))
    assert out.diagnostics.resynced
    assert np.all(np.abs(out.v) <= arm.limits.v_max + 1e-9)
    highest = out.q_next[4]
    for _ in range(200):                                   # perfect tracking of the command
        out = filt.step(FilterInputs(hold_command(q), np.r_[filt.memory.q, filt.memory.v], 0.1, 0.1))
        highest = max(highest, out.q_next[4])
    assert highest <= q_max + 1e-9


def test_adopted_velocity_is_the_measured_one_inside_the_limits(arm):
    filt = SafetyFilter(arm)
    v = np.array([0.5, -0.5, 0.3, -0.2, 0.4, 1.0])
    assert filt.adopted_velocity(arm.q_home, v) == pytest.approx(v)


def closing_in_from_both_sides(arm, least_shortfall):
    filt = SafetyFilter(arm, SafetyFilterConfig(least_shortfall=least_shortfall))
    filt.reset(arm.q_home, gripper=0.1)
    tcp = arm.tcp_pose(arm.q_home).translation
    points = np.array([tcp + [0, 0.09, 0], tcp - [0, 0.09, 0]])
    velocities = np.array([[0, -0.5, 0], [0, 0.5, 0]])
    human = HumanPoints(points, np.array([0.01, 0.01]), True, 0.0, velocities)
    return filt.step(FilterInputs(hold_command(arm.q_home), np.r_[arm.q_home, np.zeros(6)], 0.1, 0.1, human))


def test_hands_closing_in_from_both_sides_end_in_a_safe_stop_without_the_last_resort_qp(arm):
    """Two hands pushing the gripper from opposite sides: no velocity keeps
    both clearances, even without recovery; the filter must say so."""
    out = closing_in_from_both_sides(arm, least_shortfall=False)
    assert out.diagnostics.safe_stop_reason.startswith("qp")
    assert np.all(out.v == 0)


def test_hands_closing_in_from_both_sides_get_the_least_shortfall_answer(arm):
    """With the last-resort QP (default) the same squeeze is answered, not
    stopped blindly: within the acceleration limit, from rest."""
    out = closing_in_from_both_sides(arm, least_shortfall=True)
    assert out.diagnostics.safe_stop_reason == "" and out.diagnostics.fallback == "least shortfall"
    assert np.all(np.abs(out.v) <= arm.limits.a_max * DT + 1e-9)


def squeeze_closings(arm, per_row: bool, trials: int = 120) -> int:
    """Seeded squeezes: a fast hand 10-25 cm off the TCP (deep once its motion is
    anticipated) and a still hand already inside its clearance on the other side, the arm
    slow enough to stop in one step.  Counts the least-shortfall steps in which the
    still hand's contact closes faster than 1 cm/s."""
    from planning.safety.spheres import ARM_SPHERES, RobotSpheres

    spheres = RobotSpheres(arm, ARM_SPHERES)

    def gap(q, point):
        s = spheres.evaluate(q)
        return float(np.min(np.linalg.norm(s.centres - point, axis=1) - s.radii - 0.01))

    filt, rng, closings = SafetyFilter(arm, SafetyFilterConfig(per_row_shortfall=per_row)), \
        np.random.default_rng(1), 0
    for _ in range(trials):
        q = np.clip(arm.q_home + rng.uniform(-0.3, 0.3, 6), arm.limits.q_min, arm.limits.q_max)
        v = rng.uniform(-0.04, 0.04, 6)
        tcp = arm.tcp_pose(q).translation
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        e = rng.normal(size=3)
        e -= e.dot(d) * d
        e /= np.linalg.norm(e)
        fast, still = tcp + e * rng.uniform(0.10, 0.25), tcp - d * rng.uniform(0.03, 0.07)
        velocities = np.array([-e * rng.uniform(1.0, 3.0), np.zeros(3)])
        human = HumanPoints(np.array([fast, still]), np.array([0.01, 0.01]), True, 0.0, velocities)
        filt.reset(q, v, gripper=0.1)
        out = filt.step(FilterInputs(np.concatenate([q, v, np.zeros(6)]), np.r_[q, v], 0.1, 0.1, human))
        if out.diagnostics.fallback == "least shortfall" and gap(q, still) < 0.05:
            closings += (gap(out.q_next, still) - gap(q, still)) / DT < -0.01
    return closings


def test_the_least_shortfall_qp_keeps_a_present_contact_before_a_possible_one(arm):
    """One slack shared by every human row lets the deep rows of an anticipated fast hand
    set how far a contact that is already there may close; a slack per row, a present
    contact's weighing more, closes such contacts less often (3 against 7 of these
    squeezes; a plain L1 sum, every row weighing the same, closes 15)."""
    per_row, shared = squeeze_closings(arm, True), squeeze_closings(arm, False)
    assert shared >= 5 and per_row < shared


def test_diagnostics_report_timing_and_active_constraints(arm):
    filt = SafetyFilter(arm)
    filt.reset(arm.q_home)
    cmd = np.concatenate([arm.q_home, np.full(6, 1.0), np.zeros(6)])
    out = filt.step(FilterInputs(cmd, np.r_[arm.q_home, np.zeros(6)], 0.1, 0.1))
    d = out.diagnostics
    assert "joint_acceleration_limit" in d.active and d.status == "solved"
    assert 0 < d.solve_time <= d.qp_time <= d.step_time


def test_bad_configuration_is_named(arm):
    with pytest.raises(ValueError, match="weights"):
        SafetyFilter(arm, SafetyFilterConfig(weights=[1.0, 1.0]))
    with pytest.raises(ValueError, match="arm_command must have 18"):
        SafetyFilter(arm).step(FilterInputs(np.zeros(12), np.zeros(12)))


def random_step(filt, arm, rng):
    """A random state and world near the arm: a hand 5-60 cm from the TCP,
    maybe a valid open palm under it, delivering or not, holding or not."""
    lim = arm.limits
    q = np.clip(arm.q_home + rng.uniform(-0.8, 0.8, 6), lim.q_min, lim.q_max)
    v = rng.uniform(-0.6, 0.6, 6) * lim.v_max
    tcp = arm.tcp_pose(q).translation
    direction = rng.normal(size=3)
    centre = tcp + rng.uniform(0.05, 0.6) * direction / np.linalg.norm(direction)
    points = centre + rng.uniform(-0.08, 0.08, (12, 3))
    human = HumanPoints(points, np.full(12, 0.02), bool(rng.random() < 0.9), 0.0, rng.normal(0, 0.2, (12, 3)))
    palm = PalmState(centre + [0.0, 0.0, -0.1], np.array([0.0, 0.0, 1.0]), bool(rng.random() < 0.5),
                     bool(rng.random() < 0.7))
    delivering = float(rng.random() < 0.5)
    memory = FilterMemory(q, v, float(rng.uniform(0.0, 0.08)), True, None, 0.0, human.velocities)
    inputs = FilterInputs(np.concatenate([q, rng.normal(0, 1.0, 6), np.zeros(6)]), np.concatenate([q, v]),
                          0.05, float(rng.uniform(0.0, 0.08)), human, palm, delivering)
    state, context = filt.build_step(memory, inputs, human.checked(), palm.checked())
    return state, context


def tight_solution(filt, c, A, lo, hi):
    from planning.safety.qp import OsqpConfig, SafetyQp
    qp = SafetyQp(filt.p_diagonal, filt.num_rows, OsqpConfig(eps_abs=1e-10, eps_rel=1e-10, max_iter=200000,
                                                             polishing=True), filt.pattern)
    return qp.solve(c, A, lo, hi)


def test_pruned_rows_never_change_the_solution(arm):
    """On random states the QP with the box-implied rows freed has the same
    solution as the full QP, and every pruned row holds on the whole box."""
    pruned, full = SafetyFilter(arm), SafetyFilter(arm, SafetyFilterConfig(prune_rows=False))
    rng = np.random.default_rng(4)
    freed = 0
    for _ in range(40):
        state, context = random_step(pruned, arm, rng)
        c = np.append(rng.normal(0, 2.0, 6), 1.0)
        A_full, lo_full, hi_full = (x.copy() for x in full.assemble(state, context))
        context.cache.clear()
        A, lo, hi = (x.copy() for x in pruned.assemble(state, context))
        rows = pruned.pruned
        freed += rows.sum()
        assert np.all(np.isinf(lo[rows]) & np.isinf(hi[rows])) and not A[rows].any()
        box_lo, box_hi = pruned._box
        for v in rng.uniform(box_lo, box_hi, (50, 6)):
            x = np.append(v, 0.0)
            assert np.all(A_full[rows] @ x >= lo_full[rows]) and np.all(A_full[rows] @ x <= hi_full[rows])
        a, b = tight_solution(pruned, c, A, lo, hi), tight_solution(full, c, A_full, lo_full, hi_full)
        assert a.accepted == b.accepted
        if a.accepted:
            assert a.x == pytest.approx(b.x, abs=1e-6)
    assert freed > 40 * 10                 # most rows are far from binding


def test_the_sparsity_pattern_stays_fixed_across_ticks(arm):
    """A human coming and going, delivering on and off: every tick's rows lie
    in the pattern fixed at construction, and OSQP is set up only once."""
    filt = SafetyFilter(arm)
    rng = np.random.default_rng(5)
    filt.reset(arm.q_home)
    solver = None
    for k in range(120):
        state, context = random_step(filt, arm, rng)
        A, lo, hi = filt.assemble(state, context)
        assert not np.any((A != 0) & ~filt.pattern)
        filt.qp.solve(np.append(rng.normal(0, 1.0, 6), 1.0), A, lo, hi)
        solver = solver or filt.qp.solver
        assert filt.qp.solver is solver
    assert filt.pattern.shape == (filt.num_rows, 7) and filt.pattern.sum() < filt.pattern.size


@pytest.mark.parametrize("seed", range(3))
def test_the_quick_input_check_agrees_with_the_detailed_one(arm, seed):
    """``_all_inputs_usable`` is True exactly when every detailed check passes."""
    filt = SafetyFilter(arm)
    rng = np.random.default_rng(seed)
    outcomes = set()
    for _ in range(300):
        bad = lambda: rng.choice([np.nan, np.inf, -np.inf]) if rng.random() < 0.05 else rng.normal()
        human = HumanPoints(np.array([[bad() for _ in range(3)] for _ in range(4)]),
                            np.array([abs(bad()) if rng.random() < 0.95 else -0.1 for _ in range(4)]),
                            bool(rng.random() < 0.8), bad(),
                            np.array([[bad() for _ in range(3)] for _ in range(4)]) if rng.random() < 0.5 else None)
        palm = PalmState(np.array([bad() for _ in range(3)]),
                         np.array([bad() for _ in range(3)]) * (1e-7 if rng.random() < 0.1 else 1.0),
                         True, bool(rng.random() < 0.8))
        inputs = FilterInputs(np.array([bad() for _ in range(18)]), np.array([bad() for _ in range(12)]),
                              bad(), bad(), human, palm, bad())
        h, p = human.checked(), palm.checked()
        quick = filt._all_inputs_usable(inputs.arm_command, inputs.arm_state, inputs, h, p)
        assert quick == (filt._first_bad_input(inputs.arm_command, inputs.arm_state, inputs, h, p) == "")
        outcomes.add(quick)
    assert outcomes == {True, False}


def chest_clearance(arm):
    """The gripper's clearance from the chest and head by the filter's own spheres and boxes."""
    from planning.expert_plans import ClearanceModel
    from planning.safety.spheres import ARM_SPHERES, RobotSpheres
    model = ClearanceModel.of_body(arm, RobotSpheres(arm, ARM_SPHERES,
                                                     fruit_radius=SafetyFilterConfig().fruit_radius))
    return lambda q: model.clearance(q[None, :])[0]


def rushing_into_the_chest(arm):
    """(q, v): the gripper 1 cm from the chest (the filter keeps 2.5 cm) and
    moving into it faster than one step of the acceleration limit can undo."""
    d = chest_clearance(arm)
    q = arm.q_home.copy()
    for _ in range(200):
        g = np.array([(d(q + 1e-5 * e) - d(q - 1e-5 * e)) / 2e-5 for e in np.eye(6)])
        if d(q) <= 0.01:
            break
        q = q - 0.002 * g / np.linalg.norm(g)
    return q, -0.6 * g / np.linalg.norm(g)


def test_a_step_rushing_into_the_chest_is_answered_by_a_fallback_qp_not_a_blind_brake(arm):
    """Inside the chest clearance and still rushing in: several self rows ask
    for more deceleration than one step has, each relaxed to most of its own
    reachable change, and together they are infeasible.  A fallback QP (the
    relaxed rows asking less, or the last pass that softens them) brakes along
    the barrier instead of per joint (the blind safe stop, what the filter did
    before): the gripper comes within 0.5 mm of the blind brake's closest
    approach and then backs out of the clearance, where the safe stop would
    hold it inside.  (Before the relaxed-rows retry, on the AMD box, the
    filter stayed in "no recovery" at 9.7 mm, 15 mm inside the clearance.)"""
    q0, v0 = rushing_into_the_chest(arm)
    d = chest_clearance(arm)
    filt = SafetyFilter(arm)
    filt.reset(q0, v0, gripper=0.1)
    a_step = arm.limits.a_max * DT
    q, v, brake_q, brake_v, fallbacks = q0.copy(), v0.copy(), q0.copy(), v0.copy(), []
    filtered, braked = [], []
    for _ in range(60):
        out = filt.step(FilterInputs(hold_command(q0), np.r_[q, v], 0.1, 0.1))
        assert out.diagnostics.safe_stop_reason == ""
        assert np.all(np.abs(out.v - v) <= a_step + 1e-6)             # within the acceleration box
        fallbacks.append(out.diagnostics.fallback)
        q, v = out.q_next, out.v
        brake_v = brake_v - np.clip(brake_v, -a_step, a_step)
        brake_q = brake_q + brake_v * DT
        filtered.append(d(q))
        braked.append(d(brake_q))
    assert fallbacks[0] in ("relaxed rows ask less", "least shortfall, every barrier")
    assert min(filtered) >= min(braked) - 5e-4
    assert filtered[-1] > braked[-1] + 0.015


def recorded_steps(name="last_pass_benign_steps.json"):
    """(config, [(memory, inputs, recorded diagnostics)]) from a recorded episode."""
    import dataclasses as dc
    import json
    from pathlib import Path

    data = json.loads((Path(__file__).parent / "data" / name).read_text())
    config = SafetyFilterConfig()
    config.speed_separation = dc.replace(config.speed_separation, **data["speed_separation"])

    def array(x):
        return None if x is None else np.array(x, dtype=float)

    steps = []
    for step in data["steps"]:
        m, i = step["memory"], step["inputs"]
        memory = FilterMemory(array(m["q"]), array(m["v"]), m["gripper"], m["initialized"],
                              array(m["human_points"]), m["human_time"], array(m["human_velocities"]))
        h, p = i["human"], i["palm"]
        inputs = FilterInputs(array(i["arm_command"]), array(i["arm_state"]), i["gripper_command"],
                              i["gripper_state"], HumanPoints(array(h["points"]), array(h["radii"]), h["valid"],
                                                              h["time"]),
                              PalmState(array(p["centre"]), array(p["normal"]), p["is_open"], p["valid"]),
                              i["delivering"])
        steps.append((memory, inputs, step["recorded"]))
    return config, steps


def test_a_benign_carry_that_needs_the_last_pass_is_answered_not_braked_blind(arm):
    """Recorded from a grounded episode: a carried carrot meets a palm raised at
    0.93 m/s.  Every step fell to the last least-shortfall pass; the third needed
    more than the first passes' 1000 OSQP iterations and was a safe stop.  Now
    each is answered by a fallback QP (the relaxed rows asking less, which keeps
    the barriers hard, or that last pass)."""
    config, steps = recorded_steps()
    assert steps[-1][2]["safe_stop_reason"] == "qp maximum iterations reached"     # what the episode did
    filt = SafetyFilter(arm, config)
    for memory, inputs, recorded in steps:
        out, _ = filt.compute(memory, inputs)
        assert out.diagnostics.safe_stop_reason == ""
        assert out.diagnostics.fallback in ("relaxed rows ask less", "least shortfall, every barrier")
        assert np.all(np.abs(out.v - memory.v) <= arm.limits.a_max * config.dt + 1e-9)
