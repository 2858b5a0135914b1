# Conditions for demonstrations of many people: settings 1 and 2, the eight
# generated people of diagrams/demo_participants.yaml (none near the unseen
# participants or the held-out grid), every location x object.
# Collection ignores trial counts; evaluation seeds never meet collection seeds.
#   python -m give_drake.collect --suite diagrams/suites/collect_people.yaml \
#       --episodes 88 --out data/give_expert_people --workers 2
name: collect_people
policies: [expert]
seed: 0
blocks:
  - name: people
    settings: [1, 2]
    participants: [demo_00, demo_01, demo_02, demo_03, demo_04, demo_05, demo_06, demo_07]
    participants_file: ../demo_participants.yaml
    trials: 1
