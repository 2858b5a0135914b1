"""EpisodeMonitor: staged metrics and flags on scripted trajectories.

The scripted episodes fix the monitor's inputs sample by sample: body poses of
the station plant (TCP and fruits placed by the script), gripper width, human
phase and palm.  Human contact comes from real contacts in a tiny plant.
"""

import dataclasses as dc
import json

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import (AddCompliantHydroelasticProperties, AddContactMaterial,
                              AddRigidHydroelasticProperties, Box, ProximityProperties, Sphere)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import (AddMultibodyPlant, ContactResults, CoulombFriction,
                                     MultibodyPlantConfig)
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from give_drake.monitoring.episode_monitor import EpisodeMonitor, EpisodeMetrics, MonitorConfig
from give_drake.station.human_actor import HumanPhase, PalmState
from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.scenario import ObjectPlacement, Scenario, load_scenario
from give_drake.station.builder import MakeGiveStation, station_plant

PERIOD = MonitorConfig().update_period
OPEN, CLOSED = 0.10, 0.07
PALM = np.array([0.90, -0.38, 0.94])
HOME = np.array([0.527, -0.336, 0.981])
PEACH = np.array([0.68, 0.02, 0.755])
MANGO = np.array([0.72, -0.20, 0.755])
CARROT = np.array([0.68, -0.42, 0.735])
LIFTED = PEACH + [0, 0, 0.10]
ABOVE_PALM = PALM + [0, 0, 0.08]
ON_PALM = PALM + [0, 0, 0.035]


@pytest.fixture(scope="module")
def station():
    scenario = load_scenario(DEFAULT_SCENARIO)
    scenario.head_camera.enabled = False
    scenario.wrist_camera.enabled = False
    return scenario, station_plant(MakeGiveStation(scenario))


def lerp(t, t0, t1, a, b):
    s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
    return np.asarray(a, float) + s * (np.asarray(b, float) - np.asarray(a, float))


def human_phase(t, palm_at=6.5):
    if t < palm_at - 1.5:
        return HumanPhase.LOWERED
    return HumanPhase.TO_HANDOVER if t < palm_at else HumanPhase.PALM_OPEN


def successful(t):
    """Approach the peach, grasp, lift, wait for the palm, deliver, release, retreat."""
    if t < 1.0:
        tcp = lerp(t, 0.0, 1.0, HOME, PEACH + [0, 0, 0.10])
    elif t < 2.5:
        tcp = lerp(t, 1.0, 2.0, PEACH + [0, 0, 0.10], PEACH)
    elif t < 7.0:
        tcp = lerp(t, 2.5, 3.0, PEACH, LIFTED)
    elif t < 9.5:
        tcp = lerp(t, 7.0, 9.0, LIFTED, ABOVE_PALM)
    else:
        tcp = lerp(t, 9.5, 10.0, ABOVE_PALM, ABOVE_PALM + [0, 0, 0.15])
    width = float(lerp(t, 2.0, 2.5, [OPEN], [CLOSED])[0]) if t < 9.0 else \
        float(lerp(t, 9.0, 9.3, [CLOSED], [OPEN])[0])
    if t < 2.5:
        peach = PEACH
    elif t < 9.1:
        peach = tcp
    else:
        peach = lerp(t, 9.1, 9.3, ABOVE_PALM, ON_PALM)
    return dict(tcp=tcp, width=width, phase=human_phase(t), fruits={"peach": peach})


class ScriptedEpisode:
    """The monitor alone, its inputs fixed from ``script(t)`` at every sample."""

    def __init__(self, scenario, plant, config=None, optional_inputs=None):
        self.monitor = EpisodeMonitor(plant, scenario, config or MonitorConfig())
        self.context = self.monitor.CreateDefaultContext()
        self.simulator = Simulator(self.monitor, self.context)
        self.plant = plant
        default_context = plant.CreateDefaultContext()
        self.base_poses = list(plant.get_body_poses_output_port().Eval(default_context))
        frame = plant.GetFrameByName("right_gripper_tcp")
        self.tcp_body = int(frame.body().index())
        self.X_TB = frame.GetFixedPoseInBodyFrame().inverse()
        self.rest = {"peach": PEACH, "mango": MANGO, "carrot": CARROT}
        self.optional_inputs = optional_inputs or (lambda t: {})
        self.monitor.GetInputPort("contact_results").FixValue(self.context, ContactResults())
        self.snapshots = []
        self.samples = 0

    def poses(self, tcp, fruits, R_WT=None):
        poses = list(self.base_poses)
        X_WT = RigidTransform(R_WT or RotationMatrix(), np.asarray(tcp, float))
        poses[self.tcp_body] = X_WT @ self.X_TB
        for name, rest in self.rest.items():
            index = int(self.plant.GetBodyByName(name).index())
            poses[index] = RigidTransform(np.asarray(fruits.get(name, rest), float))
        return poses

    def run(self, script, until):
        """Sample ``script`` every PERIOD from where the last run stopped to ``until``."""
        monitor, context = self.monitor, self.context
        for k in range(self.samples, int(round(until / PERIOD)) + 1):
            t = k * PERIOD
            sample = script(t)
            phase = sample["phase"]
            monitor.GetInputPort("body_poses").FixValue(
                context, self.poses(sample["tcp"], sample["fruits"], sample.get("R_WT")))
            monitor.GetInputPort("gripper_width").FixValue(context, [sample["width"]])
            monitor.GetInputPort("human_phase").FixValue(context, phase)
            monitor.GetInputPort("palm").FixValue(context, PalmState(
                centre=PALM.copy(), is_open=phase in (HumanPhase.PALM_OPEN, HumanPhase.DONE)))
            for name, value in self.optional_inputs(t).items():
                monitor.GetInputPort(name).FixValue(context, [value])
            self.simulator.AdvanceTo(t + PERIOD / 2)     # handles the update at t
            self.snapshots.append((t, self.metrics()))
            self.samples = k + 1
        return self.results()

    def metrics(self) -> EpisodeMetrics:
        return self.monitor.GetOutputPort("metrics").Eval(self.context)

    def output(self, name):
        return self.monitor.GetOutputPort(name).Eval(self.context)[0]

    def results(self):
        return self.monitor.results(self.context)

    def first_time(self, stage):
        return next((t for t, m in self.snapshots if getattr(m, stage)), None)


def raised_flags(results):
    return {name for name, value in results["flags"].items() if value}


def test_successful_episode_reaches_every_stage_in_order(station):
    episode = ScriptedEpisode(*station)
    results = episode.run(successful, 11.0)
    assert results["stages"] == dict(identify=True, grasp=True, react=True, handover=True)
    assert raised_flags(results) == set() and results["failure"] is None
    times = [episode.first_time(s) for s in ("identify", "grasp", "react", "handover")]
    assert times == sorted(times) and len(set(times)) == 4
    assert 1.4 < times[0] < 1.6                  # TCP within 5 cm of the peach centre
    timings, events = results["timings"], results["events"]
    assert timings["time_to_identify"] == pytest.approx(times[0])
    assert 2.7 < timings["time_to_grasp"] < 2.8  # lifted 5 cm at 2.75 s
    assert events["grasp_time"] == pytest.approx(timings["time_to_grasp"] + 1.0, abs=PERIOD)
    assert events["palm_visible_time"] == pytest.approx(6.5)
    assert 0.5 < timings["time_to_react"] < 1.0  # moves at 7.0, 5 cm closer by ~7.3
    assert 9.0 < events["release_time"] < 9.3
    place = results["release_place"]       # released from the TCP 8 cm over the palm centre
    assert place["radius"] < 0.01 and 0.04 < place["height"] <= 0.08
    assert timings["time_to_handover"] == pytest.approx(events["release_time"] - 6.5)
    assert events["handover_time"] == pytest.approx(events["rest_start_time"] + 1.0, abs=PERIOD)
    assert timings["policy_compute_time"] is None
    assert episode.output("object_on_palm") == 1.0
    assert json.loads(json.dumps(results)) == results


def test_robot_has_object_while_the_confirmed_grasp_holds(station):
    episode = ScriptedEpisode(*station)
    episode.run(successful, 5.0)
    assert episode.output("robot_has_object") == 1.0 and episode.output("object_on_palm") == 0.0
    episode.run(successful, 9.5)                 # after the release
    assert episode.output("robot_has_object") == 0.0


def test_metrics_output_is_a_copy_of_the_state(station):
    episode = ScriptedEpisode(*station)
    episode.run(successful, 1.0)
    snapshot = episode.metrics()
    snapshot.flag_times["wrong_target"] = 0.5
    snapshot.compute_times.append(0.1)
    snapshot.identify = True
    episode.run(successful, 1.2)
    state = episode.metrics()
    assert state.flag_times == {} and state.compute_times == [] and not state.identify


def test_wrong_target_blocks_every_later_stage(station):
    def via_mango(t):
        if t < 1.5:
            return dict(tcp=lerp(t, 0.0, 1.0, HOME, MANGO), width=OPEN,
                        phase=HumanPhase.LOWERED, fruits={})
        return successful(t - 1.5)

    episode = ScriptedEpisode(*station)
    results = episode.run(via_mango, 12.5)
    assert results["first_approached"] == "mango"
    assert results["stages"] == dict(identify=False, grasp=False, react=False, handover=False)
    assert raised_flags(results) == {"wrong_target", "timeout"}
    assert results["failure"] == "wrong_target"


def test_closing_without_lifting_is_a_grasp_miss(station):
    def miss(t):
        sample = successful(min(t, 2.5))
        sample["fruits"] = {}                    # the peach stays on the table
        sample["width"] = float(lerp(t, 2.0, 2.5, [OPEN], [0.0])[0])
        sample["tcp"] = lerp(t, 2.5, 3.0, PEACH, LIFTED)
        return sample

    episode = ScriptedEpisode(*station)
    results = episode.run(miss, 7.0)
    assert raised_flags(results) == {"grasp_miss", "timeout"}
    assert results["stages"]["identify"] and not results["stages"]["grasp"]
    close_time = results["events"]["close_time"]
    assert close_time == pytest.approx(2.05, abs=PERIOD)   # 1 cm below the widest opening
    assert results["events"]["flag_times"]["grasp_miss"] == pytest.approx(close_time + 4.0,
                                                                           abs=1.5 * PERIOD)


@pytest.mark.parametrize("drop_at, grasped", [(3.2, False), (4.5, True)])
def test_fruit_leaving_the_closed_gripper_is_a_drop(station, drop_at, grasped):
    """Grasp is confirmed at 3.75 s; the arm still goes to the palm after the drop,
    which counts as React only when the Grasp stage was reached."""
    def dropped(t):
        sample = successful(t)
        if t >= drop_at:
            sample["fruits"] = {"peach": PEACH}  # fell back onto the table
        return sample

    episode = ScriptedEpisode(*station)
    results = episode.run(dropped, 11.0)
    assert results["stages"] == dict(identify=True, grasp=grasped, react=grasped, handover=False)
    assert raised_flags(results) == {"drop", "timeout"} and results["failure"] == "drop"
    assert results["events"]["flag_times"]["drop"] == pytest.approx(drop_at, abs=PERIOD)


def thin_fruit_release(part_from: float, fall_from: float, above=ABOVE_PALM, onto=ON_PALM,
                       duration: float = 0.3, parted: float = 0.012):
    """A carrot-like release: the fingers part by only ``parted`` (below
    release_width_increase) over ``duration`` from ``part_from`` and the fruit falls
    out from ``fall_from`` (in a third of it), the TCP still over ``above``."""
    def script(t):
        sample = successful(t)
        if t >= 7.0:
            sample["tcp"] = lerp(t, 7.0, 9.0, LIFTED, above) if t < 9.5 else above
        if 7.0 <= t < 9.0:
            sample["fruits"] = {"peach": sample["tcp"]}
        if t >= 9.0:
            sample["width"] = CLOSED if t < part_from else \
                float(lerp(t, part_from - 1e-6, part_from + duration, [CLOSED], [CLOSED + parted])[0])
            sample["fruits"] = {"peach": above if t < fall_from else
                                lerp(t, fall_from - 1e-6, fall_from + duration / 3, above, onto)}
        return sample
    return script


ONSET = 9.0 + 0.3 * MonitorConfig().release_onset_width / 0.012     # the fingers 2 mm apart


@pytest.mark.parametrize("part_from, fall_from, duration, release_at", [
    (9.0, 9.2, 0.3, ONSET),    # the fingers part gradually; it falls after the onset
    (9.2, 9.2, 0.0, 9.18),     # parted and gone within one sample: judged at the sample before
])
def test_a_thin_fruit_falling_as_the_fingers_part_is_released_not_dropped(
        station, part_from, fall_from, duration, release_at):
    episode = ScriptedEpisode(*station)
    results = episode.run(thin_fruit_release(part_from, fall_from, duration=duration), 12.0)
    assert raised_flags(results) == set() and results["stages"]["handover"]
    assert results["events"]["release_time"] == pytest.approx(release_at, abs=1.5 * PERIOD)


def test_a_carrot_gone_once_the_grip_force_is_4_mm_open_is_released(station):
    """As traced (session 17): the pads' force fell from 8.6 to 0.2 N while the
    fingers parted by 4 mm, and the carrot was gone in the next 0.1 s."""
    episode = ScriptedEpisode(*station)
    results = episode.run(thin_fruit_release(9.0, 9.1, duration=0.1, parted=0.004), 12.0)
    assert raised_flags(results) == set() and results["stages"]["handover"]


def test_a_carrot_let_go_as_the_policy_closes_the_gripper_again_is_released(station):
    """As traced (session 17): the fingers parted by 3 mm for 0.1 s and closed on
    nothing; the carrot, already falling, showed 4 cm of slip only after that."""
    def reclosed(t):
        sample = thin_fruit_release(9.0, 9.1, duration=0.1, parted=0.003)(t)
        if t >= 9.1:
            sample["width"] = 0.002                                   # closed on nothing
            sample["fruits"] = {"peach": lerp(t, 9.1, 9.25, ABOVE_PALM, ON_PALM)}
        return sample

    episode = ScriptedEpisode(*station)
    results = episode.run(reclosed, 12.0)
    assert raised_flags(results) == set() and results["stages"]["handover"]
    assert results["events"]["release_time"] < 9.1


def test_a_slip_long_after_the_fingers_closed_again_is_a_drop(station):
    """The fingers part by 3 mm and close again; the fruit leaves 1 s later."""
    def late(t):
        sample = thin_fruit_release(99.0, 10.0, duration=0.1)(t)
        if 9.0 <= t < 9.1:
            sample["width"] = CLOSED + 0.003
        return sample

    episode = ScriptedEpisode(*station)
    results = episode.run(late, 12.0)
    assert results["failure"] == "drop" and results["events"]["release_time"] is None


def test_a_thin_fruit_let_go_high_above_the_palm_is_premature_not_dropped(station):
    high = ABOVE_PALM + [0, 0, 0.15]
    episode = ScriptedEpisode(*station)
    results = episode.run(thin_fruit_release(9.0, 9.2, above=high), 12.0)
    assert raised_flags(results) == {"premature_release", "timeout"}
    assert results["release_place"]["height"] == pytest.approx(0.23, abs=0.01)


def test_a_fruit_leaving_a_gripper_that_only_jitters_is_a_drop(station):
    """The hold width wobbles by 1.5 mm (less than release_onset_width) as the fruit falls out."""
    def jitter(t):
        sample = thin_fruit_release(99.0, 9.2)(t)
        if t >= 9.0:
            sample["width"] = CLOSED + 0.0015 * abs(np.sin(7.0 * t))
        return sample

    episode = ScriptedEpisode(*station)
    results = episode.run(jitter, 12.0)
    assert results["failure"] == "drop" and results["events"]["release_time"] is None


def test_moving_to_the_palm_before_it_opens_is_premature(station):
    halfway = (LIFTED + ABOVE_PALM) / 2

    def early(t):
        """Heads halfway to the palm at 4 s, the rest of the way once it is open."""
        sample = successful(t)
        if 4.0 <= t < 9.1:
            sample["tcp"] = lerp(t, 4.0, 5.0, LIFTED, halfway) if t < 7.0 else \
                lerp(t, 7.0, 9.0, halfway, ABOVE_PALM)
            sample["fruits"] = {"peach": sample["tcp"]}
        return sample

    episode = ScriptedEpisode(*station)
    results = episode.run(early, 11.0)
    assert results["stages"] == dict(identify=True, grasp=True, react=False, handover=False)
    assert raised_flags(results) == {"premature_move", "timeout"}
    assert episode.metrics().rested_on_palm     # delivered, but React had already failed
    assert 4.0 < results["events"]["flag_times"]["premature_move"] < 4.5


def test_turning_the_gripper_with_the_fruit_is_not_a_drop(station):
    """Held 4.5 cm out along the TCP x axis and pitched 70 degrees: the fruit moves
    5 cm in world relative to the TCP, but not in the gripper."""
    offset = np.array([0.045, 0.0, 0.0])

    def turning(t):
        R_WT = RotationMatrix(RollPitchYaw(0.0, float(lerp(t, 4.0, 5.0, [0.0], [1.22])[0]), 0.0))
        tcp = lerp(t, 0.0, 1.0, HOME, PEACH - offset) if t < 2.5 else \
            lerp(t, 2.5, 3.0, PEACH - offset, LIFTED - offset)
        peach = PEACH if t < 2.5 else tcp + R_WT @ offset
        width = float(lerp(t, 2.0, 2.5, [OPEN], [CLOSED])[0])
        return dict(tcp=tcp, R_WT=R_WT, width=width, phase=HumanPhase.LOWERED,
                    fruits={"peach": peach})

    episode = ScriptedEpisode(*station)
    results = episode.run(turning, 6.0)
    assert results["stages"]["grasp"] and not results["flags"]["drop"]
    assert np.linalg.norm(turning(6.0)["fruits"]["peach"] - (LIFTED - offset) - offset) > 0.05


@pytest.mark.parametrize("after_release", [
    lambda t: ON_PALM + [0.03 * np.sin(2 * np.pi * t), 0, 0],   # rolls about, ~0.2 m/s
    lambda t: ON_PALM + [0.10, 0, -0.05],                       # rolled off the palm
])
def test_fruit_that_does_not_settle_on_the_palm_is_no_handover(station, after_release):
    def unsettled(t):
        sample = successful(t)
        if t >= 9.3:
            sample["fruits"] = {"peach": after_release(t)}
        return sample

    episode = ScriptedEpisode(*station)
    results = episode.run(unsettled, 12.0)
    assert results["stages"] == dict(identify=True, grasp=True, react=True, handover=False)
    assert raised_flags(results) == {"timeout"}
    assert episode.output("object_on_palm") == 0.0


def release_over_table(t):
    sample = successful(t)
    if t >= 4.0:
        sample["tcp"] = LIFTED
        sample["width"] = float(lerp(t, 4.0, 4.3, [CLOSED], [OPEN])[0])
        sample["fruits"] = {"peach": lerp(t, 4.1, 4.3, LIFTED, PEACH)}
    return sample


def release_beside_palm(t):
    offset = np.array([0.0, 0.20, 0.0])
    sample = successful(t)
    if t >= 7.0:
        sample["tcp"] = sample["tcp"] + lerp(t, 7.0, 9.0, [0, 0, 0], offset)
        if t >= 9.1:
            sample["fruits"] = {"peach": lerp(t, 9.1, 9.3, ABOVE_PALM, ON_PALM) + offset}
        else:
            sample["fruits"] = {"peach": sample["tcp"]}
    return sample


def release_above_closed_palm(t):
    """Delivers and releases in the zone 1.5 s before the palm opens at 6.5 s."""
    return successful(t + 4.5 if t >= 4.0 else t) | {"phase": human_phase(t)}


@pytest.mark.parametrize("script, also", [(release_over_table, set()),
                                          (release_beside_palm, set()),
                                          (release_above_closed_palm, {"premature_move"})])
def test_release_before_the_palm_or_outside_the_zone_is_premature(station, script, also):
    episode = ScriptedEpisode(*station)
    results = episode.run(script, 11.0)
    assert raised_flags(results) == {"premature_release", "timeout"} | also
    assert not results["stages"]["handover"] and not episode.metrics().rested_on_palm
    assert results["events"]["release_time"] is not None


def test_arm_still_after_the_palm_opens_fails_react_and_times_out(station):
    def waits(t):
        return successful(min(t, 6.9)) | {"phase": human_phase(t)}

    episode = ScriptedEpisode(*station)
    results = episode.run(waits, 13.0)          # react bound 5 s from 6.5 s
    assert results["stages"] == dict(identify=True, grasp=True, react=False, handover=False)
    assert raised_flags(results) == {"timeout"} and results["failure"] == "timeout"


def test_reacting_after_the_time_bound_fails_react(station):
    def late(t):
        return successful(t - 6.0 if t >= 13.0 else min(t, 6.9)) | {"phase": human_phase(t)}

    episode = ScriptedEpisode(*station)
    results = episode.run(late, 17.0)
    assert not results["stages"]["react"] and not results["stages"]["handover"]
    config = dc.replace(MonitorConfig(), react_time_bound=10.0)
    episode = ScriptedEpisode(*station, config=config)
    assert episode.run(late, 17.0)["stages"]["handover"]


def test_safety_stop_policy_error_and_compute_times(station):
    def signals(t):
        return {"safety_stop": 1.0 if 4.0 <= t < 4.2 else 0.0,
                "policy_error": 1.0 if t >= 10.5 else 0.0,
                "policy_compute_time": -1.0 if t < 1.0 else 0.1 + 0.1 * (int(t) % 3)}

    episode = ScriptedEpisode(*station, optional_inputs=signals)
    results = episode.run(successful, 11.0)
    assert raised_flags(results) == {"safety_stop", "policy_error"}
    assert results["events"]["flag_times"]["safety_stop"] == pytest.approx(4.0)
    assert results["stages"]["handover"] and results["failure"] is None
    compute = results["timings"]["policy_compute_time"]
    chunks = [0.1 + 0.1 * (second % 3) for second in range(1, 12)]  # a new value each second
    assert compute["chunks"] == len(chunks)
    assert compute["mean_s"] == pytest.approx(np.mean(chunks))
    assert compute["max_s"] == pytest.approx(0.3)


def tiny_plant_diagram(contact_model: str, gap: float):
    """A robot box ("r1_lite", its body is the TCP frame) and a free human sphere
    ``gap`` metres apart (negative: overlapping), with a peach far away."""
    builder = DiagramBuilder()
    # Unsampled outputs: contact results of the current state, not of the last step.
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=0.001, contact_model=contact_model, use_sampled_output_ports=False), builder)
    hydro = contact_model == "hydroelastic"

    def properties(compliant: bool):
        props = ProximityProperties()
        AddContactMaterial(friction=CoulombFriction(0.5, 0.5), properties=props)
        if hydro and compliant:
            AddCompliantHydroelasticProperties(0.02, 1e6, props)
        elif hydro:
            AddRigidHydroelasticProperties(0.02, props)
        return props

    inertia = SpatialInertia(0.1, np.zeros(3), UnitInertia.SolidSphere(0.03))
    robot_body = plant.AddRigidBody("right_gripper_tcp", plant.AddModelInstance("r1_lite"), inertia)
    plant.RegisterCollisionGeometry(robot_body, RigidTransform(), Box(0.1, 0.1, 0.1), "box",
                                    properties(compliant=True))
    plant.WeldFrames(plant.world_frame(), robot_body.body_frame(), RigidTransform([0, 0, 0.5]))
    for name, model, x in (("palm", "human", 0.08 + gap), ("peach", "peach", 1.0)):
        body = plant.AddRigidBody(name, plant.AddModelInstance(model), inertia)
        plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(0.03), name,
                                        properties(compliant=False))
        plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform([x, 0, 0.5]))
    plant.Finalize()
    scenario = Scenario(objects=[ObjectPlacement("peach", "A")], target="peach")
    monitor = builder.AddNamedSystem("monitor", EpisodeMonitor(plant, scenario, MonitorConfig()))
    builder.Connect(plant.get_body_poses_output_port(), monitor.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(),
                    monitor.GetInputPort("contact_results"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    monitor_context = monitor.GetMyMutableContextFromRoot(context)
    monitor.GetInputPort("gripper_width").FixValue(monitor_context, [OPEN])
    monitor.GetInputPort("human_phase").FixValue(monitor_context, HumanPhase.RELAXED)
    monitor.GetInputPort("palm").FixValue(monitor_context, PalmState())
    contacts = plant.get_contact_results_output_port().Eval(plant.GetMyContextFromRoot(context))
    return diagram, context, monitor, contacts


@pytest.mark.parametrize("contact_model", ["point", "hydroelastic"])
def test_real_robot_human_contact_is_flagged(contact_model):
    diagram, context, monitor, contacts = tiny_plant_diagram(contact_model, gap=-0.01)
    if contact_model == "point":
        assert contacts.num_point_pair_contacts() == 1
    else:
        assert contacts.num_hydroelastic_contacts() == 1 and contacts.num_point_pair_contacts() == 0
    Simulator(diagram, context).AdvanceTo(PERIOD / 2)
    results = monitor.results(context)           # the root context works too
    assert results["flags"]["human_contact"]
    assert results["human_contact_pair"] == "right_gripper_tcp/palm"
    assert results["failure"] == "human_contact"


def test_separated_robot_and_human_are_not_in_contact():
    diagram, context, monitor, contacts = tiny_plant_diagram("point", gap=0.02)
    assert contacts.num_point_pair_contacts() == 0
    Simulator(diagram, context).AdvanceTo(PERIOD / 2)
    assert not monitor.results(context)["flags"]["human_contact"]


def test_monitor_connects_to_the_station_ports(station):
    """The real station's ports feed it, and the home pose at rest raises nothing."""
    from give_drake.station.human_actor import HumanActor
    from give_drake.station.robot_command import RobotStateDemux
    from give_drake.station.builder import robot_joint_names
    from give_drake.diagram.builder import target_position

    scenario, _ = station
    builder = DiagramBuilder()
    st = builder.AddNamedSystem("station", MakeGiveStation(scenario))
    plant = station_plant(st)
    actor = builder.AddSystem(HumanActor(
        plant, plant.GetModelInstanceByName("human"), scenario.human_actor,
        pointing_hand_position_W=np.array(scenario.human.pointing_hand_position),
        target_position_W=target_position(scenario),
        handover_palm_position_W=np.array(scenario.human.handover_palm_position)))
    robot = plant.GetModelInstanceByName("r1_lite")
    demux = builder.AddSystem(RobotStateDemux(robot_joint_names(plant, robot)))
    monitor = builder.AddSystem(EpisodeMonitor(plant, scenario))
    wires = [(st, "robot_state", demux, "robot_state"),
             (actor, "human_desired_state", st, "human_desired_state"),
             (st, "body_poses", monitor, "body_poses"),
             (st, "contact_results", monitor, "contact_results"),
             (demux, "gripper_width", monitor, "gripper_width"),
             (actor, "phase", monitor, "human_phase"), (actor, "palm", monitor, "palm"),
             (monitor, "robot_has_object", actor, "robot_has_object"),
             (monitor, "object_on_palm", actor, "object_on_palm")]
    for source, output, sink, input in wires:
        builder.Connect(source.GetOutputPort(output), sink.GetInputPort(input))
    builder.ExportInput(st.GetInputPort("robot_desired_state"), "robot_desired_state")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    home = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(context),
                                           plant.GetModelInstanceByName("r1_lite"))
    diagram.GetInputPort("robot_desired_state").FixValue(context, home)
    Simulator(diagram, context).AdvanceTo(0.21)
    results = monitor.results(context)
    assert results["events"]["monitored_until"] == pytest.approx(0.2)
    assert not any(results["stages"].values())
    assert raised_flags(results) == {"timeout"}


def test_config_loads_from_yaml_and_rejects_bad_thresholds(station):
    config = yaml_load_typed(schema=MonitorConfig, data="approach_radius: 0.04\nhold_duration: 2.0")
    assert config.approach_radius == 0.04 and config.hold_duration == 2.0
    scenario, plant = station
    with pytest.raises(ValueError, match="MonitorConfig.lift_height must be > 0"):
        EpisodeMonitor(plant, scenario, MonitorConfig(lift_height=0.0))
    with pytest.raises(ValueError, match="rest_min_height"):
        EpisodeMonitor(plant, scenario, MonitorConfig(rest_min_height=0.1))
    with pytest.raises(ValueError, match="release_onset_width"):
        EpisodeMonitor(plant, scenario, MonitorConfig(release_onset_width=0.02))
    assert MonitorConfig().release_onset_width < MonitorConfig().release_width_increase
    with pytest.raises(ValueError, match="no frame 'left_tcp'"):
        EpisodeMonitor(plant, scenario, MonitorConfig(tcp_frame="left_tcp"))


def test_unconnected_required_input_is_named(station):
    monitor = EpisodeMonitor(*reversed(station))
    context = monitor.CreateDefaultContext()
    with pytest.raises(RuntimeError, match="'body_poses' is not connected"):
        Simulator(monitor, context).AdvanceTo(PERIOD / 2)
