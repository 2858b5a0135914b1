# Conditions for far-hand demonstrations (the human points from further away,
# paper appendix C): settings 1 and 2, seen participant, every location x object.
# Collection ignores trial counts; evaluation seeds never meet collection seeds
# (evaluation.suite.trial_seed keys them by block name).
#   python -m give_drake.collect --suite diagrams/suites/collect_far_hand.yaml \
#       --episodes 40 --out data/give_expert_far --workers 2
name: collect_far_hand
policies: [expert]
seed: 0
blocks:
  - name: far_hand
    settings: [1, 2]
    participants: [seen]
    trials: 1
    far_hand: true
