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
