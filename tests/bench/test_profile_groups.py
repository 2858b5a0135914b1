"""Grouping a sampled profile by system: phases, the rendering rule, leaf-most claims."""

from give_drake.bench.profile_groups import (FRAMEWORK, group_of, markdown_table, parse_raw,
                                             phase_of, summarize)

MAIN = "<module> (give_drake/simulate.py:81)"
SIM = "advance (give_drake/diagram/episode.py:252)"
STEP = "drake::systems::Simulator<double>::AdvanceTo (libdrake.so)"


def stack(*frames):
    return ";".join((MAIN, SIM, STEP) + frames)


RAW = [
    stack("drake::systems::sensors::RgbdSensor::CalcColorImage (libdrake.so)",
          "drake::geometry::internal::GeometryState<double>::FullPoseUpdate (libdrake.so)") + " 5",
    stack("drake::multibody::MultibodyPlant<double>::CalcStepUnrestricted (libdrake.so)",
          "malloc (libc.so.6)") + " 3",
    stack("HandGestureSystem._update (give_drake/perception/hand_gesture_system.py:321)",
          "drake::multibody::MultibodyPlant<double>::EvalBodyPoses (libdrake.so)") + " 2",
    stack("HandGestureSystem._update (give_drake/perception/hand_gesture_system.py:321)",
          "forward (torch/nn/modules/module.py:10)", "sgemm (libtorch_cpu.so)") + " 4",
    stack("SafetyFilterSystem._calc (give_drake/control/safety_filter_system.py:90)",
          "solve (planning/safety/qp.py:12)", "osqp_solve (osqp.so)") + " 2",
    stack("drake::systems::AbstractValues::SetFrom (libdrake.so)") + " 1",
    ";".join((MAIN, "main (give_drake/simulate.py:60)", "import torch (torch/__init__.py:1)")) + " 7",
    ";".join((MAIN, "_write_outputs (give_drake/diagram/episode.py:270)", "write (libc.so.6)")) + " 2",
    "thread_main (meshcat.py:1);poll (libc.so.6) 9",        # not the main thread
    "garbage line",
]


def test_phases_groups_and_shares():
    summary = summarize(parse_raw(RAW), samples_per_s=10)
    assert summary.phases == {"simulation": 17, "start-up": 7, "outputs": 2}
    assert summary.groups == {"rendering": 5, "physics": 5, "perception": 4,
                              "safety filter": 2, FRAMEWORK: 1}
    shares = summary.shares()
    assert abs(sum(shares.values()) - 1.0) < 1e-12
    assert list(shares)[0] in ("rendering", "physics")
    assert summary.seconds(summary.simulation_samples) == 1.7
    assert ("perception: sgemm (libtorch_cpu.so)", 4) in summary.top_functions
    assert summary.physics_parts == {"kinematics, dynamics, other": 5}
    assert summary.state_copies == 1


def test_everything_under_a_render_call_is_rendering():
    frames = stack("drake::systems::sensors::RgbdSensor::CalcDepthImage32F (libdrake.so)",
                   "drake::geometry::internal::ProximityEngine (libdrake.so)").split(";")
    assert group_of(frames)[0] == "rendering"


def test_a_weak_leaf_counts_for_the_system_that_called_it():
    frames = stack("GiveRecorder._record_tick (give_drake/diagram/give_recorder.py:80)",
                   "array_assign (numpy/_core/multiarray.so)").split(";")
    assert group_of(frames)[0] == "recording"
    assert phase_of(frames) == "simulation"


def test_markdown_table_has_one_column_per_profile():
    a = summarize(parse_raw(RAW), 10)
    table = markdown_table({"on": a, "off": a}).splitlines()
    assert table[0] == "| group | on share | off share |"
    assert any(line.startswith("| rendering | 29.4% | 29.4% |") for line in table)
