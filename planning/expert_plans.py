"""Motion plans of the expert (the stand-in for the paper's teleoperator).

A plan is a ``Timeline``: consecutive segments on the simulation clock, each a
joint motion (a TOPP-RA time-optimal, rest-to-rest trajectory along an IK'd
Cartesian path) or a hold, with the gripper width ramping linearly during a
segment.  The expert samples the timeline to emit action chunks, so the plan
runs through the same chunk -> smoother -> safety-filter path as a learned
policy.

Cartesian paths: positions interpolate linearly, rotations along the geodesic

    R(s) = R0 exp(s log(R0^T R1)),   s in [0, 1],

and each waypoint is solved by IK warm-started from the previous one, so the
joint path follows the Cartesian one (no branch flips).  Clearance is built
into the waypoints (``lifted_path``): rise to a safe height, travel, descend --
which keeps the gripper above the table, the other fruits and the human's hand.

Free-space moves go straight in joint space instead (``joint_move``): far
shorter in time than a Cartesian detour, and accepted only when the swept
collision spheres keep clear of the obstacle boxes (``ClearanceModel``: the
chest and head, the table, the other fruits -- the same geometry as the safety
filter's) and, while delivering, of the filter's above-palm crater.

TCP speed.  With the path q(s) and the TCP's translational Jacobian J_v, the
TCP moves at ||J_v q'(s)|| sdot; the cap ||J_v q'|| sdot <= V(p(s)) (V may
depend on the TCP position p, e.g. on the distance to a person) is a bound on
sdot alone, which TOPP-RA takes as path-varying joint velocity bounds

    |q_i' sdot| <= min(v_max_i, |q_i'| V / ||J_v q'||)

(every joint gives the same sdot bound).  Keeping the expert's TCP under the
speed the safety filter's speed-and-separation monitoring would allow means the
filter rarely has to slow it, so the plan and the arm stay in step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

import toppra
import toppra.algorithm
import toppra.constraint

from planning.ik import IkSolver
from planning.retiming import RetimedTrajectory, retime
from planning.safety.constraints.self_clearance import body_boxes
from planning.safety.geometry import Box, sphere_box_clearance
from planning.safety.spheres import RobotSpheres

TCP_SPEED_SAMPLES = 400              # samples of the TCP speed check of a retimed motion
CLEARANCE_STEP = 0.02                # rad of joint motion between clearance samples


class PlanError(RuntimeError):
    """A plan could not be made (unreachable pose); the message says which."""


@dataclass
class Segment:
    start: float
    duration: float
    trajectory: RetimedTrajectory | None     # None: hold q_hold
    q_hold: np.ndarray
    gripper_from: float
    gripper_to: float
    label: str

    @property
    def end(self) -> float:
        return self.start + self.duration


class Timeline:
    """Segments back to back from ``start``; sampled by time.  With ``arm``,
    motions may cap the TCP speed (``add_motion(..., tcp_speed=V)``)."""

    def __init__(self, start: float, q_start: np.ndarray, gripper: float, arm=None):
        self.segments: list[Segment] = []
        self._t = float(start)
        self._q = np.asarray(q_start, float).copy()
        self._gripper = float(gripper)
        self._arm = arm

    @property
    def end_time(self) -> float:
        return self._t

    @property
    def final_q(self) -> np.ndarray:
        return self._q.copy()

    def add_motion(self, path_q: np.ndarray, limits, label: str,
                   gripper_to: float | None = None, tcp_speed=None) -> None:
        path = np.vstack([self._q, np.asarray(path_q, float)])
        if tcp_speed is None:
            trajectory = retime(path, limits)
        elif self._arm is None:
            raise ValueError(f"Timeline: motion '{label}' caps the TCP speed, which needs the arm "
                             "(Timeline(..., arm=...))")
        else:
            trajectory = retime_with_tcp_speed(path, limits, self._arm, tcp_speed)
        self.add_trajectory(trajectory, label, gripper_to)

    def add_trajectory(self, trajectory: RetimedTrajectory, label: str,
                       gripper_to: float | None = None) -> None:
        """A motion retimed elsewhere; it must start where the timeline ends."""
        if np.max(np.abs(trajectory.position(0.0) - self._q)) > 1e-6:
            raise ValueError(f"Timeline: motion '{label}' does not start at the timeline's "
                             f"last configuration")
        self._append(trajectory.duration, trajectory, gripper_to, label)
        self._q = trajectory.position(trajectory.duration)

    def add_hold(self, duration: float, label: str, gripper_to: float | None = None) -> None:
        self._append(duration, None, gripper_to, label)

    def _append(self, duration, trajectory, gripper_to, label) -> None:
        g_to = self._gripper if gripper_to is None else float(gripper_to)
        self.segments.append(Segment(self._t, float(duration), trajectory, self._q.copy(),
                                     self._gripper, g_to, label))
        self._t += float(duration)
        self._gripper = g_to

    def _segment_at(self, t: float) -> Segment | None:
        for segment in self.segments:
            if t < segment.end:
                return segment
        return None

    def q_at(self, t: float) -> np.ndarray:
        segment = self._segment_at(t)
        if segment is None:
            return self._q.copy()
        if segment.trajectory is None:
            return segment.q_hold.copy()
        return segment.trajectory.position(float(np.clip(t - segment.start, 0, segment.duration)))

    def gripper_at(self, t: float) -> float:
        segment = self._segment_at(t)
        if segment is None:
            return self._gripper
        s = 0.0 if segment.duration <= 0 else np.clip((t - segment.start) / segment.duration, 0, 1)
        return float((1 - s) * segment.gripper_from + s * segment.gripper_to)

    def label_at(self, t: float) -> str:
        segment = self._segment_at(t)
        return segment.label if segment else "done"


def cartesian_path(p0, R0, p1, R1, spacing: float = 0.02, min_points: int = 3):
    """Poses from (p0, R0) to (p1, R1), one every ``spacing`` metres (or 0.1 rad)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    w = pin.log3(R0.T @ R1)
    n = max(min_points, int(np.ceil(max(np.linalg.norm(p1 - p0) / spacing,
                                        np.linalg.norm(w) / 0.1))) + 1)
    return [((1 - s) * p0 + s * p1, R0 @ pin.exp3(s * w)) for s in np.linspace(0, 1, n)[1:]]


def lifted_path(p0, R0, p1, R1, clearance_z: float, spacing: float = 0.02,
                turn_while_rising: bool = False):
    """Rise to ``clearance_z`` above the start, travel at that height, descend
    onto the goal: the gripper never drops below the higher of the two end
    heights except on the final descent.  The rotation turns from R0 to R1
    during the travel (or during the rise, with ``turn_while_rising``)."""
    z = max(clearance_z, p0[2], p1[2])
    up = np.array([p0[0], p0[1], z])
    over = np.array([p1[0], p1[1], z])
    R_up = R1 if turn_while_rising else R0
    poses = []
    if z - p0[2] > 1e-3:
        poses += cartesian_path(p0, R0, up, R_up, spacing)
    poses += cartesian_path(up, R_up, over, R1, spacing)
    if z - p1[2] > 1e-3:
        poses += cartesian_path(over, R1, p1, R1, spacing)
    return poses


def ik_path(ik: IkSolver, poses, q_start: np.ndarray) -> np.ndarray:
    """Joint path through ``poses`` (warm-started IK); PlanError if any fails."""
    q = np.asarray(q_start, float)
    path = []
    for k, (p, R) in enumerate(poses):
        result = ik.solve(p, R, q)
        if not result.success:
            raise PlanError(f"IK failed at waypoint {k} of {len(poses)} "
                            f"(p = {np.round(p, 3).tolist()}): {result.reason}")
        q = result.q
        path.append(q)
    return np.array(path)


def retime_with_tcp_speed(path: np.ndarray, limits, arm, tcp_speed) -> RetimedTrajectory:
    """``retime`` with the TCP's linear speed capped too (module docstring):
    ``tcp_speed`` is a speed (m/s) or a function of the TCP position giving
    one (e.g. slower near a person).  Same spline, same final check: sampled
    violations of the joint limits or of the cap stretch the whole trajectory
    uniformly."""
    speed_at = tcp_speed if callable(tcp_speed) else (lambda p, v=float(tcp_speed): v)
    probe = float(speed_at(arm.tcp_pose(np.asarray(path, float)[0]).translation))
    if not probe > 0:
        raise ValueError(f"tcp_speed must be positive, got {probe}")
    p = np.asarray(path, float)
    keep = np.concatenate(([True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9))
    waypoints = p[keep]
    if waypoints.shape[0] == 1:
        return retime(waypoints, limits)
    v_max = np.broadcast_to(np.asarray(limits.v_max, float), (waypoints.shape[1],)).copy()
    a_max = np.broadcast_to(np.asarray(limits.a_max, float), (waypoints.shape[1],)).copy()
    s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(waypoints, axis=0), axis=1))))
    spline = toppra.SplineInterpolator(s, waypoints)

    def velocity_bounds(s_value):
        q, dq = spline(s_value), spline(s_value, 1)
        rate = np.linalg.norm(arm.frame_jacobian(q)[:3] @ dq)
        cap = speed_at(arm.tcp_pose(q).translation)
        bound = v_max if rate < 1e-9 else np.minimum(v_max, np.abs(dq) * cap / rate)
        bound = np.maximum(bound, 1e-9)
        return np.stack([-bound, bound], axis=1)

    constraints = [toppra.constraint.JointVelocityConstraintVarying(velocity_bounds),
                   toppra.constraint.JointAccelerationConstraint(np.stack([-a_max, a_max], axis=1))]
    solver = toppra.algorithm.TOPPRA(constraints, spline, parametrizer="ParametrizeConstAccel")
    trajectory = solver.compute_trajectory(0.0, 0.0)
    if trajectory is None:
        raise PlanError("TOPP-RA found no feasible time parameterisation of the joint path")
    t = np.linspace(0.0, trajectory.duration, TCP_SPEED_SAMPLES)
    q, dq, ddq = trajectory(t), trajectory(t, 1), trajectory(t, 2)
    tcp = max(float(np.linalg.norm(arm.frame_jacobian(qk)[:3] @ dqk))
              / speed_at(arm.tcp_pose(qk).translation) for qk, dqk in zip(q, dq))
    ratio = 1.0025 * max(1.0, tcp, float(np.max(np.abs(dq) / v_max)),
                         float(np.sqrt(np.max(np.abs(ddq) / a_max))))
    return RetimedTrajectory(trajectory.duration * ratio, trajectory, ratio)


class ClearanceModel:
    """The arm's collision spheres (those of the safety filter) against boxes.

    ``clearance(q_path)`` is the smallest sphere-box surface distance over the
    configurations of a joint path, sampled so no joint moves more than
    ``CLEARANCE_STEP`` between samples; each box has its own sphere groups.
    """

    def __init__(self, arm, spheres=None):
        self.spheres = spheres or RobotSpheres(arm)
        self.obstacles: list[tuple[str, Box, np.ndarray]] = []

    @classmethod
    def of_body(cls, arm, spheres: RobotSpheres, groups=("gripper", "fruit")) -> "ClearanceModel":
        """``spheres``' ``groups`` against the chest and head boxes that the
        filter's self clearance keeps them from (``body_boxes``)."""
        model = cls(arm, spheres)
        for i, box in enumerate(body_boxes(arm)):
            model.add_box(f"body{i}", box, groups)
        return model

    def add_box(self, name: str, box: Box, groups=("gripper", "fruit")) -> None:
        self.obstacles.append((name, box, self.spheres.mask(*groups)))

    def clearance(self, q_path: np.ndarray, holding: bool = False) -> tuple[float, str]:
        """(smallest clearance in m, name of the nearest box) along ``q_path``;
        the fruit sphere counts only when ``holding``."""
        best, nearest = np.inf, ""
        active = self.spheres.groups != "fruit" if not holding else np.ones(len(self.spheres), bool)
        for q in densify(np.asarray(q_path, float), CLEARANCE_STEP):
            state = self.spheres.evaluate(q)
            for name, box, mask in self.obstacles:
                use = mask & active
                if not np.any(use):
                    continue
                d = float(np.min(sphere_box_clearance(state.centres[use], state.radii[use], box)[0]))
                if d < best:
                    best, nearest = d, name
        return best, nearest


def sampled_positions(trajectory: RetimedTrajectory, step: float = CLEARANCE_STEP) -> np.ndarray:
    """Configurations along a retimed trajectory, no joint moving more than
    ``step`` between consecutive ones (what the clearance checks sweep)."""
    return densify(trajectory.position(np.linspace(0.0, trajectory.duration, 100)), step)


def densify(q_path: np.ndarray, step: float) -> np.ndarray:
    """The path's vertices with points inserted so consecutive ones differ by
    at most ``step`` in every joint."""
    out = [q_path[0]]
    for a, b in zip(q_path[:-1], q_path[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        out.extend(a + (b - a) * k / n for k in range(1, n + 1))
    return np.array(out)
