"""Reachability map: ``python -m give_drake.bench --only reach`` (IK only) and
``--only reach_handover`` (IK, then one expert episode per reachable point).

Over a grid on the table's near half (the half towards the robot), the fraction
of points where IK finds the expert's top-down grasp with the nominal yaw, and
with the yaw about the vertical free (``planning.ik.solve_grasp``), from the
home pose.  The grasp height is the expert's: the finger pads 1 cm above the
table top.  ``reach_handover`` then puts the target fruit on each point where a
grasp exists (the two other fruits parked on the table's far half, out of the
way) and runs the expert with the cameras off: the map's second fraction is
where it hands over, the goal being every point with a grasp.
"""

from __future__ import annotations

import numpy as np

from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.common.process_pool import SpawnPool
from give_drake.policy.motion_planner import GRASP_ROTATION, PAD_BELOW_TCP
from give_drake.scenario import FRUITS, ObjectPlacement, load_scenario
from give_drake.scenario.loader import check_semantics
from planning.ik import IkSolver, solve_grasp
from planning.robot_model import ArmModel


def near_half_grid(scenario, spacing: float = 0.06) -> np.ndarray:
    """(N, 3) grasp points: the table's near half in x, its whole width in y."""
    (cx, cy), (sx, sy) = scenario.table.center_xy, scenario.table.size_xy
    xs = np.arange(cx - sx / 2 + 0.03, cx + 1e-9, spacing)
    ys = np.arange(cy - sy / 2 + 0.03, cy + sy / 2 - 0.03 + 1e-9, spacing)
    z = scenario.table.height + PAD_BELOW_TCP + 0.01
    return np.array([[x, y, z] for x in xs for y in ys])


# Where the two other fruits wait while the target sits on a grid point: the
# table's far half (towards the human), beyond the near-half grid and apart.
PARKING_OFFSETS_XY = ((0.20, 0.42), (0.20, -0.50))
TARGET = "peach"


def grid_point_scenario(point, target: str = TARGET, seed: int = 0):
    """The default scenario with ``target`` at ``point`` (x, y) and the other
    fruits parked on the far half; expert policy, cameras off."""
    scenario = load_scenario(DEFAULT_SCENARIO)
    (cx, cy) = scenario.table.center_xy
    others = [f for f in FRUITS if f != target]
    scenario.objects = [ObjectPlacement(target, xy=[float(point[0]), float(point[1])])] + [
        ObjectPlacement(name, xy=[cx + dx, cy + dy])
        for name, (dx, dy) in zip(others, PARKING_OFFSETS_XY)]
    scenario.target = target
    scenario.random_seed = seed
    scenario.policy.backend = "expert"
    scenario.head_camera.enabled = scenario.wrist_camera.enabled = False
    check_semantics(scenario)
    return scenario


def grid_point_episode(point) -> dict:
    """One expert episode with the target at ``point``: its outcome in a few fields."""
    from give_drake.diagram.episode import run_episode

    record = run_episode(grid_point_scenario(point), None)
    metrics = record["metrics"]
    return {"point": [round(float(v), 3) for v in point[:2]],
            "handover": bool(metrics["stages"]["handover"]),
            "failure": metrics.get("failure"), "wall_s": record.get("wall_time_s")}


def _ik_grid(spacing: float):
    scenario = load_scenario(DEFAULT_SCENARIO)
    arm = ArmModel("right")
    ik = IkSolver(arm)
    points = near_half_grid(scenario, spacing)
    fixed = np.array([ik.solve(p, GRASP_ROTATION, arm.q_home).success for p in points])
    free = np.array([solve_grasp(ik, p, GRASP_ROTATION, arm.q_home)[0].success for p in points])
    return points, fixed, free


def run_all(spacing: float = 0.06) -> dict:
    points, fixed, free = _ik_grid(spacing)
    return _ik_summary(points, fixed, free, spacing)


def _ik_summary(points, fixed, free, spacing: float) -> dict:
    return {"grid_points": int(len(points)), "spacing_m": spacing,
            "fraction_ik_grasp_nominal_yaw": float(fixed.mean()),
            "fraction_ik_grasp_free_yaw": float(free.mean()),
            "gained_by_free_yaw": int(np.count_nonzero(free & ~fixed)),
            "lost_by_free_yaw": int(np.count_nonzero(fixed & ~free)),
            "free_yaw_only_points": points[free & ~fixed].round(3).tolist()[:10],
            "unreachable_points": points[~free].round(3).tolist()[:10]}


def run_handover(spacing: float = 0.06, workers: int = 2) -> dict:
    """The IK map plus one expert episode per point where a grasp exists."""
    points, fixed, free = _ik_grid(spacing)
    out = _ik_summary(points, fixed, free, spacing)
    episodes = _run_episodes(points[free], workers)
    handed = [e for e in episodes if e["handover"]]
    out.update({
        "grasp_points": len(episodes),
        "expert_handovers": len(handed),
        "fraction_expert_handover_of_grasp_points": len(handed) / max(1, len(episodes)),
        "fraction_expert_handover_of_grid": len(handed) / len(points),
        "failed_points": [{"point": e["point"], "failure": e["failure"]}
                          for e in episodes if not e["handover"]],
        "episode_wall_s_median": float(np.median([e["wall_s"] for e in episodes]))
        if episodes else None})
    return out


def _run_episodes(points: np.ndarray, workers: int) -> list[dict]:
    from tqdm import tqdm

    pool = SpawnPool(workers)
    try:
        for i, point in enumerate(points):
            pool.submit(grid_point_episode, point, i)
        episodes = []
        for _ in tqdm(range(len(points)), desc="reach episodes", unit="ep"):
            tag, result, error = pool.next_done()
            if error is not None:
                raise RuntimeError(f"reach episode at {points[tag].round(3).tolist()}: {error}")
            episodes.append(result)
    finally:
        pool.close()
    return sorted(episodes, key=lambda e: e["point"])
