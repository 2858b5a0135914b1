"""The shipped ``give`` flow checkpoint drives the robot: learned perception, cameras,
the variant's fixed-K ray overlay and SIP text, the privileged ports unconnected.

The episode runs only until the monitor sees the handover (or the time limit)."""

import pytest
from episode_runs import handed_over, run_until
from give_drake.common.weights_manifest import file_digest
from give_drake.diagram.episode import TrialSpec, trial_scenario
from give_drake.policy.flow.flow_backend import (DEFAULT_CHECKPOINT, FlowBackend, check_listed_weights,
                                                 checkpoint_path)
from give_drake.scenario.presets import PRESETS


def test_the_shipped_give_weights_match_their_manifest():
    check_listed_weights(DEFAULT_CHECKPOINT)
    backend = FlowBackend(DEFAULT_CHECKPOINT, vgp_mode="ray")
    assert backend.config.variant == "give" and backend.variant.instruction == "sip"
    assert backend.replan_period == (backend.config.horizon - 1) * backend.step


@pytest.mark.parametrize("name", ["give", "give_mark"])
def test_the_shipped_give_checkpoints_reach_handover_in_the_default_scenario(name):
    preset = PRESETS[name]
    scenario = trial_scenario(TrialSpec(policy=preset.policy, overrides=list(preset.settings)))
    assert scenario.perception.backend == "learned" and scenario.head_camera.enabled
    give, context = run_until(scenario, handed_over, scenario.duration)
    results = give.monitor.results(context)
    assert results["stages"] == {"identify": True, "grasp": True, "react": True,
                                 "handover": True}, results
    assert not any(results["flags"].values()), results["flags"]
    episode = give.episode_results(context)
    model = episode["policy_model"]                            # the record names the network
    checkpoint = checkpoint_path(scenario.policy.flow.checkpoint)
    assert model["variant"] == "give" and model["sha256"] == file_digest(checkpoint)["sha256"]
    mark = episode["give"]["summary"].get("target_mark")
    if scenario.vgp.target_mark_hold_s > 0:                    # the ring marked the target
        assert mark["marked_is_target"], mark
    else:
        assert mark is None
