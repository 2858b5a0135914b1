"""Inverse kinematics of the arm's TCP: damped least squares with joint limits.

Error at configuration q for a target pose (p*, R*) (world frame):

    e(q) = [ p* - p(q) ;  phi ],   phi = log3(R* R(q)^T)   (world-frame rotation vector)

With J = [J_v; J_w] the TCP Jacobian in LOCAL_WORLD_ALIGNED (world axes, TCP
origin) and Jlog3(E) the inverse right Jacobian of SO(3) at E = R* R^T,

    de/dq = -[ J_v ; Jlog3(E) J_w ] =: -A.

Each iteration takes the Levenberg-Marquardt step (W = diag(w_p I3, w_r I3))

    dq = (A^T W^2 A + lambda I)^-1 A^T W^2 e,    lambda = |W e|^2 + lambda_0,

(damping grows with the residual, Sugihara 2011, which makes far targets and
singular configurations safe and near targets converge quadratically), with the
step's norm capped at ``max_step``.  Joint limits [q_min, q_max] (ArmLimits) are
kept by an active set: joints whose step would cross a bound are moved onto the
bound and frozen, and the step is re-solved for the remaining joints.

The iteration stops on convergence (both errors below tolerance), on a stall
(the weighted error no longer decreases: the target is out of reach or blocked
by a joint limit) or at ``max_iterations``.  The result always holds the best
configuration found, never NaN.  Warm-started from a nearby configuration
(consecutive waypoints of a chunk) it takes 2-4 iterations.
"""


from dataclasses import dataclass
from math import sqrt

import numpy as np
import pinocchio as pin

from planning.robot_model import ArmModel
from planning.config import IkConfig




@dataclass
class IkResult:
    q: np.ndarray
    success: bool
    position_error: float                 # m
    rotation_error: float                 # rad
    iterations: int
    reason: str


@dataclass
class ChunkIkResult:
    """Per-waypoint IK of a chunk; q rows of failed waypoints hold the last good q."""

    q: np.ndarray                          # (H, 6)
    success: np.ndarray                    # (H,) bool
    results: list[IkResult]

    @property
    def failures(self) -> int:
        return int(np.count_nonzero(~self.success))


class IkSolver:
    """Warm-started TCP IK for one ArmModel."""

    def __init__(self, arm: ArmModel, config: IkConfig | None = None):
        self.arm = arm
        self.config = config or IkConfig()
        self._model = arm.model
        self._data = arm.model.createData()      # own data: no clash with other users of arm.data
        self._frame = arm.tcp_frame
        self.q_min = np.asarray(arm.limits.q_min, dtype=float)
        self.q_max = np.asarray(arm.limits.q_max, dtype=float)
        c = self.config
        self._w = np.r_[np.full(3, c.position_weight), np.full(3, c.rotation_weight)]

    def solve(self, position: np.ndarray, rotation: np.ndarray, q_start: np.ndarray) -> IkResult:
        """IK for TCP pose (position (3,), rotation (3,3)) starting from q_start (6,)."""
        position = np.asarray(position, dtype=float).reshape(3)
        rotation = np.asarray(rotation, dtype=float).reshape(3, 3)
        q_start = np.asarray(q_start, dtype=float).reshape(-1)
        if q_start.shape != (self._model.nq,):
            raise ValueError(f"IK q_start must have {self._model.nq} entries, got {q_start.shape}")
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(rotation))
                and np.all(np.isfinite(q_start))):
            raise ValueError("IK target pose or q_start contains NaN/inf")
        result = self._solve_from(position, rotation, np.clip(q_start, self.q_min, self.q_max))
        rng = np.random.default_rng(self.config.seed)      # same seeds every call: reproducible
        for _ in range(self.config.restarts):
            if result.success:
                break
            seed = rng.uniform(self.q_min, self.q_max)
            retry = self._solve_from(position, rotation, seed)
            if retry.success or _weighted(retry, self._w) < _weighted(result, self._w):
                result = retry
        return result

    def solve_chunk(self, positions: np.ndarray, rotations: np.ndarray, q_start: np.ndarray,
                    max_joint_step: float | None = None) -> ChunkIkResult:
        """IK every waypoint in order, each warm-started from the previous good solution.

        With ``max_joint_step`` (rad) a solution that moves some joint further than
        that from the previous good one (the solver fell onto another IK branch)
        counts as a failure.
        """
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        rotations = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
        q_prev = np.asarray(q_start, dtype=float).copy()
        qs = np.empty((positions.shape[0], self._model.nq))
        ok = np.zeros(positions.shape[0], dtype=bool)
        results = []
        for k in range(positions.shape[0]):
            r = self.solve(positions[k], rotations[k], q_prev)
            if r.success and max_joint_step is not None:
                jump = float(np.max(np.abs(r.q - q_prev)))
                if jump > max_joint_step:
                    r = IkResult(r.q, False, r.position_error, r.rotation_error, r.iterations,
                                 f"joint jump of {jump:.3f} rad > {max_joint_step} rad from the "
                                 "previous waypoint (IK switched branch)")
            results.append(r)
            ok[k] = r.success
            if r.success:
                q_prev = r.q
            qs[k] = q_prev
        return ChunkIkResult(qs, ok, results)

    def pose_error(self, q: np.ndarray, position: np.ndarray, rotation: np.ndarray) -> tuple[float, float]:
        """(position error m, rotation error rad) of the TCP at q against a target pose."""
        pin.framesForwardKinematics(self._model, self._data, q)
        pose = self._data.oMf[self._frame]
        return (float(np.linalg.norm(position - pose.translation)),
                float(np.linalg.norm(pin.log3(rotation @ pose.rotation.T))))

    def _solve_from(self, p_target: np.ndarray, r_target: np.ndarray, q: np.ndarray) -> IkResult:
        c = self.config
        model, data, fid, w2 = self._model, self._data, self._frame, self._w ** 2
        q = q.copy()
        best_q, best_cost, best_errs = q.copy(), np.inf, (np.inf, np.inf)
        stalled = 0
        iteration = 0
        while True:
            pin.computeJointJacobians(model, data, q)
            pose = pin.updateFramePlacement(model, data, fid)
            e_rot_matrix = r_target @ pose.rotation.T
            phi = pin.log3(e_rot_matrix)
            e = np.concatenate((p_target - pose.translation, phi))
            e2 = e * e
            pos_err, rot_err = sqrt(e2[:3].sum()), sqrt(e2[3:].sum())
            cost = float(w2 @ e2)
            if cost < best_cost * (1.0 - 1e-9):
                stalled = 0 if cost < 0.99 * best_cost else stalled + 1
                best_q, best_cost, best_errs = q.copy(), cost, (pos_err, rot_err)
            else:
                stalled += 1
            if pos_err <= c.position_tolerance and rot_err <= c.rotation_tolerance:
                return IkResult(q, True, pos_err, rot_err, iteration, "converged")
            if iteration >= c.max_iterations or stalled >= c.stall_iterations:
                break
            jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            a = np.concatenate((jac[:3], pin.Jlog3(e_rot_matrix) @ jac[3:]))
            q = q + self._limited_step(a, e, w2, cost + c.damping, q)
            iteration += 1
        return IkResult(best_q, False, best_errs[0], best_errs[1], iteration,
                        self._failure_reason(best_q, best_errs, iteration))

    def _limited_step(self, a: np.ndarray, e: np.ndarray, w2: np.ndarray, lam: float,
                      q: np.ndarray) -> np.ndarray:
        """LM step with the max-norm cap and the joint-limit active set (see module doc)."""
        n = q.size
        dq = np.zeros(n)
        free = np.ones(n, dtype=bool)
        residual = e.copy()
        for _ in range(n):
            af = a[:, free]
            h = af.T @ (w2[:, None] * af)
            h.flat[::h.shape[0] + 1] += lam
            step = np.linalg.solve(h, af.T @ (w2 * residual))
            norm = sqrt(step @ step)
            if norm > self.config.max_step:
                step *= self.config.max_step / norm
            dq[free] = step
            target = q + dq
            crossing = free & ((target < self.q_min) | (target > self.q_max))
            if not crossing.any():
                return dq
            # Move the crossing joints onto their bound, freeze them, re-solve the rest.
            dq[crossing] = np.clip(target[crossing], self.q_min[crossing], self.q_max[crossing]) - q[crossing]
            residual = residual - a[:, crossing] @ dq[crossing]
            free &= ~crossing
            if not free.any():
                return dq
        return dq

    def _failure_reason(self, q: np.ndarray, errs: tuple[float, float], iterations: int) -> str:
        at_limit = np.flatnonzero((q <= self.q_min + 1e-6) | (q >= self.q_max - 1e-6))
        limits = (f"; joint limit active on joint(s) {', '.join(str(i + 1) for i in at_limit)}"
                  if at_limit.size else "")
        return (f"target not reached after {iterations} iterations: position error "
                f"{errs[0]:.4f} m, rotation error {errs[1]:.4f} rad (likely out of reach){limits}")


def _weighted(result: IkResult, w: np.ndarray) -> float:
    return (w[0] * result.position_error) ** 2 + (w[3] * result.rotation_error) ** 2


# Yaw offsets (rad) tried for a top-down grasp, nearest the nominal first; psi and
# psi + pi put the fingers on the same line from either side (the parallel gripper
# is symmetric), but need different wrist turns, so both are tried.
GRASP_YAWS = tuple(sorted(np.deg2rad(np.arange(-180, 180, 15)), key=abs))


def yawed(rotation: np.ndarray, yaw: float) -> np.ndarray:
    """R(psi) = Rz(psi) R: the grasp turned by psi about the world vertical."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.asarray(rotation)


def solve_grasp(ik: IkSolver, position: np.ndarray, rotation: np.ndarray, q_start: np.ndarray,
                yaws=GRASP_YAWS, accept=None) -> tuple[IkResult, np.ndarray]:
    """IK for a grasp at ``position`` with the yaw about the vertical free.

    Tries R(psi) = Rz(psi) ``rotation`` for psi in ``yaws`` (nearest the nominal
    first) and returns ``(result, R(psi))`` for the first psi that succeeds and
    that ``accept(result, R(psi))`` admits (any success when ``accept`` is None;
    the nominal grasp when it does); when ``accept`` admits none, the first
    success; when none succeeds, the attempt with the smallest weighted pose error."""
    best, first_success = None, None
    for yaw in yaws:
        R = yawed(rotation, yaw)
        result = ik.solve(position, R, q_start)
        if result.success:
            if accept is None or accept(result, R):
                return result, R
            first_success = first_success or (result, R)
        elif best is None or _weighted(result, ik._w) < _weighted(best[0], ik._w):
            best = (result, R)
    return first_success or best


def grasp_reachability(ik: IkSolver, position: np.ndarray, rotation: np.ndarray,
                       q_start: np.ndarray) -> str | None:
    """None when ``solve_grasp`` finds a grasp at ``position``; else a one-line reason."""
    result, _ = solve_grasp(ik, position, rotation, q_start)
    if result.success:
        return None
    p = np.round(np.asarray(position, dtype=float), 3).tolist()
    return (f"no IK grasp at {p} with any yaw about the vertical (best: position error "
            f"{result.position_error:.4f} m, rotation error {result.rotation_error:.4f} rad)")


def tilted_away(rotation: np.ndarray, angle: float, away_xy) -> np.ndarray:
    """R' = R_a(angle) R: the tool tipped by ``angle`` about the horizontal axis
    a = z x u, u the unit horizontal direction ``away_xy``, so that what pointed
    up (the top of a downward grasp) leans towards u: R_a(angle) z = cos(angle) z
    + sin(angle) u.  Returns ``rotation`` unchanged for a zero angle or a zero
    direction."""
    u = np.array([away_xy[0], away_xy[1], 0.0], dtype=float)
    norm = np.linalg.norm(u)
    if angle == 0.0 or norm < 1e-9:
        return np.asarray(rotation, dtype=float)
    axis = np.cross([0.0, 0.0, 1.0], u / norm)
    return pin.AngleAxis(angle, axis).matrix() @ np.asarray(rotation, dtype=float)
