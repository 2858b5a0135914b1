import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator

from give_drake.control.safety_filter_system import SafetyFilterSystem
from planning.safety import HumanPoints, PalmState, SafetyDiagnostics, SafetyFilterConfig


def fixed_system(arm, config=None, command=None, width=0.1):
    system = SafetyFilterSystem(arm, config)
    context = system.CreateDefaultContext()
    q = arm.q_home
    system.GetInputPort("arm_state").FixValue(context, np.r_[q, np.zeros(6)])
    system.GetInputPort("arm_command").FixValue(context, np.r_[q, np.zeros(12)] if command is None else command)
    system.GetInputPort("gripper_state").FixValue(context, [width])
    system.GetInputPort("gripper_command").FixValue(context, [width])
    return system, context


def test_ports_have_the_documented_names_and_sizes(arm):
    system = SafetyFilterSystem(arm)
    sizes = {"arm_command": 18, "arm_state": 12, "gripper_command": 1, "gripper_state": 1, "delivering": 1}
    for name, size in sizes.items():
        assert system.GetInputPort(name).size() == size
    assert isinstance(system.GetInputPort("human_points").Allocate().get_value(), HumanPoints)
    assert isinstance(system.GetInputPort("palm").Allocate().get_value(), PalmState)
    assert system.GetOutputPort("arm_desired_state").size() == 12
    assert system.GetOutputPort("gripper_desired").size() == 1
    assert isinstance(system.GetOutputPort("diagnostics").Allocate().get_value(), SafetyDiagnostics)
    assert not system.HasAnyDirectFeedthrough()


def test_initialises_at_the_measured_state_and_tracks_a_command(arm):
    goal = arm.q_home + np.array([0.1, 0.05, -0.1, 0.1, -0.1, 0.1])    # wrist turned away from the chest
    system, context = fixed_system(arm, command=np.r_[goal, np.zeros(12)])
    simulator = Simulator(system, context)
    simulator.Initialize()
    assert system.GetOutputPort("arm_desired_state").Eval(context)[:6] == pytest.approx(arm.q_home)
    simulator.AdvanceTo(1.5)
    # The measured state is fixed (the plant is absent): the filter integrates its own state.
    assert system.GetOutputPort("arm_desired_state").Eval(context)[:6] == pytest.approx(goal, abs=2e-3)
    diagnostics = system.GetOutputPort("diagnostics").Eval(context)
    assert diagnostics.safe_stop_reason == "" and not diagnostics.resynced
    assert system.GetOutputPort("gripper_desired").Eval(context)[0] == pytest.approx(0.1)


def test_nan_command_reports_a_safe_stop(arm):
    system, context = fixed_system(arm, command=np.full(18, np.nan))
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.05)
    assert system.GetOutputPort("diagnostics").Eval(context).safe_stop_reason == "non-finite arm_command"
    assert system.GetOutputPort("arm_desired_state").Eval(context) == pytest.approx(np.r_[arm.q_home, np.zeros(6)])


def test_human_palm_and_delivering_ports_reach_the_filter(arm):
    config = yaml_load_typed(schema=SafetyFilterConfig, data="{human_clearance: {d_min: 0.06}, kp: 8.0}")
    assert config.human_clearance.d_min == 0.06 and config.kp == 8.0
    system, context = fixed_system(arm, config, width=0.06)
    tcp = arm.tcp_pose(arm.q_home).translation
    system.GetInputPort("gripper_command").FixValue(context, [0.1])           # wants to release
    system.GetInputPort("human_points").FixValue(
        context, AbstractValue.Make(HumanPoints(np.array([tcp + [0, 0.3, 0]]), np.array([0.03]), True)))
    system.GetInputPort("palm").FixValue(context, AbstractValue.Make(
        PalmState(tcp - [0, 0.25, 0.1], np.array([0, 0, 1.0]), True, True)))
    system.GetInputPort("delivering").FixValue(context, [1.0])
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.05)
    diagnostics = system.GetOutputPort("diagnostics").Eval(context)
    assert diagnostics.holding and diagnostics.gripper_blocked               # not over the palm: no release
    assert diagnostics.separation < 0.3 and diagnostics.above_palm_branch != ""
    assert system.GetOutputPort("gripper_desired").Eval(context)[0] == pytest.approx(0.06)
    record = system.record(context)                                          # the episode remembers it
    assert record["release_blocked_steps"] >= 4 and record["first_release_blocked_time_s"] == pytest.approx(0.0, abs=0.011)


def test_the_record_counts_safe_stops_with_their_reason_and_first_time(arm):
    system, context = fixed_system(arm)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.1)
    clean = system.record(context)
    assert clean["steps"] >= 10 and clean["safe_stops"] == {} and clean["fallback_steps"] == {}
    assert clean["release_blocked_steps"] == 0 and clean["first_release_blocked_time_s"] is None
    assert clean["close_blocked_steps"] == 0
    system.GetInputPort("arm_command").FixValue(context, np.full(18, np.nan))
    simulator.AdvanceTo(0.2)
    stops = system.record(context)["safe_stops"]
    assert list(stops) == ["non-finite arm_command"]
    entry = stops["non-finite arm_command"]
    assert 0.1 <= entry["first_time_s"] <= 0.115 and entry["steps"] >= 9
    # A fresh context starts a fresh record.
    assert system.record(system.CreateDefaultContext())["steps"] == 0


def test_the_gripper_stays_open_while_a_finger_is_between_its_pads(arm):
    system, context = fixed_system(arm)                                      # open, at rest
    between = system.filter.jaws.box(arm.q_home, 0.05).centres[0]
    system.GetInputPort("human_points").FixValue(
        context, AbstractValue.Make(HumanPoints(between[None], np.array([0.006]), True)))
    system.GetInputPort("gripper_command").FixValue(context, [0.0])           # the policy closes
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.05)
    assert system.GetOutputPort("gripper_desired").Eval(context)[0] == pytest.approx(0.1)
    assert system.GetOutputPort("diagnostics").Eval(context).gripper_close_blocked
    assert system.record(context)["close_blocked_steps"] >= 4
