import os
import sys
from pathlib import Path

# Under pytest-xdist (make test runs 2 workers on 2 cores) each worker keeps to
# one thread, so torch and BLAS do not oversubscribe the cores.
if os.environ.get("PYTEST_XDIST_WORKER"):
    for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

# The repository (for give_drake / planning) and tests/ (for the shared helpers).
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def arm():
    """The right arm's Pinocchio model (read-only in tests that share it)."""
    from planning.robot_model import ArmModel
    return ArmModel()



@pytest.fixture(scope="session")
def fruit_plant():
    """A finalized MultibodyPlant holding only the three fruits (the bodies a
    PolicySystem looks up by name); read-only in the tests that share it."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from give_drake.common.paths import MODELS_DIR

    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    for fruit in ("peach", "mango", "carrot"):
        parser.AddModels(str(MODELS_DIR / f"{fruit}.sdf"))
    plant.Finalize()
    return plant
