import numpy as np
import pytest

from planning.robot_model import ArmModel
from planning.robot_model import GRIPPER_OPEN
from planning.safety.spheres import ARM_SPHERES, GROUPS, RobotSpheres, SphereSpec, resampled_spheres


def test_jacobians_match_finite_differences(arm):
    spheres = RobotSpheres(arm)
    q = arm.q_home + np.array([0.2, -0.1, -0.3, 0.2, 0.4, -0.5])
    v = np.random.default_rng(0).normal(size=6)
    e = 1e-7
    a, b = spheres.evaluate(q), spheres.evaluate(q + e * v)
    assert (b.centres - a.centres) / e == pytest.approx(a.jacobians @ v, abs=1e-5)
    assert (b.tcp_position - a.tcp_position) / e == pytest.approx(a.tcp_jacobian @ v, abs=1e-5)


def test_table_covers_arm_gripper_and_fruit(arm):
    spheres = RobotSpheres(arm, fruit_radius=0.04)
    assert set(spheres.groups) == set(GROUPS)
    s = spheres.evaluate(arm.q_home)
    fruit = np.nonzero(spheres.groups == "fruit")[0][0]
    assert s.centres[fruit] == pytest.approx(arm.tcp_pose(arm.q_home).translation)
    assert spheres.radii[fruit] == 0.04
    # That the arm and gripper spheres cover the URDF's boxes: test_sphere_cover.py.


def test_bad_tables_are_rejected(arm):
    with pytest.raises(ValueError, match="lacks"):
        RobotSpheres(arm, (SphereSpec("x", "no_such_link", (0, 0, 0), 0.1, "arm"),))
    with pytest.raises(ValueError, match="group"):
        RobotSpheres(arm, (SphereSpec("x", "arm_link2", (0, 0, 0), 0.1, "torso"),))


@pytest.mark.parametrize("count", [16, 32, 128])
def test_resampled_tables_have_the_requested_size(arm, count):
    specs = resampled_spheres(count)
    assert len(specs) == count and len(RobotSpheres(arm, specs)) == count


def test_all_spheres_at_once_match_pinocchio_frame_jacobians(arm):
    """The vectorised kinematics against Pinocchio's own frame placements and
    LOCAL_WORLD_ALIGNED Jacobians, sphere by sphere: c = p_F + R_F o,
    J_c = J_F,lin - [R_F o]_x J_F,ang."""
    import pinocchio as pin
    spheres = RobotSpheres(arm, fruit_radius=0.04)
    model, data = arm.model, arm.model.createData()
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = np.clip(arm.q_home + rng.uniform(-1.5, 1.5, 6), arm.limits.q_min, arm.limits.q_max)
        s = spheres.evaluate(q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for i, spec in enumerate(ARM_SPHERES):
            fid = model.getFrameId(f"{arm.side}_{spec.frame}")
            pose = data.oMf[fid]
            jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            r = pose.rotation @ (np.array(spec.offset) + GRIPPER_OPEN * np.array(spec.slide))
            skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
            assert s.centres[i] == pytest.approx(pose.translation + r, abs=1e-12)
            assert s.jacobians[i] == pytest.approx(jac[:3] - skew @ jac[3:], abs=1e-12)
        tcp_jac = pin.getFrameJacobian(model, data, arm.tcp_frame, pin.LOCAL_WORLD_ALIGNED)
        assert s.tcp_position == pytest.approx(data.oMf[arm.tcp_frame].translation, abs=1e-12)
        assert s.tcp_jacobian == pytest.approx(tcp_jac[:3], abs=1e-12)
