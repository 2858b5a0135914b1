import numpy as np
import pytest

from planning.safety.qp import OsqpConfig, SafetyQp


def box_problem(upper):
    """min ||x - 1||^2 s.t. x_0 <= upper, x_0 + x_1 <= 1.5 (two unused rows)."""
    A = np.zeros((4, 3))
    A[0, 0] = 1.0
    A[1, :2] = 1.0
    lo = np.full(4, -np.inf)
    hi = np.array([upper, 1.5, np.inf, np.inf])
    return np.full(3, -2.0), A, lo, hi


def test_solves_a_known_qp_and_keeps_the_pattern():
    qp = SafetyQp(np.full(3, 2.0), 4)
    r = qp.solve(*box_problem(0.25))
    assert r.accepted and r.x == pytest.approx([0.25, 1.0, 1.0], abs=1e-3)
    assert r.y[0] > 0 and r.y[2] == 0                  # the bound is active, the free row is not
    r2 = qp.solve(*box_problem(0.5))                   # values change, pattern does not
    assert r2.accepted and r2.x == pytest.approx([0.5, 1.0, 1.0], abs=1e-3)


def test_warm_start_needs_fewer_iterations():
    qp = SafetyQp(np.full(3, 2.0), 4, OsqpConfig(eps_abs=1e-7, eps_rel=1e-7))
    cold = qp.solve(*box_problem(0.25)).iterations
    warm = qp.solve(*box_problem(0.25 + 1e-4)).iterations
    assert warm < cold


def test_a_restarted_qp_solves_as_a_fresh_one():
    """After restart the answer and iteration count are a fresh solver's, bit for
    bit; without it they carry the previous problem's warm start."""
    used, restarted = SafetyQp(np.full(3, 2.0), 4), SafetyQp(np.full(3, 2.0), 4)
    fresh = SafetyQp(np.full(3, 2.0), 4).solve(*box_problem(0.25))
    for qp in (used, restarted):
        qp.solve(*box_problem(0.9))
    restarted.restart()
    again, carried = restarted.solve(*box_problem(0.25)), used.solve(*box_problem(0.25))
    np.testing.assert_array_equal(again.x, fresh.x)
    assert again.iterations == fresh.iterations
    assert not np.array_equal(carried.x, fresh.x) or carried.iterations != fresh.iterations


def test_infeasible_problem_is_not_accepted():
    qp = SafetyQp(np.full(3, 2.0), 4)
    c, A, lo, hi = box_problem(0.25)
    lo[1] = 1.6                                        # x_0 <= 0.25, x_0 + x_1 in [1.6, 1.5]
    hi[1] = np.inf
    lo[2], A[2, 1] = -np.inf, 1.0
    hi[2] = 0.0                                        # x_1 <= 0: x_0 + x_1 <= 0.25 < 1.6
    r = qp.solve(c, A, lo, hi)
    assert not r.accepted and "infeasible" in r.status
    lo[0], hi[0] = 1.0, 0.25                           # crossed bounds never reach OSQP
    r = qp.solve(c, A, lo, hi)
    assert not r.accepted and r.status.startswith("crossed bounds")


def test_wrong_dimensions_are_named():
    qp = SafetyQp(np.full(3, 2.0), 4)
    c, A, lo, hi = box_problem(0.25)
    with pytest.raises(ValueError, match="expected A"):
        qp.solve(c, A[:3], lo[:3], hi[:3])


def test_a_nonzero_outside_the_fixed_pattern_is_refused():
    pattern = np.zeros((4, 3), dtype=bool)
    pattern[0, 0] = pattern[1, :2] = True
    qp = SafetyQp(np.full(3, 2.0), 4, pattern=pattern)
    r = qp.solve(*box_problem(0.25))
    assert r.accepted and r.x == pytest.approx([0.25, 1.0, 1.0], abs=1e-3)
    c, A, lo, hi = box_problem(0.25)
    A[2, 2] = 1.0
    with pytest.raises(ValueError, match=r"A\[2, 2\].*outside the fixed sparsity pattern"):
        qp.solve(c, A, lo, hi)


class RecordingCore:
    """Forwards to OSQP's solver object and records the A values it is given."""

    def __init__(self, core):
        self.core, self.a_updates = core, []

    def update_data_mat(self, **kwargs):
        self.a_updates.append(np.array(kwargs["A_x"]))
        self.core.update_data_mat(**kwargs)

    def __getattr__(self, name):
        return getattr(self.core, name)


def test_the_solver_is_set_up_once_and_only_a_values_change():
    pattern = np.zeros((4, 3), dtype=bool)
    pattern[0, 0] = pattern[1, :2] = True
    qp = SafetyQp(np.full(3, 2.0), 4, pattern=pattern)
    qp.solve(*box_problem(0.25))
    solver, qp.core = qp.solver, RecordingCore(qp.core)
    for upper, slope in ((0.3, 1.0), (0.1, 1.0), (0.5, 2.0), (0.5, 2.0)):
        c, A, lo, hi = box_problem(upper)
        A[1, 0] = slope                                # x_0 coefficient of row 1
        r = qp.solve(c, A, lo, hi)
        assert r.accepted and qp.solver is solver
        assert np.all(A @ r.x <= hi + 1e-3)
    # Values in column-major order over the pattern: (0,0), (1,0), (1,1); sent only when they changed.
    assert [list(a) for a in qp.core.a_updates] == [[1.0, 2.0, 1.0]]


def test_a_row_made_loose_starts_from_a_zero_dual():
    """A bound that was active and is then removed (+-inf): its dual restarts
    at exactly 0 instead of decaying towards subnormal numbers tick by tick."""
    qp = SafetyQp(np.full(3, 2.0), 4)
    r = qp.solve(*box_problem(0.25))
    assert r.y[0] > 0
    c, A, lo, hi = box_problem(0.25)
    hi[0] = np.inf
    r = qp.solve(c, A, lo, hi)
    assert r.accepted and r.y[0] == 0.0
    assert r.x[:2] == pytest.approx([0.75, 0.75], abs=1e-3)     # only x_0 + x_1 <= 1.5 is left


def test_the_public_interface_gives_the_same_answers():
    """The compiled-solver fast path against OSQP's public Python interface."""
    from planning.safety.qp import _PublicSolver
    fast, public = SafetyQp(np.full(3, 2.0), 4), SafetyQp(np.full(3, 2.0), 4)
    public.solve(*box_problem(0.2))
    public.core = _PublicSolver(public.solver)
    fast.solve(*box_problem(0.2))
    assert not isinstance(fast.core, _PublicSolver)
    for upper in (0.25, 0.6, np.inf, 0.1):
        c, A, lo, hi = box_problem(upper)
        a, b = fast.solve(c, A, lo, hi), public.solve(c, A, lo, hi)
        assert a.status == b.status and a.iterations == b.iterations
        assert a.x == pytest.approx(b.x, abs=1e-12) and a.y == pytest.approx(b.y, abs=1e-12)
