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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from planning.ik import IkSolver
from planning.retiming import RetimedTrajectory, retime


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
    """Segments back to back from ``start``; sampled by time."""

    def __init__(self, start: float, q_start: np.ndarray, gripper: float):
        self.segments: list[Segment] = []
        self._t = float(start)
        self._q = np.asarray(q_start, float).copy()
        self._gripper = float(gripper)

    @property
    def end_time(self) -> float:
        return self._t

    @property
    def final_q(self) -> np.ndarray:
        return self._q.copy()

    def add_motion(self, path_q: np.ndarray, limits, label: str,
                   gripper_to: float | None = None) -> None:
        path = np.vstack([self._q, np.asarray(path_q, float)])
        trajectory = retime(path, limits)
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
