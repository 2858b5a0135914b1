"""planning.expert_plans.ClearanceModel.of_body: the gripper against the chest and head."""

import numpy as np

from planning.expert_plans import ClearanceModel
from planning.robot_model import ArmModel
from planning.safety.constraints.self_clearance import body_boxes
from planning.safety.geometry import sphere_box_clearance
from planning.safety.spheres import ARM_SPHERES, RobotSpheres


def test_of_body_measures_the_chosen_groups_against_every_body_box():
    arm = ArmModel("right")
    spheres = RobotSpheres(arm, ARM_SPHERES, fruit_radius=0.04)
    model = ClearanceModel.of_body(arm, spheres, ("gripper",))
    boxes = body_boxes(arm)
    assert [name for name, _, _ in model.obstacles] == [f"body{i}" for i in range(len(boxes))]
    q = arm.q_home
    state = spheres.evaluate(q)
    gripper = spheres.mask("gripper")
    expected = min(float(np.min(sphere_box_clearance(state.centres[gripper], state.radii[gripper], box)[0]))
                   for box in boxes)
    clearance, nearest = model.clearance(q[None, :])
    assert clearance == expected and nearest.startswith("body")
    # A wider sphere group can only come closer.
    assert ClearanceModel.of_body(arm, spheres, ("gripper", "arm")).clearance(q[None, :])[0] <= clearance
