"""The expert's planner where the grasp orientation is out of reach on the way:
targets next to the chest and on the robot's centre line (the reachability map's
failures before the fallbacks, BENCHMARKS.md "Reachability map")."""

import numpy as np
import pytest
from pydrake.math import RigidTransform

from give_drake.bench.reach import grid_point_scenario
from give_drake.policy.motion_planner import MotionPlanner, PlanningView
from give_drake.scenario import FRUIT_REST_HEIGHT


def plan_at(point):
    scenario = grid_point_scenario(np.array(point + [0.76]))
    planner = MotionPlanner(scenario, scenario.policy, scenario.expert)
    z = scenario.table.height + FRUIT_REST_HEIGHT[scenario.target]
    view = PlanningView(0.0, planner.arm.q_home, {scenario.target: RigidTransform([*point, z])}, None)
    return planner, planner.plan_grasp(view)


@pytest.mark.parametrize("point", [[0.55, -0.31], [0.73, -0.01]])
def test_grasp_plans_exist_where_the_first_path_is_out_of_reach(point):
    planner, timeline = plan_at(point)
    labels = [s.label for s in timeline.segments]
    assert labels[:2] == ["approach", "descend"] and "lift" in labels and labels[-1] == "stage"
    q_end = timeline.q_at(timeline.end_time)
    assert planner.arm.within_limits(q_end)


def filter_chest_clearance(planner, timeline) -> float:
    """Smallest clearance of the gripper (and the held fruit after the close)
    from the chest and head along the plan, by the safety filter's own model."""
    from planning.expert_plans import ClearanceModel
    from planning.safety.spheres import ARM_SPHERES, RobotSpheres
    body = ClearanceModel.of_body(planner.arm, RobotSpheres(
        planner.arm, ARM_SPHERES, fruit_radius=planner.safety.fruit_radius),
        planner.safety.self_clearance.groups)
    worst = np.inf
    for t in np.arange(0.0, timeline.end_time, 0.02):
        label = timeline.label_at(t)
        q = timeline.q_at(t)[None, :]
        worst = min(worst, body.clearance(q, holding=label in ("lift", "stage"))[0])
    return worst


@pytest.mark.parametrize("point", [[0.55, -0.07], [0.55, 0.05]])
def test_grasp_plans_in_front_of_the_chest_keep_the_filters_chest_clearance(point):
    """Upright, the gripper over these fruits sits inside the filter's chest
    clearance: the filter held the arm back for ~18 s and the staging slid it
    towards the human (premature_move).  The plan must stay where the filter
    lets the arm go (fails on the planner before the tilted grasp)."""
    planner, timeline = plan_at(point)
    sc = planner.safety.self_clearance
    assert filter_chest_clearance(planner, timeline) >= sc.margin + sc.barrier.margin
