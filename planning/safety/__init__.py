"""The safety filter: an OSQP QP per control step on the arm's joint velocity.

``SafetyFilter`` (filter.py) assembles the rows of the constraints in
``constraints/`` into one QP (qp.py) and integrates its own command state;
``HumanPoints`` / ``PalmState`` (inputs.py) describe the human.
"""

from planning.safety.barrier import BarrierConfig
from planning.safety.filter import (FilterInputs, FilterMemory, SafetyDiagnostics, SafetyFilter,
                                    SafetyFilterConfig, SafetyOutput)
from planning.safety.inputs import HumanPoints, PalmState, capsule_points
from planning.safety.palm_funnel import PalmFunnelConfig, ReleaseFunnel
from planning.safety.qp import OsqpConfig, SafetyQp
from planning.safety.spheres import ARM_SPHERES, RobotSpheres, SphereSpec

__all__ = [
    "ARM_SPHERES", "BarrierConfig", "FilterInputs", "FilterMemory", "HumanPoints", "OsqpConfig",
    "PalmFunnelConfig", "PalmState", "ReleaseFunnel", "RobotSpheres", "SafetyDiagnostics",
    "SafetyFilter", "SafetyFilterConfig", "SafetyOutput", "SafetyQp", "SphereSpec", "capsule_points",
]
