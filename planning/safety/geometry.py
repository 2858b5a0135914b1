"""Signed distance from spheres to boxes, with the gradient the barriers need.

For a box with centre c, rotation R (world from box) and half sizes h, a point
p has local coordinates l = R^T (p - c) and e = |l| - h.  The signed distance
is ||max(e, 0)|| outside and max(e) inside; its gradient (the unit normal) is
R (sign(l) max(e, 0)) / ||max(e, 0)|| outside and R (sign(l_k) u_k) for the
closest face k inside.  A sphere of radius r has clearance distance - r.
Outside the box this distance is convex in p, so its linearisation never
over-estimates the clearance.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    centre: np.ndarray            # (3,) world
    rotation: np.ndarray          # (3, 3) world from box
    half_size: np.ndarray         # (3,)

    @staticmethod
    def axis_aligned(lower, upper) -> "Box":
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if np.any(upper <= lower):
            raise ValueError(f"Box: upper corner {upper} must exceed lower corner {lower}")
        return Box((lower + upper) / 2, np.eye(3), (upper - lower) / 2)


def sphere_box_clearance(centres: np.ndarray, radii: np.ndarray, box: Box) -> tuple[np.ndarray, np.ndarray]:
    """Clearances (M,) and unit normals (M, 3) of spheres (centres (M, 3)) to ``box``."""
    local = (centres - box.centre) @ box.rotation
    excess = np.abs(local) - box.half_size
    outside = np.maximum(excess, 0.0)
    out_norm = np.linalg.norm(outside, axis=1)
    is_out = out_norm > 0
    signs = np.where(local >= 0, 1.0, -1.0)
    normal_local = np.zeros_like(local)
    normal_local[is_out] = signs[is_out] * outside[is_out] / out_norm[is_out, None]
    inside = ~is_out
    if np.any(inside):
        face = np.argmax(excess[inside], axis=1)
        rows = np.nonzero(inside)[0]
        normal_local[rows, face] = signs[rows, face]
    distance = np.where(is_out, out_norm, np.max(excess, axis=1))
    return distance - radii, normal_local @ box.rotation.T
