"""What the safety filter is told about the world: the human's body and palm.

Both are plain dataclasses so the Drake system can pass them through abstract
ports and a real robot can fill them from its own perception.
"""

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class HumanPoints:
    """Points on the human the robot keeps clear of (world frame, metres).

    ``points`` (N, 3) are hand keypoints and points along the forearm capsule's
    axis (see ``capsule_points``); ``radii`` (N,) is the body's radius around
    each point.  ``valid`` is False when there is no estimate (the points are
    then ignored).  ``time`` (s) stamps the measurement: the filter
    differentiates successive stamps to estimate the points' velocity unless
    ``velocities`` (N, 3) m/s is given.
    """

    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    valid: bool = False
    time: float = 0.0
    velocities: np.ndarray | None = None

    def checked(self) -> "HumanPoints":
        """Return self with arrays as float arrays; raise on inconsistent shapes."""
        points = np.asarray(self.points, dtype=float).reshape(-1, 3) if np.size(self.points) else np.zeros((0, 3))
        radii = np.asarray(self.radii, dtype=float).reshape(-1)
        if len(radii) != len(points):
            raise ValueError(f"HumanPoints: {len(points)} points but {len(radii)} radii")
        velocities = None
        if self.velocities is not None:
            velocities = np.asarray(self.velocities, dtype=float)
            if velocities.shape != points.shape:
                raise ValueError(f"HumanPoints: velocities shape {velocities.shape} != points shape {points.shape}")
        return HumanPoints(points, radii, bool(self.valid), float(self.time), velocities)

    def is_finite(self) -> bool:
        arrays = [self.points, self.radii, [self.time]]
        if self.velocities is not None:
            arrays.append(self.velocities)
        return all(np.isfinite(a).all() for a in arrays) and bool((np.asarray(self.radii) >= 0).all())


@dataclass
class PalmState:
    """The human's palm: centre (3) and unit normal (3) pointing out of the palm
    (towards where the fruit comes from), whether it is open, and whether the
    estimate is valid."""

    centre: np.ndarray = field(default_factory=lambda: np.zeros(3))
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    is_open: bool = False
    valid: bool = False

    def checked(self) -> "PalmState":
        centre = np.asarray(self.centre, dtype=float).reshape(-1)
        normal = np.asarray(self.normal, dtype=float).reshape(-1)
        if centre.shape != (3,) or normal.shape != (3,):
            raise ValueError(f"PalmState: centre and normal must have 3 entries, got {centre.shape}, {normal.shape}")
        return PalmState(centre, normal, bool(self.is_open), bool(self.valid))

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.centre).all() and np.isfinite(self.normal).all()
                    and np.linalg.norm(self.normal) > 1e-6)

    def unit_normal(self) -> np.ndarray:
        normal = np.asarray(self.normal, dtype=float)
        return normal / math.sqrt(float(normal @ normal))       # = np.linalg.norm for a 3-vector


def capsule_point_count(length: float, radius: float, spacing: float | None = None) -> int:
    """How many points ``capsule_points`` puts on an axis of ``length``."""
    spacing = radius if spacing is None else spacing
    return max(2, int(np.ceil(length / spacing - 1e-9)) + 1)


def capsule_points(start, end, radius: float, spacing: float | None = None,
                   count: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Points along a capsule's axis and radii whose spheres cover the capsule.

    Spheres of radius R spaced s apart along the axis leave a dip between them;
    giving each the radius sqrt(R^2 + (s/2)^2) covers the whole capsule, so the
    approximation is conservative.  Default spacing: R (radius grows by 12%).
    ``count`` fixes the number of points (a caller whose capsule has a fixed
    length passes it, so the point set keeps its size from step to step and
    the filter can difference it).
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    if radius <= 0:
        raise ValueError(f"capsule radius must be positive, got {radius}")
    if count is None:
        count = capsule_point_count(float(np.linalg.norm(end - start)), radius, spacing)
    elif count < 2:
        raise ValueError(f"capsule_points: count must be >= 2, got {count}")
    t = np.linspace(0.0, 1.0, count)[:, None]
    points = start + t * (end - start)
    step = np.linalg.norm(end - start) / (count - 1)
    return points, np.full(count, np.hypot(radius, step / 2))
