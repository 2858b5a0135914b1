"""The safety QP and its OSQP solve, warm-started between control steps.

    minimise   1/2 x^T P x + c^T x     subject to   lo <= A x <= hi

with x = [v (6), sigma], P diagonal and fixed.  OSQP is set up ONCE with a
fixed sparsity ``pattern`` of A (every entry a row may ever use, explicit
zeros kept; default: dense); every step only updates values: q = c, l = lo,
u = hi, and the A values (in column-major order over the pattern) only when
they changed.  P never changes.  A row that is not used this step is free
(A row 0, lo = -inf, hi = +inf): OSQP treats it as "loose" (rho_min), which
takes it out of the ADMM iterations without changing the pattern.

Warm start: each solve starts from the last ACCEPTED primal/dual solution
(x, y): OSQP's own warm start, and after a failed solve that solution is
restored as the start point.  When a row is loose this step but its dual
in the start is not 0, the start is reset with that dual set to 0: under
rho_min such a dual only decays geometrically, tick after tick, into
subnormal numbers, which make every ADMM iteration about twice as slow.
A failed solve is retried once from a zero start.
``restart`` forgets all of it (the start point and the rho OSQP has adapted):
the next solve sets OSQP up anew, so an episode's solves do not depend on the
episodes solved before it in the same process.

A solve is accepted when OSQP reports "solved", or when it stopped early
("solved inaccurate", iteration limit) with the constraint violation
max(lo - A x, A x - hi, 0) below ``accept_violation``.

The per-step calls go to OSQP's compiled solver object (``OSQP._solver``:
``update_data_vec``, ``update_data_mat``, ``warm_start``, ``solve``) rather than
through the Python wrapper, which adds ~25 us of bookkeeping to each call;
without it (another OSQP version) the public ``update`` / ``warm_start`` /
``solve`` are used.
"""

import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from planning.safety.config import OsqpConfig

SOLVED = osqp.SolverStatus.OSQP_SOLVED
INFEASIBLE = (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE)
OSQP_INFINITY = 1.0e30           # OSQP's OSQP_INFTY: bounds beyond it are infinite




@dataclass
class QpResult:
    x: np.ndarray
    y: np.ndarray
    accepted: bool
    status: str
    iterations: int
    solve_time: float          # s, OSQP's own solve time
    wall_time: float           # s, update + solve through the Python interface
    violation: float


class _PublicSolver:
    """The same calls through OSQP's public Python interface."""

    def __init__(self, solver: osqp.OSQP):
        self.solver = solver

    def update_data_vec(self, q, l, u):
        self.solver.update(q=q, l=l, u=u)

    def update_data_mat(self, P_x, P_i, A_x, A_i):
        self.solver.update(Ax=A_x)

    def warm_start(self, x, y):
        self.solver.warm_start(x=x, y=y)

    def solve(self):
        result = self.solver.solve(raise_error=False)
        self.info, self.solution = result.info, result


class SafetyQp:
    def __init__(self, p_diagonal: np.ndarray, num_rows: int, config: OsqpConfig | None = None,
                 pattern: np.ndarray | None = None):
        self.config = config or OsqpConfig()
        self.p_diagonal = np.asarray(p_diagonal, dtype=float)
        self.n = len(self.p_diagonal)
        self.m = int(num_rows)
        self.pattern = np.ones((self.m, self.n), dtype=bool) if pattern is None else np.asarray(pattern, dtype=bool)
        if self.pattern.shape != (self.m, self.n):
            raise ValueError(f"SafetyQp: pattern must have shape {(self.m, self.n)}, got {self.pattern.shape}")
        flat = self.pattern.ravel(order="F")
        self._inside, self._outside = np.flatnonzero(flat), np.flatnonzero(~flat)
        self.solver = None
        self.core = None
        self.last_good = None
        self._last_values = None

    def restart(self) -> None:
        """Forget the solver's state (module docstring); the next solve sets it up."""
        self.solver = self.core = self.last_good = self._last_values = None

    def _csc(self, values: np.ndarray) -> sp.csc_matrix:
        _, rows = np.nonzero(self.pattern.T)             # column-major order: by column, then row
        indptr = np.concatenate([[0], np.cumsum(self.pattern.sum(axis=0))])
        return sp.csc_matrix((values, rows, indptr), shape=(self.m, self.n))

    def _setup(self, c, values, lo, hi):
        cfg = self.config
        self.solver = osqp.OSQP()
        self.solver.setup(sp.diags(self.p_diagonal).tocsc(), c, self._csc(values), lo, hi,
                          verbose=False, warm_starting=True, polishing=cfg.polishing,
                          eps_abs=cfg.eps_abs, eps_rel=cfg.eps_rel, max_iter=cfg.max_iter,
                          check_termination=cfg.check_termination, rho=cfg.rho,
                          adaptive_rho=cfg.adaptive_rho, alpha=cfg.alpha, scaling=cfg.scaling,
                          sigma=cfg.sigma, adaptive_rho_interval=cfg.adaptive_rho_interval)
        core = getattr(self.solver, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "warm_start", "solve", "info", "solution")
        self.core = core if core is not None and all(hasattr(core, a) for a in needed) else _PublicSolver(self.solver)
        self._last_values = values.copy()

    def solve(self, c: np.ndarray, A: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> QpResult:
        if A.shape != (self.m, self.n) or len(lo) != self.m or len(hi) != self.m or len(c) != self.n:
            raise ValueError(f"SafetyQp: expected A {(self.m, self.n)}, lo/hi ({self.m},), c ({self.n},); "
                             f"got A {A.shape}, lo {np.shape(lo)}, hi {np.shape(hi)}, c {np.shape(c)}")
        start = time.perf_counter()
        if (lo > hi).any():      # e.g. joint intervals with no common point: no QP to solve
            row = int(np.nonzero(lo > hi)[0][0])
            return QpResult(np.full(self.n, np.nan), np.zeros(self.m), False, f"crossed bounds on row {row}",
                            0, 0.0, time.perf_counter() - start, np.inf)
        flat = A.ravel(order="F")
        if len(self._outside) and flat[self._outside].any():
            k = int(self._outside[np.flatnonzero(flat[self._outside])[0]])
            raise ValueError(f"SafetyQp: A[{k % self.m}, {k // self.m}] is nonzero outside the fixed sparsity pattern")
        values = flat[self._inside]
        lo, hi = np.maximum(lo, -OSQP_INFINITY), np.minimum(hi, OSQP_INFINITY)
        if self.solver is None:
            self._setup(c, values, lo, hi)
        else:
            self.core.update_data_vec(q=c, l=lo, u=hi)
            if not (values == self._last_values).all():
                self.core.update_data_mat(P_x=None, P_i=None, A_x=values, A_i=None)
                self._last_values = values
        if self.last_good is not None:
            self._clear_loose_duals(lo, hi)
        result = self._attempt(A, lo, hi)
        if not result.accepted:
            # A warm start from a far-off previous answer can stall ADMM or
            # fake an infeasibility certificate: retry once from zero.
            self.core.warm_start(np.zeros(self.n), np.zeros(self.m))
            retry = self._attempt(A, lo, hi)
            retry.solve_time += result.solve_time
            retry.iterations += result.iterations
            result = retry
        if result.accepted:
            self.last_good = (result.x, result.y)
        elif self.last_good is not None:
            self.core.warm_start(*self.last_good)
        result.wall_time = time.perf_counter() - start
        return result

    def _clear_loose_duals(self, lo, hi) -> None:
        """OSQP starts from its last iterate, which is always ``last_good``;
        restart it there with the duals of this step's loose rows set to 0."""
        loose = (lo <= -OSQP_INFINITY) & (hi >= OSQP_INFINITY)
        x, y = self.last_good
        if y[loose].any():
            y = y.copy()
            y[loose] = 0.0
            self.core.warm_start(x, y)
            self.last_good = (x, y)

    def _attempt(self, A, lo, hi) -> QpResult:
        self.core.solve()
        info, solution = self.core.info, self.core.solution
        x, y = np.array(solution.x), np.array(solution.y)
        finite = bool(np.isfinite(x).all())
        violation = self.violation(A, lo, hi, x) if finite else np.inf
        status_val = info.status_val
        accepted = bool(finite and status_val not in INFEASIBLE and (
            status_val == SOLVED or violation <= self.config.accept_violation))
        return QpResult(x, y, accepted, info.status, int(info.iter), float(info.solve_time), 0.0, violation)

    @staticmethod
    def violation(A, lo, hi, x) -> float:
        ax = A @ x
        return float(max((lo - ax).max(initial=0.0), (ax - hi).max(initial=0.0)))
