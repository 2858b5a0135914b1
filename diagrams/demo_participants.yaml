# Generated people for the policy's demonstrations (training/participants.py
# demonstration_people: stratified hand scale and skin tone, each look away from
# the held-out grid and the unseen participants).  Regenerate with
#   python -m give_drake.training.participants --demonstration-people 8 --out diagrams/demo_participants.yaml
# Used by diagrams/suites/collect_people.yaml.
participants:
- name: demo_00
  split: seen
  hand_scale: 0.8875
  skin_rgba: [0.5155, 0.4342, 0.3703, 1.0]
  sleeve_rgba: [0.1419, 0.2454, 0.9026, 1.0]
- name: demo_01
  split: seen
  hand_scale: 1.1875
  skin_rgba: [0.3339, 0.2677, 0.2056, 1.0]
  sleeve_rgba: [0.8978, 0.4378, 0.8062, 1.0]
- name: demo_02
  split: seen
  hand_scale: 1.1125
  skin_rgba: [0.6326, 0.5428, 0.4665, 1.0]
  sleeve_rgba: [0.7411, 0.3298, 0.091, 1.0]
- name: demo_03
  split: seen
  hand_scale: 0.7375
  skin_rgba: [0.1969, 0.1428, 0.1442, 1.0]
  sleeve_rgba: [0.2309, 0.298, 0.422, 1.0]
- name: demo_04
  split: seen
  hand_scale: 1.0375
  skin_rgba: [0.7942, 0.7272, 0.6489, 1.0]
  sleeve_rgba: [0.4051, 0.7066, 0.5717, 1.0]
- name: demo_05
  split: seen
  hand_scale: 1.2625
  skin_rgba: [0.892, 0.8346, 0.7079, 1.0]
  sleeve_rgba: [0.6299, 0.6823, 0.079, 1.0]
- name: demo_06
  split: seen
  hand_scale: 0.8125
  skin_rgba: [0.4825, 0.344, 0.2701, 1.0]
  sleeve_rgba: [0.6288, 0.2539, 0.6658, 1.0]
- name: demo_07
  split: seen
  hand_scale: 0.9625
  skin_rgba: [0.7518, 0.6195, 0.5027, 1.0]
  sleeve_rgba: [0.7593, 0.0993, 0.2055, 1.0]
