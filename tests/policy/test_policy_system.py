"""PolicySystem: schedule, observation, failure handling; the expert backend's decisions."""

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from give_drake.policy.expert import ExpertBackend, ExpertStage
from give_drake.station.human_actor import HumanPhase, PalmState
from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.policy.policy_system import PolicyConfig, PolicySystem, make_backend
from give_drake.scenario import load_scenario
from planning.action_chunk import ActionChunk
from planning.robot_model import ArmModel


class RecordingBackend:
    """A backend that holds the current TCP pose and remembers what it saw."""

    def __init__(self, fail_at=None, nan=False):
        self.observations, self.fail_at, self.nan = [], fail_at, nan
        self.arm = ArmModel("right")

    def reset(self):
        self.observations.clear()

    def act(self, obs):
        self.observations.append(obs)
        if self.fail_at is not None and obs.time >= self.fail_at:
            raise RuntimeError("backend exploded")
        pose = self.arm.tcp_pose(obs.arm_q)
        positions = np.tile(pose.translation, (4, 1))
        if self.nan:
            positions[2, 0] = np.nan
        return ActionChunk(obs.time, 0.1, positions, np.tile(pose.rotation, (4, 1, 1)),
                           np.full(4, 0.1))


@pytest.fixture(scope="module")
def scenario_and_plant(fruit_plant):
    scenario = load_scenario(DEFAULT_SCENARIO)
    return scenario, fruit_plant


def run(scenario, plant, backend, until=1.2):
    system = PolicySystem(plant, scenario, PolicyConfig(replan_period=0.5), backend=backend)
    context = system.CreateDefaultContext()
    arm = ArmModel("right")
    system.GetInputPort("arm_state").FixValue(context, np.r_[arm.q_home, np.zeros(6)])
    poses = [RigidTransform([0.1 * i, 0, 0]) for i in range(plant.num_bodies())]
    system.GetInputPort("body_poses").FixValue(context, poses)
    system.GetInputPort("human_phase").FixValue(context, HumanPhase.POINTING)
    system.GetInputPort("instruction").FixValue(context, "hand me the target object")
    Simulator(system, context).AdvanceTo(until)
    return system, context


def test_replans_on_schedule_with_the_observation(scenario_and_plant):
    backend = RecordingBackend()
    system, context = run(*scenario_and_plant, backend)
    assert [round(o.time, 6) for o in backend.observations] == [0.0, 0.5, 1.0]
    obs = backend.observations[-1]
    assert obs.instruction == "hand me the target object"
    assert obs.human_phase == HumanPhase.POINTING
    assert set(obs.object_poses) == {"peach", "mango", "carrot"}
    chunk = system.GetOutputPort("action_chunk").Eval(context)
    assert chunk.start_time == pytest.approx(1.0) and chunk.horizon == 4
    assert system.GetOutputPort("policy_error").Eval(context)[0] == 0.0
    assert system.GetOutputPort("policy_compute_time").Eval(context)[0] >= 0.0


@pytest.mark.parametrize("backend", [RecordingBackend(fail_at=0.5), RecordingBackend(nan=True)],
                         ids=["raises", "nan_chunk"])
def test_a_failing_backend_holds_the_robot_and_reports(scenario_and_plant, backend):
    system, context = run(*scenario_and_plant, backend)
    assert system.GetOutputPort("policy_error").Eval(context)[0] == 1.0
    assert system.GetOutputPort("action_chunk").Eval(context).is_empty
    assert len(backend.observations) == (2 if backend.fail_at else 1)   # no calls after


class ObservingBackend(RecordingBackend):
    """A backend that also looks at every frame (``observe_period``)."""

    observe_period = 0.1

    def __init__(self, fail_observe_at=None):
        super().__init__()
        self.frames, self.fail_observe_at = [], fail_observe_at

    def observe(self, obs):
        self.frames.append(round(obs.time, 6))
        if self.fail_observe_at is not None and obs.time >= self.fail_observe_at:
            raise RuntimeError("observe exploded")


def test_a_backend_with_an_observe_period_sees_every_frame_between_replans(scenario_and_plant):
    backend = ObservingBackend()
    system, context = run(*scenario_and_plant, backend)
    assert backend.frames == [round(0.1 * k, 6) for k in range(12)]
    assert [round(o.time, 6) for o in backend.observations] == [0.0, 0.5, 1.0]


def test_a_failing_observe_is_reported_at_the_next_replan(scenario_and_plant):
    backend = ObservingBackend(fail_observe_at=0.3)
    system, context = run(*scenario_and_plant, backend)
    assert system.GetOutputPort("policy_error").Eval(context)[0] == 1.0
    assert "observe exploded" in system.error_reason(context)
    assert "t=0.50" in system.error_reason(context)
    assert backend.frames[-1] == 0.3                 # no more looks after the failure


def test_unknown_backend_is_a_clear_error(scenario_and_plant):
    scenario, plant = scenario_and_plant
    with pytest.raises(ValueError, match="field 'policy.backend': unknown backend 'magic'"):
        make_backend(plant, scenario, PolicyConfig(backend="magic"))


def test_expert_waits_for_stable_pointing_then_plans_from_the_tcp(scenario_and_plant):
    scenario, _ = scenario_and_plant
    expert = ExpertBackend(scenario, PolicyConfig())
    arm = ArmModel("right")
    fruits = {p.name: RigidTransform([*scenario.object_xy(p), 0.755]) for p in scenario.objects}

    def observe(t, phase):
        from give_drake.policy.policy_system import PolicyObservation
        return PolicyObservation(time=t, arm_q=arm.q_home, arm_v=np.zeros(6),
                                 object_poses=fruits, human_phase=phase, palm=PalmState())

    assert expert.act(observe(0.0, HumanPhase.RELAXED)).is_empty
    assert expert.act(observe(0.5, HumanPhase.POINTING)).is_empty
    assert expert.act(observe(1.0, HumanPhase.POINTING)).is_empty       # 0.5 s < 1.0 s
    chunk = expert.act(observe(1.5, HumanPhase.POINTING))
    assert expert.stage == ExpertStage.GRASP and chunk.validation_error() is None
    np.testing.assert_allclose(chunk.tcp_positions[0], arm.tcp_pose(arm.q_home).translation,
                               atol=1e-6)
    assert chunk.gripper[0] == pytest.approx(0.1)


def test_a_late_expert_starts_start_delay_after_deciding_whatever_the_hand_does(scenario_and_plant):
    import dataclasses as dc

    from give_drake.policy.config import ExpertConfig
    from give_drake.policy.policy_system import PolicyObservation
    scenario, _ = scenario_and_plant
    expert = ExpertBackend(scenario, PolicyConfig(), dc.replace(ExpertConfig(), start_delay=2.0))
    arm = ArmModel("right")
    fruits = {p.name: RigidTransform([*scenario.object_xy(p), 0.755]) for p in scenario.objects}

    def act(t, phase):
        return expert.act(PolicyObservation(time=t, arm_q=arm.q_home, arm_v=np.zeros(6),
                                            object_poses=fruits, human_phase=phase, palm=PalmState()))

    act(0.5, HumanPhase.POINTING)
    assert act(1.5, HumanPhase.POINTING).is_empty                   # decided at 1.5 s
    assert act(2.5, HumanPhase.LOWERED).is_empty                    # the hand goes down
    assert act(3.4, HumanPhase.LOWERED).is_empty and expert.stage == ExpertStage.WAIT
    assert not act(3.5, HumanPhase.LOWERED).is_empty and expert.stage == ExpertStage.GRASP


def test_the_expert_perturbs_only_what_it_executes_while_delivering(scenario_and_plant):
    """With execution noise (DART) the expert executes an offset chunk while
    delivering and keeps the plan's own chunk as ``intended_chunk`` (what
    ``collect`` records); in the other stages both are the plan's."""
    import dataclasses as dc
    from give_drake.policy.config import ExecutionNoiseConfig, ExpertConfig
    scenario, _ = scenario_and_plant
    expert = ExpertBackend(scenario, PolicyConfig(), dc.replace(
        ExpertConfig(), execution_noise=ExecutionNoiseConfig(std=0.02)))
    plan = ActionChunk(1.0, 0.1, np.tile([0.5, -0.3, 1.0], (16, 1)), np.tile(np.eye(3), (16, 1, 1)), np.zeros(16))
    expert.stage = ExpertStage.GRASP
    assert expert.executed(plan, ExpertStage.WAIT, 1.0) is plan and expert.intended_chunk is plan
    expert.stage = ExpertStage.DELIVER
    moved = expert.executed(plan, ExpertStage.HOLD, 1.0)                  # the stage starts at 1.0 s
    later = dc.replace(plan, start_time=2.0)
    moved_later = expert.executed(later, ExpertStage.DELIVER, 2.0)
    assert expert.intended_chunk is later
    assert moved.tcp_positions[0] == pytest.approx(plan.tcp_positions[0])   # ramps in from the stage start
    assert np.abs(moved_later.tcp_positions - later.tcp_positions).max() > 1e-3
    assert moved_later.gripper == pytest.approx(later.gripper)
    # The plan's clock compares the plan with the TCP less the offset it executed: not lag.
    from give_drake.policy.policy_system import PolicyObservation
    obs = PolicyObservation(time=2.0, arm_q=ArmModel("right").q_home, arm_v=np.zeros(6))
    shift = expert.noise.offsets([2.0], 1.0)[0]
    assert np.abs(shift).max() > 1e-3
    assert expert.measured_tcp(obs) == pytest.approx(ArmModel("right").tcp_pose(obs.arm_q).translation - shift)

