"""Named policy presets: ``simulate --preset NAME`` and ``evaluate --preset NAME``.

A preset is a policy backend with the ``--set`` overrides it needs to run as it
was trained.  The learned ``give`` net was trained on head images with the
fixed-K ray drawn (``vgp.mode=ray``), not the default scenario's depth-adaptive
ray, so ``--set policy.backend=flow`` alone is refused with that hint.  A
user's own ``--set`` values are applied after the preset's, so they win.
"""

import dataclasses as dc


@dc.dataclass(frozen=True)
class Preset:
    policy: str                    # a POLICY_BACKENDS name
    settings: tuple[str, ...]      # --set strings, applied before the user's
    about: str


PRESETS = {
    "give": Preset("flow", ("vgp.mode=ray", "policy.flow.checkpoint=models/flow_give.pt"),
                   "the shipped learned GIVE policy (flow matching, skeleton + ray + SIP)"),
    # Beyond the paper: the target mark keeps a ring on the pointed-at fruit for 10 s
    # after the gesture (``VgpConfig.target_mark_hold_s``), trained with late starts.
    "give_mark": Preset("flow", ("vgp.mode=ray", "vgp.target_mark_hold_s=10",
                                 "policy.flow.checkpoint=models/flow_give_mark.pt"),
                        "the learned GIVE policy with the target mark (a ring on the "
                        "pointed-at fruit for 10 s after the gesture; beyond the paper)"),
    # Not `give` itself: it misses the default scenario's grasp (BENCHMARKS.md, session 22).
    "give_people": Preset("flow", ("vgp.mode=ray", "policy.flow.checkpoint=models/flow_give_people.pt"),
                          "the learned GIVE policy trained on demonstrations of eight generated "
                          "people (diagrams/demo_participants.yaml) instead of the seen one"),
    # The paper's ablation (its Table 3): the same network and training, other inputs.
    "baseline": Preset("flow", ("vgp.mode=none", "policy.flow.checkpoint=models/flow_baseline.pt"),
                       "the learned ablation baseline (raw head image, base instruction)"),
    "vgp_keypoints": Preset("flow", ("vgp.mode=keypoints",
                                     "policy.flow.checkpoint=models/flow_vgp_keypoints.pt"),
                            "the learned ablation variant with the skeleton, base instruction"),
    "vgp_ray": Preset("flow", ("vgp.mode=ray", "policy.flow.checkpoint=models/flow_vgp_ray.pt"),
                      "the learned ablation variant with skeleton + ray, base instruction"),
    "give_adaptive": Preset("flow", ("vgp.mode=depth_adaptive",
                                     "policy.flow.checkpoint=models/flow_give_adaptive.pt"),
                            "the learned GIVE variant with the depth-adaptive ray + SIP (hands "
                            "near, as in its demonstrations: on far hands it does not start)"),
}


def preset_settings(name: str) -> list[str]:
    """The ``--set`` strings of preset ``name``, the policy backend first."""
    preset = PRESETS[name]
    return [f"policy.backend={preset.policy}", *preset.settings]


def preset_help() -> str:
    return "; ".join(f"{name}: {p.about}" for name, p in PRESETS.items())
