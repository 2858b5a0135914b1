"""Scenario fields for the plant's contact model, the policy image size and the head depth."""

import pytest

from give_drake.common.paths import DEFAULT_SCENARIO
from give_drake.scenario import ScenarioError, load_scenario


def test_defaults_keep_the_current_station():
    s = load_scenario(DEFAULT_SCENARIO)
    assert s.plant.contact_model == "hydroelastic_with_fallback"
    assert s.plant.discrete_contact_approximation == "sap"
    assert s.policy.image_size_hw == [224, 224]
    assert s.head_camera.depth_on_demand
    assert (s.head_camera.width, s.head_camera.height, s.head_camera.rate_hz) == (640, 480, 10.0)


def test_settings_change_them():
    s = load_scenario(DEFAULT_SCENARIO, settings=[
        "plant.contact_model=point", "policy.image_size_hw=[96, 128]",
        "head_camera.width=320", "head_camera.height=240", "head_camera.rate_hz=5"])
    assert s.plant.contact_model == "point" and s.policy.image_size_hw == [96, 128]
    assert (s.head_camera.width, s.head_camera.rate_hz) == (320, 5.0)


@pytest.mark.parametrize("setting, field", [
    ("plant.contact_model=soft", "plant"),
    ("plant.discrete_contact_approximation=euler", "plant"),
    ("policy.image_size_hw=[0, 224]", "policy.image_size_hw"),
    ("policy.image_size_hw=[224]", "policy.image_size_hw"),
])
def test_bad_values_name_the_field(setting, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        load_scenario(DEFAULT_SCENARIO, settings=[setting])
