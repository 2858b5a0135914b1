"""DepthDemand: depth for the next frame only after a pointing hand."""

import pytest

from give_drake.common.hand_types import HandObservation
from give_drake.diagram.depth_demand import DepthDemand


def wanted(system, observation=None):
    context = system.CreateDefaultContext()
    if observation is not None:
        system.GetInputPort("hand_observation").FixValue(context, observation)
    return system.GetOutputPort("depth_wanted").Eval(context)[0]


@pytest.mark.parametrize("present, gesture, expected", [
    (True, "pointing", 1.0), (True, "open_palm", 0.0), (True, "other", 0.0),
    (False, "pointing", 0.0)])
def test_only_a_present_pointing_hand_asks_for_depth(present, gesture, expected):
    assert wanted(DepthDemand(), HandObservation(hand_present=present, gesture=gesture)) == expected


def test_unconnected_and_no_gestures_ask_for_nothing():
    assert wanted(DepthDemand()) == 0.0
    assert wanted(DepthDemand(()), HandObservation(hand_present=True, gesture="pointing")) == 0.0
