"""Simple self clearance: the gripper (and held fruit) keep clear of the
chest and head boxes of ``torso_link3`` (the same boxes as the URDF's
collision geometry, placed with the arm model's locked torso); CBF form, see
``box_clearance``.

The arm's link spheres (``last_resort_groups``, margin ``arm_margin``) count
only in the filter's least-shortfall QP: there the arm backs away from a
person as well as it can, and the independent checker found it then swung
the upper arm into the chest (3 cm).  In normal steps they are left out: the
upper-arm spheres overshoot their box by 3.3 cm and would block the expert's
reach to the table."""

from dataclasses import dataclass, field

import numpy as np

from planning.robot_model import ArmModel
from planning.safety.barrier import BarrierConfig
from planning.safety.constraints.base import StepContext
from planning.safety.constraints.box_clearance import SphereBoxClearance
from planning.safety.geometry import Box
from planning.safety.config import SelfClearanceConfig

# (name, frame, centre in frame, size) -- from models/generate_r1_lite.py.
BODY_BOXES = (
    ("chest", "torso_link3", (0.0, 0.0, 0.22), (0.20, 0.46, 0.44)),
    ("head", "torso_link3", (-0.04, 0.0, 0.60), (0.16, 0.20, 0.16)),
)




def body_boxes(arm: ArmModel) -> list[Box]:
    """World boxes of the chest and head at the arm model's locked torso."""
    boxes = []
    for name, frame, centre, size in BODY_BOXES:
        pose = arm.frame_pose(arm.q_home, frame)      # the torso does not move with the arm
        boxes.append(Box(pose.act(np.array(centre)), pose.rotation.copy(), np.array(size) / 2))
    return boxes


class SelfClearance(SphereBoxClearance):
    name = "self_clearance"

    def __init__(self, arm: ArmModel, sphere_groups, config: SelfClearanceConfig | None = None):
        self.config = config or SelfClearanceConfig()
        groups = list(self.config.groups) + [g for g in self.config.last_resort_groups
                                             if g not in self.config.groups]
        super().__init__(body_boxes(arm), sphere_groups, groups, self.config.margin, self.config.barrier,
                         {g: self.config.arm_margin for g in self.config.last_resort_groups})
        normal = np.isin(np.asarray(sphere_groups)[self._pair_sphere], list(self.config.groups))
        self._normal_rows = normal

    def rows_in_use(self, context: StepContext):
        return True if context.last_resort else self._normal_rows
