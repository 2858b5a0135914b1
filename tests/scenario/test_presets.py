"""Named policy presets: each loads onto the default scenario and runs what it names."""

import pytest

from give_drake import evaluate, simulate
from give_drake.common.paths import DEFAULT_SCENARIO, DIAGRAMS_DIR
from give_drake.policy.flow.checkpoint import load_policy
from give_drake.policy.flow.flow_backend import checkpoint_path
from give_drake.scenario import load_scenario
from give_drake.scenario.presets import PRESETS, preset_settings


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_loads_and_draws_what_its_checkpoint_was_trained_on(name):
    scenario = load_scenario(DEFAULT_SCENARIO, settings=preset_settings(name))
    assert scenario.policy.backend == PRESETS[name].policy
    if scenario.policy.backend == "flow":
        model, _, _ = load_policy(checkpoint_path(scenario.policy.flow.checkpoint))
        assert model.config.variant_inputs.overlay == scenario.vgp.mode
        assert model.config.target_mark_hold_s == scenario.vgp.target_mark_hold_s


def test_user_settings_win_over_the_preset():
    args = simulate.parse_args(["--preset", "give", "--set", "vgp.mode=keypoints"])
    assert args.preset == "give"
    suite = evaluate.build_suite(evaluate.parse_args(
        ["--scenario", str(DIAGRAMS_DIR / "suites" / "paper.yaml"), "--preset", "give",
         "--set", "policy.flow.noise_scale=0.25"]))
    assert suite.policies == ["flow"]
    assert suite.overrides.index("vgp.mode=ray") < suite.overrides.index("policy.flow.noise_scale=0.25")


def test_an_unknown_preset_exits_2_naming_the_choices(capsys):
    with pytest.raises(SystemExit) as exit_info:
        simulate.parse_args(["--preset", "gve"])
    assert exit_info.value.code == 2
    assert "invalid choice: 'gve'" in capsys.readouterr().err
