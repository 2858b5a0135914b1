"""The reachability map's grid-point scenarios (the episodes run in the benchmark)."""

import numpy as np
import pytest

from give_drake.bench.reach import grid_point_scenario, near_half_grid
from give_drake.scenario import ScenarioError, load_scenario
from give_drake.common.paths import DEFAULT_SCENARIO


def test_grid_point_scenario_puts_the_target_on_the_point_and_parks_the_others():
    scenario = load_scenario(DEFAULT_SCENARIO)
    grid = near_half_grid(scenario)
    near_x_max = scenario.table.center_xy[0]
    assert len(grid) == 100 and grid[:, 0].max() <= near_x_max
    for point in (grid[0], grid[-1], grid[len(grid) // 2]):
        s = grid_point_scenario(point)
        target = s.target_placement()
        assert target.xy == pytest.approx(list(point[:2]))
        assert s.policy.backend == "expert" and not s.head_camera.enabled
        others = [np.array(s.object_xy(p)) for p in s.objects if p.name != s.target]
        assert len(others) == 2
        for xy in others:       # parked on the far half, clear of the whole grid
            assert xy[0] > near_x_max
            assert np.min(np.linalg.norm(grid[:, :2] - xy, axis=1)) > 0.12


def test_grid_point_scenario_refuses_a_point_off_the_table():
    with pytest.raises(ScenarioError):
        grid_point_scenario([2.0, 0.0, 0.75])
