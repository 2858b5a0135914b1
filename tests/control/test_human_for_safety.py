"""TrueHumanForSafety: the human model's truth as the safety filter's inputs."""

import numpy as np
import pytest

from give_drake.common.types import PalmState
from give_drake.control.human_for_safety import TrueHumanForSafety
from give_drake.station.human_model import KEYPOINT_FRAMES, Participant, add_human
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant


@pytest.fixture(scope="module")
def plant_and_human():
    plant = MultibodyPlant(0.001)
    human = add_human(plant, Parser(plant), Participant(name="p", hand_scale=1.1))
    plant.Finalize()
    return plant, human


def evaluate(plant, human, palm, width):
    system = TrueHumanForSafety(plant, human, hand_scale=1.1)
    context = system.CreateDefaultContext()
    poses = plant.get_body_poses_output_port().Eval(plant.CreateDefaultContext())
    system.GetInputPort("body_poses").FixValue(context, poses)
    system.GetInputPort("palm").FixValue(context, palm)
    system.GetInputPort("gripper_width").FixValue(context, [width])
    return (system.GetOutputPort("human_points").Eval(context),
            system.GetOutputPort("palm").Eval(context),
            system.GetOutputPort("delivering").Eval(context)[0])


def test_points_are_the_keypoints_phalanges_palm_and_forearm(plant_and_human):
    plant, human = plant_and_human
    points, _, _ = evaluate(plant, human, PalmState(), 0.1)
    context = plant.CreateDefaultContext()
    tip = plant.GetFrameByName(KEYPOINT_FRAMES[8], human).CalcPoseInWorld(context).translation()
    np.testing.assert_allclose(points.points[8], tip, atol=1e-9)
    assert points.valid and len(points.points) == len(points.radii) > 21 + 15 + 4
    assert points.radii[0] == pytest.approx(0.012 * 1.1)
    wrist = plant.GetBodyByName("forearm", human).EvalPoseInWorld(context).translation()
    assert np.min(np.linalg.norm(points.points - wrist, axis=1)) < 1e-9
    assert np.linalg.norm(points.points[-1] - wrist) == pytest.approx(0.30 * 1.1, abs=1e-6)


def _surface_samples(shape, count: int = 12) -> np.ndarray:
    """Points on a Box, Capsule (axis z) or Cylinder (axis z), in its frame."""
    from pydrake.geometry import Box, Capsule, Cylinder
    t = np.linspace(0.0, 1.0, count)
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        grid = np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3) * 2 - 1
        on_face = np.abs(grid).max(axis=1) == 1.0
        return grid[on_face] * half
    angle = 2 * np.pi * t[:, None]
    ring = np.hstack([np.cos(angle), np.sin(angle)]) * shape.radius()
    half = shape.length() / 2
    points = [np.hstack([ring, np.full((count, 1), z)]) for z in np.linspace(-half, half, count)]
    if isinstance(shape, Capsule):
        points.append([[0, 0, half + shape.radius()], [0, 0, -half - shape.radius()]])
    elif isinstance(shape, Cylinder):
        points += [np.hstack([ring * s, np.full((count, 1), z)]) for s in (0.5, 0.0) for z in (-half, half)]
    return np.vstack(points)


def test_the_spheres_cover_the_humans_collision_geometry():
    """Every sampled surface point of the human's proximity geometry (palm box,
    phalanx capsules, sleeve cylinder) lies inside some safety sphere: what
    the filter keeps clear is at least the human the checker measures."""
    from pydrake.geometry import Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    human = add_human(plant, Parser(plant), Participant(name="p", hand_scale=1.1))
    plant.Finalize()
    points, _, _ = evaluate(plant, human, PalmState(), 0.1)
    context = plant.CreateDefaultContext()
    inspector = scene_graph.model_inspector()
    worst, shapes = -np.inf, 0
    for body in (plant.get_body(i) for i in plant.GetBodyIndices(human)):
        frame = plant.GetBodyFrameIdIfExists(body.index())
        for geometry in inspector.GetGeometries(frame, Role.kProximity) if frame else ():
            X_WG = body.EvalPoseInWorld(context) @ inspector.GetPoseInFrame(geometry)
            samples = X_WG.multiply(_surface_samples(inspector.GetShape(geometry)).T).T
            gap = np.linalg.norm(samples[:, None] - points.points[None], axis=2) - points.radii[None]
            worst = max(worst, float(gap.min(axis=1).max()))
            shapes += 1
    assert shapes >= 16 and worst <= 1e-6, (shapes, worst)


def test_delivering_needs_an_open_palm_and_a_held_object(plant_and_human):
    plant, human = plant_and_human
    open_palm = PalmState(centre=np.array([0.9, -0.3, 0.94]), is_open=True)
    _, palm, delivering = evaluate(plant, human, open_palm, 0.06)
    assert delivering == 1.0 and palm.is_open and palm.valid
    np.testing.assert_allclose(palm.centre, [0.9, -0.3, 0.94])
    assert evaluate(plant, human, open_palm, 0.10)[2] == 0.0          # gripper empty
    assert evaluate(plant, human, PalmState(), 0.06)[2] == 0.0        # palm closed
