"""Visual Gesture Prompting (VGP): draw the hand skeleton and the pointing ray.

Pure functions (numpy + OpenCV, no Drake) used by ``VisualPromptSystem``.

Fixed-K ray (paper sec. 3.2).  With ``p_base`` the index MCP (keypoint 5),
``p_mid`` the index PIP (6) and ``p_top`` the index tip (8)::

    p'_mid = K (p_mid - p_base) + p_base
    p'_top = K (p_top - p_mid) + p'_mid

and the ray is drawn from ``p_top`` to ``p'_top``.  Substituting the first line
into the second gives ``p'_top = p_base + K (p_top - p_base)``: the endpoint does
not depend on which joint is called "middle", so the PIP (the finger's middle
joint, the reading of "base, middle, fingertip" for a three-joint finger) and
the DIP give the same ray.  ``p'_mid`` only matters for a bent finger's
intermediate point, which the paper does not draw.

Depth-adaptive ray (beyond the paper; its appendix C names it as the fix for a
fixed K with a far hand).  The index keypoints 5..8 are lifted to 3D with the
depth image, ``X = d [(u - cx)/fx, (v - cy)/fy, 1]``; a line is fitted through
them (RANSAC over point pairs, then total least squares over the inliers),
oriented from MCP to tip, and started at the tip's projection onto the line,
``o``.  Along ``r(t) = o + t d`` two hits are sought and the nearer is kept:

* the table plane ``n . (X - p0) = 0``: ``t = n . (p0 - o) / (n . d)``, t > 0;
* the observed scene: samples ``r(t_i)`` are projected into the depth image;
  the ray is *behind* the surface when ``z(t_i) > D(u_i, v_i) + margin``; the
  first behind-sample after an in-front one marks the hit, which is placed
  where the gap ``z - D`` crosses zero (linear interpolation between the last
  sample not behind the surface and the next).  Surfaces within
  ``hand_exclusion_radius_m`` of the fingertip are ignored (the hand's own).
  For an object on the table this is its surface facing the hand.

The 2D ray is then drawn from the fingertip keypoint to the projection of the
hit.  Without a hit (or without depth) the fixed-K ray is drawn instead and the
3D hit is reported invalid.
"""

import functools
from dataclasses import dataclass, field

import cv2
import numpy as np

from give_drake.common.hand_types import HAND_BONES, NUM_KEYPOINTS, HandObservation
from give_drake.common.camera import CameraIntrinsics
from give_drake.prompt.config import TABLE_FRAMES, VGP_MODES, VgpConfig, validate_config

INDEX_MCP, INDEX_PIP, INDEX_DIP, INDEX_TIP = 5, 6, 7, 8
INDEX_CHAIN = (INDEX_MCP, INDEX_PIP, INDEX_DIP, INDEX_TIP)
# cv2 fixed-point drawing: coordinates are multiplied by 2**_SHIFT.
_SHIFT = 4
_SCALE = 1 << _SHIFT
_MAX_COORD = 1e5      # beyond this a point is off any image we draw on


# No "from __future__ import annotations" here: yaml_load_typed needs the real types.






@dataclass
class RayResult:
    """Where the pointing ray goes.  ``endpoint_px`` is None when no ray is drawn."""

    start_px: np.ndarray | None = None        # fingertip keypoint (u, v)
    endpoint_px: np.ndarray | None = None     # (u, v), may lie outside the image
    hit_C: np.ndarray | None = None           # 3D hit, camera frame (adaptive only)
    hit_W: np.ndarray | None = None           # 3D hit, world frame (needs X_WC)
    hit_source: str = ""                      # "table" | "depth" | "" (none)

    @property
    def valid(self) -> bool:
        return self.endpoint_px is not None


# ---------------------------------------------------------------- fixed K ray

def extended_index_points(keypoints_px: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Paper eq. 1-2: (p'_mid, p'_top) from the index MCP, PIP and tip."""
    p_base = np.asarray(keypoints_px[INDEX_MCP], dtype=float)
    p_mid = np.asarray(keypoints_px[INDEX_PIP], dtype=float)
    p_top = np.asarray(keypoints_px[INDEX_TIP], dtype=float)
    p_mid_ext = k * (p_mid - p_base) + p_base
    p_top_ext = k * (p_top - p_mid) + p_mid_ext
    return p_mid_ext, p_top_ext


def _index_usable(obs: HandObservation, min_confidence: float) -> bool:
    kp = np.asarray(obs.keypoints_px, dtype=float)
    if kp.shape != (NUM_KEYPOINTS, 2):
        raise ValueError(f"HandObservation.keypoints_px must be ({NUM_KEYPOINTS}, 2), "
                         f"got {kp.shape}")
    chain = kp[[INDEX_MCP, INDEX_PIP, INDEX_TIP]]
    if not np.all(np.isfinite(chain)):
        return False
    conf = np.asarray(obs.confidence, dtype=float)
    if conf.shape == (NUM_KEYPOINTS,) and np.any(conf[[INDEX_MCP, INDEX_PIP, INDEX_TIP]]
                                                 < min_confidence):
        return False
    return np.linalg.norm(chain[2] - chain[0]) > 1.0   # a finger shorter than 1 px has no direction


def fixed_k_ray(obs: HandObservation, config: VgpConfig) -> RayResult:
    """The paper's ray, for a present pointing hand with a usable index finger."""
    if not (obs.hand_present and obs.gesture == "pointing"
            and _index_usable(obs, config.min_keypoint_confidence)):
        return RayResult()
    _, p_top_ext = extended_index_points(obs.keypoints_px, config.extension_k)
    start = np.asarray(obs.keypoints_px[INDEX_TIP], dtype=float)
    return RayResult(start_px=start, endpoint_px=p_top_ext)


# ----------------------------------------------------------- depth-adaptive ray

def depth_at(depth: np.ndarray, uv: np.ndarray, half_window: int) -> float:
    """Depth of the front-most surface around pixel ``uv`` (nan if none).

    Averages the valid depths within 2 cm of the window's minimum, so a
    keypoint on a thin finger's edge reads the finger, not the background."""
    h, w = depth.shape
    u, v = int(round(uv[0])), int(round(uv[1]))
    if not (0 <= u < w and 0 <= v < h):
        return float("nan")
    patch = depth[max(v - half_window, 0):v + half_window + 1,
                  max(u - half_window, 0):u + half_window + 1]
    valid = patch[(patch > 0) & (patch < np.inf)]        # drops 0, inf and nan
    if valid.size == 0:
        return float("nan")
    return float(valid[valid <= valid.min() + 0.02].mean())


@functools.lru_cache(maxsize=8)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.triu_indices(n, 1)


def fit_line_robust(points: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Line through (N >= 2, 3) points: (point on line, unit direction, inlier mask).

    RANSAC over all point pairs (N <= 4 here, so exhaustive): the pair with the
    most points within ``tolerance`` of its line wins (ties: smaller summed
    distance), then the line is refitted to its inliers by total least squares
    (SVD).  The direction is oriented from the first inlier towards the last."""
    points = np.asarray(points, dtype=float)
    n = len(points)
    if n < 2:
        raise ValueError(f"fit_line_robust needs at least 2 points, got {n}")
    first, second = _pairs(n)
    chords = points[second] - points[first]
    lengths = np.sqrt((chords * chords).sum(axis=1))
    keep = lengths > 1e-6
    if not np.any(keep):
        raise ValueError("fit_line_robust: all points coincide")
    dirs = chords[keep] / lengths[keep, None]                     # (m, 3)
    rel = points[None, :, :] - points[first[keep]][:, None, :]    # (m, n, 3)
    along = (rel * dirs[:, None, :]).sum(axis=2)
    perp = rel - along[:, :, None] * dirs[:, None, :]
    dist = np.sqrt((perp * perp).sum(axis=2))                     # (m, n)
    inlier_sets = dist <= tolerance
    counts = inlier_sets.sum(axis=1)
    residuals = (dist * inlier_sets).sum(axis=1)
    inliers = inlier_sets[np.lexsort((residuals, -counts))[0]]
    pts = points[inliers]
    centroid = pts.mean(axis=0)
    centred = pts - centroid
    direction = np.linalg.eigh(centred.T @ centred)[1][:, -1]    # principal axis
    if direction @ (pts[-1] - pts[0]) < 0:
        direction = -direction
    return centroid, direction, inliers


def plane_in_camera(point: np.ndarray, normal: np.ndarray,
                    X_WC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-frame plane (point, normal) -> camera frame, X_WC a 4x4 pose."""
    R_WC, p_WC = X_WC[:3, :3], X_WC[:3, 3]
    return R_WC.T @ (np.asarray(point, float) - p_WC), R_WC.T @ np.asarray(normal, float)


def intersect_plane(origin: np.ndarray, direction: np.ndarray, plane_point: np.ndarray,
                    plane_normal: np.ndarray, max_length: float) -> float | None:
    """Ray parameter t in (0, max_length] where it meets the plane, else None."""
    denom = float(plane_normal @ direction)
    if abs(denom) < 1e-9:
        return None
    t = float(plane_normal @ (plane_point - origin)) / denom
    return t if 0.0 < t <= max_length else None


def march_depth(origin: np.ndarray, direction: np.ndarray, depth: np.ndarray,
                intrinsics: CameraIntrinsics, config: VgpConfig,
                exclude_center: np.ndarray) -> float | None:
    """Ray parameter t where the ray first passes behind the observed surface.

    Only samples that project into the image count (the frustum is convex, so
    they form one stretch of the ray)."""
    t = np.arange(config.ray_start_offset_m, config.ray_max_length_m + 1e-12, config.ray_step_m)
    pts = origin + t[:, None] * direction
    z = pts[:, 2]
    ahead = z > 1e-3
    z_safe = np.where(ahead, z, 1.0)
    u = intrinsics.fx * pts[:, 0] / z_safe + intrinsics.cx
    v = intrinsics.fy * pts[:, 1] / z_safe + intrinsics.cy
    col, row = np.rint(u).astype(np.intp), np.rint(v).astype(np.intp)
    h, w = depth.shape
    idx = np.flatnonzero(ahead & (col >= 0) & (col < w) & (row >= 0) & (row < h))
    if idx.size < 2:
        return None
    t, z, u, v = t[idx], z[idx], u[idx], v[idx]
    observed = depth[row[idx], col[idx]].astype(float)
    has_surface = (observed > 0) & (observed < np.inf)
    # Surface points of the hand itself (near the fingertip) do not stop the ray.
    sx = (u - intrinsics.cx) / intrinsics.fx * observed - exclude_center[0]
    sy = (v - intrinsics.cy) / intrinsics.fy * observed - exclude_center[1]
    sz = observed - exclude_center[2]
    radius2 = config.hand_exclusion_radius_m ** 2
    with np.errstate(invalid="ignore"):
        has_surface &= ~(sx * sx + sy * sy + sz * sz < radius2)
    gap = np.where(has_surface, z - observed, -np.inf)
    behind = gap > config.occlusion_margin_m
    seen_free = np.cumsum(~behind) > 0
    crossing = np.flatnonzero(behind[1:] & seen_free[:-1])
    if crossing.size == 0:
        return None
    # The ray is past the surface by the margin at sample i; its zero crossing
    # lies after the last sample before i that was not behind the surface at all.
    i = int(crossing[0]) + 1
    free = np.flatnonzero(~(gap[:i] > 0))
    if free.size == 0:                # behind by less than the margin from the start
        return float(t[0])
    j = int(free[-1])
    k = j + 1
    if has_surface[j] and gap[j] < gap[k]:
        frac = min(max(-gap[j] / (gap[k] - gap[j]), 0.0), 1.0)
        return float(t[j] + frac * (t[k] - t[j]))
    return float(t[k])


def lift_index_finger(obs: HandObservation, depth: np.ndarray,
                      intrinsics: CameraIntrinsics, half_window: int) -> np.ndarray:
    """(M, 3) camera-frame points of the index MCP..tip that have a depth, in
    chain order; falls back to ``obs.keypoints_camera`` when fewer than 2 lift."""
    kp = np.asarray(obs.keypoints_px, dtype=float)
    lifted = []
    for k in INDEX_CHAIN:
        u, v = float(kp[k, 0]), float(kp[k, 1])
        d = depth_at(depth, (u, v), half_window) if np.isfinite(u + v) else np.nan
        if np.isfinite(d):
            lifted.append(((u - intrinsics.cx) / intrinsics.fx * d,
                           (v - intrinsics.cy) / intrinsics.fy * d, d))
    if len(lifted) < 2 and obs.keypoints_camera is not None:
        pts = np.asarray(obs.keypoints_camera, dtype=float)[list(INDEX_CHAIN)]
        return pts[np.all(np.isfinite(pts), axis=1)]
    return np.array(lifted).reshape(-1, 3)


def depth_adaptive_ray(obs: HandObservation, depth: np.ndarray | None,
                       intrinsics: CameraIntrinsics, config: VgpConfig,
                       X_WC: np.ndarray | None = None) -> RayResult:
    """3D finger ray stopped at the table plane or the scene, whichever is nearer.

    Falls back to ``fixed_k_ray`` (no 3D hit) when there is no depth image, the
    finger cannot be lifted, or the ray hits nothing within ``ray_max_length_m``."""
    fallback = fixed_k_ray(obs, config)
    if not fallback.valid or depth is None:
        return fallback
    depth = _as_depth_2d(depth)
    points = lift_index_finger(obs, depth, intrinsics, config.depth_window_px)
    if len(points) < 2:
        return fallback
    try:
        centroid, direction, inliers = fit_line_robust(points, config.finger_inlier_tolerance_m)
    except ValueError:
        return fallback
    tip = points[inliers][-1]
    origin = centroid + ((tip - centroid) @ direction) * direction
    hits = {}
    plane = _table_plane_C(config, X_WC)
    if plane is not None:
        t_plane = intersect_plane(origin, direction, *plane, config.ray_max_length_m)
        if t_plane is not None:
            hits["table"] = t_plane
    t_depth = march_depth(origin, direction, depth, intrinsics, config, exclude_center=tip)
    if t_depth is not None:
        hits["depth"] = t_depth
    if not hits:
        return fallback
    source = min(hits, key=hits.get)
    hit_C = origin + hits[source] * direction
    if hit_C[2] <= 1e-3:
        return fallback
    if config.object_snap and plane is not None:     # objects = what stands on the table
        pointed = pointed_object(obs, depth, intrinsics, config, plane, tip, origin, direction)
        if pointed is not None:
            hit_C, source = pointed, "object"
    hit_W = None if X_WC is None else X_WC[:3, :3] @ hit_C + X_WC[:3, 3]
    return RayResult(start_px=fallback.start_px, endpoint_px=intrinsics.project(hit_C)[0],
                     hit_C=hit_C, hit_W=hit_W, hit_source=source)


def _object_mask_at(pixels: np.ndarray, depth: np.ndarray, intrinsics: CameraIntrinsics,
                    config: VgpConfig, plane, exclude_center: np.ndarray) -> np.ndarray:
    """For (N, 2) integer pixels: is the observed surface there part of an
    object -- finite depth, higher than ``object_min_height_m`` above the table
    plane, and not the hand (further than ``hand_exclusion_radius_m`` from the
    fingertip)?"""
    d = depth[pixels[:, 1], pixels[:, 0]].astype(float)
    with np.errstate(invalid="ignore"):
        points = np.column_stack([(pixels[:, 0] - intrinsics.cx) / intrinsics.fx * d,
                                  (pixels[:, 1] - intrinsics.cy) / intrinsics.fy * d, d])
        ok = np.isfinite(d) & (d > 0)
        if plane is not None:
            point, normal = plane
            ok &= (points - point) @ normal > config.object_min_height_m
        ok &= np.linalg.norm(points - exclude_center, axis=1) > config.hand_exclusion_radius_m
    return ok


def object_region(seed: tuple, depth: np.ndarray, intrinsics: CameraIntrinsics,
                  config: VgpConfig, plane, exclude_center: np.ndarray):
    """Pixel centroid and median depth of the object around ``seed`` (u, v):
    the connected pixels whose depth changes by less than
    ``object_depth_step_m`` between neighbours, all of them object pixels
    (``_object_mask_at``), within ``object_window_px`` of the seed."""
    h, w = depth.shape
    r = int(config.object_window_px)
    u0, v0 = seed
    c0, c1, r0, r1 = max(u0 - r, 0), min(u0 + r + 1, w), max(v0 - r, 0), min(v0 + r + 1, h)
    cols, rows = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
    pixels = np.column_stack([cols.ravel(), rows.ravel()])
    usable = _object_mask_at(pixels, depth, intrinsics, config, plane,
                             exclude_center).reshape(cols.shape)
    roi = np.asarray(depth[r0:r1, c0:c1], dtype=np.float32)
    image = np.where(usable, roi, np.float32(1e3))     # non-object pixels break continuity
    mask = np.zeros((image.shape[0] + 2, image.shape[1] + 2), np.uint8)
    step = float(config.object_depth_step_m)
    cv2.floodFill(image, mask, (u0 - c0, v0 - r0), 0.0, step, step,
                  4 | cv2.FLOODFILL_MASK_ONLY | (255 << 8))
    region = mask[1:-1, 1:-1] > 0
    if region.sum() < 4:
        return None
    return (cols[region].mean(), rows[region].mean()), float(np.median(roi[region])), \
        set(zip(cols[region].tolist(), rows[region].tolist()))


def pointed_object(obs: HandObservation, depth: np.ndarray, intrinsics: CameraIntrinsics,
                   config: VgpConfig, plane, tip_C: np.ndarray, origin_C: np.ndarray,
                   direction_C: np.ndarray) -> np.ndarray | None:
    """The visible centre (camera frame) of the object the finger points at.

    The image line of the finger (index MCP -> tip, from the 2D keypoints,
    which are far more precise than the depth-lifted finger) is followed from
    the fingertip to the image border; every object it crosses is segmented
    (``object_region``).  Among them the one whose centre lies nearest the 3D
    finger ray is the pointed object -- the 3D ray only has to tell apart the
    few objects on the image line, so its depth noise matters little.  The
    result is the object's pixel centroid lifted with its median depth.
    """
    kp = np.asarray(obs.keypoints_px, dtype=float)
    base, tip = kp[INDEX_CHAIN[0]], kp[INDEX_CHAIN[-1]]
    if not np.all(np.isfinite(base + tip)) or np.linalg.norm(tip - base) < 1.0:
        return None
    d2 = (tip - base) / np.linalg.norm(tip - base)
    h, w = depth.shape
    samples = tip + np.arange(0.0, float(np.hypot(h, w)), 1.5)[:, None] * d2
    inside = (samples[:, 0] >= 0) & (samples[:, 0] < w) & (samples[:, 1] >= 0) & (samples[:, 1] < h)
    pixels = np.floor(samples[inside]).astype(np.intp)
    hits = _object_mask_at(pixels, depth, intrinsics, config, plane, tip_C)
    candidates, covered = [], set()
    for u, v in pixels[hits]:
        if (int(u), int(v)) in covered or len(candidates) >= 4:
            continue
        found = object_region((int(u), int(v)), depth, intrinsics, config, plane, tip_C)
        if found is None:
            continue
        (uc, vc), d, region = found
        covered |= region
        centre = np.array([(uc - intrinsics.cx) / intrinsics.fx * d,
                           (vc - intrinsics.cy) / intrinsics.fy * d, d])
        offset = centre - origin_C
        along = offset @ direction_C
        if along <= 0:
            continue                              # behind the fingertip
        candidates.append((np.linalg.norm(offset - along * direction_C), centre))
    if not candidates:
        return None
    return min(candidates, key=lambda c: c[0])[1]


def _table_plane_C(config: VgpConfig, X_WC: np.ndarray | None):
    if config.table_frame == "none":
        return None
    point, normal = np.asarray(config.table_point, float), np.asarray(config.table_normal, float)
    normal = normal / np.linalg.norm(normal)
    if config.table_frame == "camera":
        return point, normal
    if X_WC is None:
        raise ValueError("VgpConfig.table_frame='world' needs the camera pose X_WC")
    return plane_in_camera(point, normal, X_WC)


def _as_depth_2d(depth: np.ndarray) -> np.ndarray:
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if depth.ndim != 2:
        raise ValueError(f"depth image must be HxW or HxWx1, got shape {depth.shape}")
    return depth


def compute_ray(obs: HandObservation, config: VgpConfig, depth: np.ndarray | None = None,
                intrinsics: CameraIntrinsics | None = None,
                X_WC: np.ndarray | None = None) -> RayResult:
    """The ray the configured mode draws (none for modes none/keypoints)."""
    if config.mode in ("none", "keypoints"):
        return RayResult()
    if config.mode == "ray":
        return fixed_k_ray(obs, config)
    if intrinsics is None:
        raise ValueError("VGP mode 'depth_adaptive' needs camera intrinsics")
    return depth_adaptive_ray(obs, depth, intrinsics, config, X_WC)


# ------------------------------------------------------------------- drawing

def _colour(rgb: list[int], channels: int) -> tuple:
    return tuple(int(c) for c in rgb) + ((255,) if channels == 4 else ())


def _fixed_point(p: np.ndarray) -> tuple[int, int]:
    q = np.clip(np.asarray(p, dtype=float), -_MAX_COORD, _MAX_COORD)
    return int(round(q[0] * _SCALE)), int(round(q[1] * _SCALE))


def draw_skeleton(image: np.ndarray, obs: HandObservation, config: VgpConfig) -> None:
    """Bones then joints, in place; keypoints that are non-finite or below the
    confidence threshold are skipped with their bones."""
    kp = np.asarray(obs.keypoints_px, dtype=float)
    if kp.shape != (NUM_KEYPOINTS, 2):
        raise ValueError(f"HandObservation.keypoints_px must be ({NUM_KEYPOINTS}, 2), "
                         f"got {kp.shape}")
    usable = np.all(np.isfinite(kp), axis=1)
    conf = np.asarray(obs.confidence, dtype=float)
    if conf.shape == (NUM_KEYPOINTS,):
        usable &= conf >= config.min_keypoint_confidence
    channels = image.shape[2]
    bone, joint = _colour(config.bone_color, channels), _colour(config.joint_color, channels)
    pts = [_fixed_point(p) if ok else None for p, ok in zip(kp, usable)]
    for a, b in HAND_BONES:
        if pts[a] is not None and pts[b] is not None:
            cv2.line(image, pts[a], pts[b], bone, config.bone_thickness, cv2.LINE_AA, _SHIFT)
    if config.joint_radius > 0:
        for p in pts:
            if p is not None:
                cv2.circle(image, p, config.joint_radius * _SCALE, joint, -1, cv2.LINE_AA, _SHIFT)


def draw_ray(image: np.ndarray, ray: RayResult, config: VgpConfig) -> None:
    if not ray.valid:
        return
    colour = _colour(config.ray_color, image.shape[2])
    end = _fixed_point(ray.endpoint_px)
    cv2.line(image, _fixed_point(ray.start_px), end, colour, config.ray_thickness,
             cv2.LINE_AA, _SHIFT)
    if config.endpoint_marker_radius > 0:
        cv2.circle(image, end, config.endpoint_marker_radius * _SCALE, colour,
                   config.ray_thickness, cv2.LINE_AA, _SHIFT)


def draw_target_mark(image: np.ndarray, mark_px, config: VgpConfig) -> None:
    """The target mark (``target_mark.py``): a ring around ``mark_px`` in the
    ray's colour, in place; nothing for None."""
    if mark_px is None:
        return
    cv2.circle(image, _fixed_point(mark_px), config.target_mark_radius * _SCALE,
               _colour(config.ray_color, image.shape[2]), config.target_mark_thickness,
               cv2.LINE_AA, _SHIFT)


def check_image(image: np.ndarray) -> None:
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4):
        raise ValueError(f"VGP image must be HxWx3 or HxWx4 uint8, got {image.shape} {image.dtype}")
    if not image.flags["C_CONTIGUOUS"]:
        raise ValueError("VGP image must be C-contiguous (OpenCV draws in place)")


def draw_prompt(image: np.ndarray, obs: HandObservation, ray: RayResult,
                config: VgpConfig, mark_px=None) -> None:
    """Draw the visual prompt onto ``image`` in place: the target mark
    (``target_mark.py``; None: none) under everything, the ray, then the
    skeleton over it so the finger stays visible.  Nothing for mode none; only
    the mark for an absent hand."""
    check_image(image)
    if config.mode == "none":
        return
    draw_target_mark(image, mark_px, config)
    if not obs.hand_present:
        return
    draw_ray(image, ray, config)
    draw_skeleton(image, obs, config)


def augment_image(image: np.ndarray, obs: HandObservation, config: VgpConfig,
                  depth: np.ndarray | None = None, intrinsics: CameraIntrinsics | None = None,
                  X_WC: np.ndarray | None = None) -> tuple[np.ndarray, RayResult]:
    """Copy of ``image`` with the visual prompt drawn, and the ray used."""
    check_image(image)
    ray = compute_ray(obs, config, depth, intrinsics, X_WC)
    out = image.copy()
    draw_prompt(out, obs, ray, config)
    return out, ray
