import numpy as np
import pytest

from planning.ik import IkConfig, IkSolver
from planning.robot_model import ArmModel

R_DOWN = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])   # tcp x-axis = world -z


def assert_reaches(arm, result, position, rotation, config=IkConfig()):
    pose = arm.tcp_pose(result.q)
    assert np.linalg.norm(pose.translation - position) <= config.position_tolerance + 1e-12
    # |R1 - R2|_F = 2 sqrt(2) sin(angle / 2) ~ sqrt(2) angle
    assert np.linalg.norm(pose.rotation - rotation) <= np.sqrt(2) * config.rotation_tolerance + 1e-9
    assert np.all(result.q >= arm.limits.q_min - 1e-12) and np.all(result.q <= arm.limits.q_max + 1e-12)


def test_round_trip_from_nearby_warm_start(arm):
    """FK of random configurations 0.1 rad inside the limits, IK back from a 0.15 rad
    perturbed seed.  (Closer to a limit, a clamped seed can fall into a local
    minimum on the bound; the restarts test covers that.)"""
    rng = np.random.default_rng(0)
    solver = IkSolver(arm)
    lim = arm.limits
    iterations = []
    for _ in range(100):
        q = rng.uniform(lim.q_min + 0.1, lim.q_max - 0.1)
        pose = arm.tcp_pose(q)
        seed = np.clip(q + rng.normal(0, 0.15, 6), lim.q_min, lim.q_max)
        result = solver.solve(pose.translation, pose.rotation, seed)
        assert result.success, result.reason
        assert result.reason == "converged"
        assert_reaches(arm, result, pose.translation, pose.rotation)
        iterations.append(result.iterations)
    assert np.mean(iterations) < 6


def test_round_trip_from_home_with_restarts(arm):
    """Random reachable poses from the home pose: restarts escape the joint-limit local minima."""
    rng = np.random.default_rng(1)
    solver = IkSolver(arm, IkConfig(restarts=15))
    lim = arm.limits
    successes = 0
    for _ in range(60):
        pose = arm.tcp_pose(rng.uniform(lim.q_min, lim.q_max))
        result = solver.solve(pose.translation, pose.rotation, arm.q_home)
        if result.success:
            successes += 1
            assert_reaches(arm, result, pose.translation, pose.rotation)
    assert successes >= 57


def test_unreachable_pose_fails_cleanly(arm):
    solver = IkSolver(arm)
    target = np.array([1.6, -0.3, 1.0])          # 1 m beyond the arm's reach
    result = solver.solve(target, R_DOWN, arm.q_home)
    assert not result.success
    assert np.all(np.isfinite(result.q))
    assert np.all(result.q >= arm.limits.q_min) and np.all(result.q <= arm.limits.q_max)
    assert result.position_error > 0.5
    assert "out of reach" in result.reason
    assert result.iterations <= solver.config.max_iterations
    # The returned configuration is the best found: at least as close as the start.
    assert result.position_error <= np.linalg.norm(arm.tcp_pose(arm.q_home).translation - target)


def test_joint_limits_are_never_violated(arm):
    """A target reachable only past joint limits: every result stays inside them."""
    rng = np.random.default_rng(2)
    solver = IkSolver(arm)
    lim = arm.limits
    for _ in range(30):
        q = rng.uniform(arm.model.lowerPositionLimit, arm.model.upperPositionLimit)
        q[1] = arm.model.lowerPositionLimit[1] + 0.005    # inside the URDF stop, outside q_min
        pose = arm.tcp_pose(q)
        result = solver.solve(pose.translation, pose.rotation, arm.q_home)
        assert np.all(result.q >= lim.q_min - 1e-12) and np.all(result.q <= lim.q_max + 1e-12)


def test_position_weight_dominates_when_pose_is_infeasible(arm):
    """An infeasible pose (gripper upside down): the weights decide what gives way."""
    target = np.array([0.55, -0.3, 0.95])
    upside_down = np.diag([1.0, -1.0, -1.0]) @ R_DOWN
    high = IkSolver(arm, IkConfig(position_weight=1.0, rotation_weight=0.01)).solve(
        target, upside_down, arm.q_home)
    low = IkSolver(arm, IkConfig(position_weight=0.01, rotation_weight=1.0)).solve(
        target, upside_down, arm.q_home)
    assert not high.success and not low.success
    assert high.position_error < 0.01 < low.position_error
    assert low.rotation_error < 0.01 < high.rotation_error


def test_bad_input_raises(arm):
    solver = IkSolver(arm)
    with pytest.raises(ValueError, match="NaN"):
        solver.solve([np.nan, 0, 1], R_DOWN, arm.q_home)
    with pytest.raises(ValueError, match="6 entries"):
        solver.solve([0.5, -0.3, 1.0], R_DOWN, np.zeros(5))


def test_chunk_is_solved_sequentially_with_small_steps(arm):
    solver = IkSolver(arm)
    positions = np.array([0.55, -0.375, 0.95]) + np.outer(np.linspace(0, 0.15, 16), [0, 1, 0])
    rotations = np.repeat(R_DOWN[None], 16, axis=0)
    q0 = solver.solve(positions[0], R_DOWN, arm.q_home).q
    result = solver.solve_chunk(positions, rotations, q0)
    assert result.success.all() and result.failures == 0
    assert np.max(np.abs(np.diff(result.q, axis=0))) < 0.2       # 1 cm apart: no branch jump
    assert max(r.iterations for r in result.results[1:]) <= 4   # warm start pays off
    for k in range(16):
        np.testing.assert_allclose(arm.tcp_pose(result.q[k]).translation, positions[k], atol=1e-4)


def test_chunk_marks_unreachable_and_jumping_waypoints(arm):
    solver = IkSolver(arm)
    positions = np.array([[0.55, -0.30, 0.95], [1.6, -0.3, 1.0], [0.56, -0.30, 0.95]])
    rotations = np.repeat(R_DOWN[None], 3, axis=0)
    q0 = solver.solve(positions[0], R_DOWN, arm.q_home).q
    result = solver.solve_chunk(positions, rotations, q0)
    assert result.success.tolist() == [True, False, True]
    np.testing.assert_array_equal(result.q[1], result.q[0])     # failed rows hold the last good q
    strict = solver.solve_chunk(positions[[0, 2]], rotations[:2], q0, max_joint_step=1e-4)
    assert not strict.success[1] and "joint jump" in strict.results[1].reason


def test_solve_grasp_keeps_the_nominal_yaw_where_it_works_and_turns_only_about_z(arm):
    from planning.ik import IkSolver, solve_grasp
    import pinocchio as pin
    nominal = pin.utils.rotate("y", np.pi / 2)
    ik = IkSolver(arm)
    point = arm.tcp_pose(arm.q_home).translation + np.array([0.1, 0.0, -0.1])
    result, R = solve_grasp(ik, point, nominal, arm.q_home)
    if ik.solve(point, nominal, arm.q_home).success:
        assert result.success and np.allclose(R, nominal)
    # Any returned rotation is the nominal one turned about the world vertical.
    np.testing.assert_allclose(R[2], nominal[2], atol=1e-12)


def test_solve_grasp_skips_yaws_the_caller_refuses_and_falls_back_to_the_first_success(arm):
    from planning.ik import GRASP_YAWS, IkSolver, solve_grasp, yawed
    import pinocchio as pin
    nominal = pin.utils.rotate("y", np.pi / 2)
    ik = IkSolver(arm)
    point = arm.tcp_pose(arm.q_home).translation + np.array([0.1, 0.0, -0.1])
    tried = []

    def refuse_nominal(result, R):
        tried.append(R)
        return not np.allclose(R, nominal)

    result, R = solve_grasp(ik, point, nominal, arm.q_home, accept=refuse_nominal)
    assert result.success and not np.allclose(R, nominal)
    assert any(np.allclose(t, nominal) for t in tried)         # the nominal was offered first
    result, R = solve_grasp(ik, point, nominal, arm.q_home, accept=lambda r, R: False)
    first = next(yawed(nominal, y) for y in GRASP_YAWS if ik.solve(point, yawed(nominal, y), arm.q_home).success)
    assert result.success and np.allclose(R, first)


def test_tilted_away_leans_the_tool_top_towards_the_direction_and_keeps_a_rotation():
    from planning.ik import tilted_away
    import pinocchio as pin
    down = pin.utils.rotate("y", np.pi)                     # tool z pointing down
    angle, away = np.deg2rad(20.0), np.array([1.0, 1.0])
    R = tilted_away(down, angle, away)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)
    u = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    top = -R[:, 2]                                           # the gripper's top: opposite the approach
    np.testing.assert_allclose(top, np.cos(angle) * np.array([0, 0, 1.0]) + np.sin(angle) * u, atol=1e-12)
    np.testing.assert_allclose(tilted_away(down, 0.0, away), down)
    np.testing.assert_allclose(tilted_away(down, angle, [0.0, 0.0]), down)
