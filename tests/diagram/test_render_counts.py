"""Render counts of a default episode: the head colour image once per camera tick,
its depth only after pointing frames, no wrist camera for the expert."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.diagram.builder import MakeGiveDiagram
from give_drake.scenario import load_scenario
from give_drake.station.camera_frame_hold import CameraFrameHold

DURATION = 2.55          # the hand points from ~1.7-2 s: frames with and without pointing


@pytest.fixture(scope="module")
def episode():
    scenario = load_scenario(DEFAULT_SCENARIO, {"duration": DURATION})
    scenario.perception.backend = "oracle"             # no network: a fast test
    assert scenario.policy.backend == "expert"        # reads no images
    give = MakeGiveDiagram(scenario)
    simulator = Simulator(give.diagram)
    simulator.AdvanceTo(DURATION)
    return give, simulator.get_context()


def test_no_wrist_camera_for_the_expert_and_no_label_image(episode):
    give, _ = episode
    assert not give.station.HasSubsystemNamed("wrist_camera")
    assert not give.station.HasSubsystemNamed("wrist_rgb_hold")
    assert not give.station.HasSubsystemNamed("head_label_hold")


def test_only_the_holds_read_the_camera(episode):
    """No system evaluates the RgbdSensor itself, so its renders are the holds' counts."""
    give, _ = episode
    sensor = give.station.GetSubsystemByName("head_camera")
    for (reader, _), (producer, _) in give.station.connection_map().items():
        if producer is sensor:
            assert isinstance(reader, CameraFrameHold), reader.get_name()


def test_colour_once_per_tick_and_depth_only_after_a_pointing_frame(episode):
    give, context = episode
    ticks = int(np.floor(DURATION * give.scenario.head_camera.rate_hz)) + 1
    rgb = give.station.GetSubsystemByName("head_rgb_hold")
    depth = give.station.GetSubsystemByName("head_depth_hold")
    assert rgb.rendered_frames(context) == ticks
    assert depth.rendered_frames(context) + depth.skipped_frames(context) == ticks
    pointing = [p["hand_present"] and p["gesture"] == "pointing"
                for p in give.give_log.perception]
    assert len(pointing) >= ticks - 1
    # Tick k renders depth iff perception's frame k-1 pointed (tick 0: no frame yet).
    assert depth.rendered_frames(context) == sum(pointing[:ticks - 1])
    assert 0 < depth.rendered_frames(context) < ticks


def test_the_policy_image_comes_from_the_held_frame_without_a_render(episode):
    give, context = episode
    rgb = give.station.GetSubsystemByName("head_rgb_hold")
    before = rgb.rendered_frames(context)
    image = give.diagram.GetOutputPort("policy_head_image").Eval(context).data
    assert image.shape == (224, 224, 3) and image[112].any()
    assert rgb.rendered_frames(context) == before
