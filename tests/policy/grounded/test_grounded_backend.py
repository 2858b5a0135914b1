"""The grounded backend in a PolicySystem with the privileged ports unconnected:
it picks the object the ray grounds once the pointing phase's instruction arrives."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from grounded_scene import FRUITS, TABLE_HEIGHT, X_WC, pixel_of, render
from give_drake.common.hand_types import HandObservation
from give_drake.common.paths import DEFAULT_SCENARIO, MODELS_DIR
from give_drake.policy.expert import ExpertStage
from give_drake.policy.grounded.backend import GroundedBackend
from give_drake.policy.policy_system import PolicySystem
from give_drake.prompt.sip_parser import SemanticTuple, compose_instruction
from give_drake.scenario import load_scenario
from planning.robot_model import ArmModel

PRIVILEGED = ("body_poses", "human_phase", "palm")


@pytest.fixture(scope="module")
def system_and_context():
    scenario = load_scenario(DEFAULT_SCENARIO)
    scenario.policy.backend, scenario.vgp.mode = "grounded", "ray"
    plant = MultibodyPlant(0.0)
    for fruit in FRUITS:
        Parser(plant).AddModels(str(MODELS_DIR / f"{fruit}.sdf"))
    plant.Finalize()
    system = PolicySystem(plant, scenario, scenario.policy)
    context = system.CreateDefaultContext()
    rgb, depth = render()
    image, depth_image = ImageRgba8U(640, 480), ImageDepth32F(640, 480)
    image.mutable_data[:, :, :3], image.mutable_data[:, :, 3] = rgb, 255
    depth_image.mutable_data[:, :, 0] = depth
    (x, y), r = FRUITS["mango"]
    mango_px = pixel_of([x, y, TABLE_HEIGHT + r])
    hand = HandObservation(hand_present=True, keypoints_px=np.tile(mango_px - [0, 150], (21, 1)),
                           confidence=np.ones(21), gesture="pointing")
    fixed = {"arm_state": np.r_[ArmModel("right").q_home, np.zeros(6)], "head_rgb": image,
             "head_depth": depth_image, "head_camera_pose": RigidTransform(X_WC),
             "hand_observation": hand, "ray_endpoint_px": np.r_[mango_px, 1.0],
             "ray_hit_W": [np.nan, np.nan, np.nan, 0.0], "instruction": scenario.prompt.base_instruction}
    for name, value in fixed.items():
        system.GetInputPort(name).FixValue(context, value)
    return system, context, scenario


def test_picks_the_grounded_object_when_the_pointing_instruction_arrives(system_and_context):
    system, context, scenario = system_and_context
    assert not any(system.GetInputPort(p).HasValue(context) for p in PRIVILEGED)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.6)                      # frames at 0, 0.1, ..., 0.5; no SIP reply yet
    backend: GroundedBackend = system.backend
    assert backend.stage == ExpertStage.WAIT and backend.votes == ["mango"] * 6   # a vote per frame, not per replan (2)
    assert system.GetOutputPort("action_chunk").Eval(context).is_empty
    reply = SemanticTuple("The human is pointing with the index finger toward the target object.",
                          "Pick it up.")
    system.GetInputPort("instruction").FixValue(
        context, compose_instruction(scenario.prompt.base_instruction, reply))
    simulator.AdvanceTo(1.1)
    assert backend.stage == ExpertStage.GRASP and backend.target == "mango"
    assert system.GetOutputPort("policy_error").Eval(context)[0] == 0.0
    chunk = system.GetOutputPort("action_chunk").Eval(context)
    assert not chunk.is_empty and chunk.start_time == pytest.approx(1.0)
    # The plan's descent ends over the mango the camera localised.
    descend = next(s for s in backend.timeline.segments if s.label == "descend")
    grasp_tcp = backend.arm.tcp_pose(backend.timeline.q_at(descend.end)).translation
    np.testing.assert_allclose(grasp_tcp[:2], FRUITS["mango"][0], atol=0.015)


def test_never_reads_the_scenarios_handover_palm_or_target():
    """The scenario's handover palm and target are the simulator's truth: moving
    them changes nothing the grounded backend plans from."""
    from give_drake.policy.config import PolicyConfig

    def backend_for(palm, target):
        scenario = load_scenario(DEFAULT_SCENARIO)
        scenario.human.handover_palm_position, scenario.target = palm, target
        return GroundedBackend(scenario, PolicyConfig())
    a = backend_for([0.92, -0.30, 0.94], "peach")
    b = backend_for([0.50, 0.40, 1.60], "carrot")
    assert a.target is None and b.target is None
    np.testing.assert_array_equal(a.expected_palm, b.expected_palm)
    assert a.expected_palm[2] == pytest.approx(load_scenario(DEFAULT_SCENARIO).table.height + 0.22)


def test_the_held_object_waits_low_below_the_cameras_view_of_the_palm():
    from give_drake.policy.config import PolicyConfig
    scenario = load_scenario(DEFAULT_SCENARIO)
    backend = GroundedBackend(scenario, PolicyConfig())
    lifted = np.array([0.715, -0.195, 0.913])
    assert backend.staging_allowed(lifted, lifted)
    assert not backend.staging_allowed(lifted + [0, 0, 0.05], lifted)
    scenario.grounded.wait_raise_max = 0.1
    assert GroundedBackend(scenario, PolicyConfig(), scenario.grounded).staging_allowed(
        lifted + [0, 0, 0.05], lifted)
