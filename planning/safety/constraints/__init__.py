"""The safety filter's constraints, one class per module (see ``base``)."""

from planning.safety.constraints.above_palm import AbovePalm, AbovePalmConfig
from planning.safety.constraints.base import NV, NX, SLACK, Constraint, StepContext, StepState
from planning.safety.constraints.gripper_interlock import GripperInterlock, GripperInterlockConfig
from planning.safety.constraints.human_clearance import HumanClearance, HumanClearanceConfig
from planning.safety.constraints.joint_acceleration_limit import (JointAccelerationLimit,
                                                                 JointAccelerationLimitConfig)
from planning.safety.constraints.joint_position_limit import JointPositionLimit, JointPositionLimitConfig
from planning.safety.constraints.joint_velocity_limit import JointVelocityLimit, JointVelocityLimitConfig
from planning.safety.constraints.self_clearance import SelfClearance, SelfClearanceConfig
from planning.safety.constraints.speed_separation import SpeedSeparation, SpeedSeparationConfig
from planning.safety.constraints.table_clearance import TableClearance, TableClearanceConfig
