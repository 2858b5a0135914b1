import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def arm():
    """The right arm's Pinocchio model (read-only in tests that share it)."""
    from planning.robot_model import ArmModel
    return ArmModel()

