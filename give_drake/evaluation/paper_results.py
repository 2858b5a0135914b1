"""The paper's own results, to print beside ours (real Galaxea R1-Lite, pi0.5 backbone).

Keyed by the flow policy's variant names (``give_drake.policy.flow.configuration_flow``).
Every number is a count, so the paper's rates get Wilson intervals like ours:

- Table 2 (per setting, 15 trials each): pi0.5 and GIVE;
- Table 3 (the ablation, 30 trials, given as percentages of 30): all four variants;
- Table 4 (Identify per participant, 10 trials each): pi0.5 and GIVE, the seen participant
  then unseen participants A and B.

``give_adaptive`` (the depth-adaptive ray) is this project's, not the paper's: it has no row.
"""

from __future__ import annotations

PAPER_NAMES = {
    "baseline": "pi0.5",
    "vgp_keypoints": "+ VGP (keypoints)",
    "vgp_ray": "+ VGP (keypoints + ray)",
    "give": "+ VGP & SIP (GIVE)",
}

# (identify, grasp, react, handover) successes of 30.
ABLATION_TRIALS = 30
ABLATION = {
    "baseline": (14, 2, 1, 0),
    "vgp_keypoints": (17, 9, 4, 1),
    "vgp_ray": (21, 18, 7, 6),
    "give": (26, 24, 24, 24),
}

# setting -> (identify, grasp, react, handover) successes of 15.
SETTING_TRIALS = 15
PER_SETTING = {
    "baseline": {1: (6, 2, 1, 0), 2: (8, 0, 0, 0)},
    "give": {1: (12, 11, 11, 11), 2: (14, 13, 13, 13)},
}

# Identify successes of 10: the seen participant, then unseen A and B.
PARTICIPANT_TRIALS = 10
PARTICIPANTS = {
    "baseline": (4, 1, 0),
    "give": (8, 8, 6),
}
