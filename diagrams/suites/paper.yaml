# The paper's evaluation protocol (section 4), one block per table.
#   python -m give_drake.evaluate --scenario diagrams/suites/paper.yaml --workers 2
# Each block's trials cycle through the location x object cells in diagonal
# order, so 15 trials per setting put every location and object 5 times.
# Loaded by give_drake.evaluate.load_suite (schema Suite / SuiteBlock).
name: paper
policies: [expert]
seed: 0
blocks:
  # Table 1 (staged success): settings 1 and 2, 15 trials each, seen participant.
  - name: staged
    settings: [1, 2]
    participants: [seen]
    trials: 15
    tables: [staged, timing, flags]
  # Table 3 (Identify & Grasp per location x object): 5 trials per cell.
  - name: layouts
    settings: [1]
    participants: [seen]
    trials_per_cell: 5
    tables: [location_object, timing, flags]
  # Table 4 (Identify per participant): the seen and two unseen participants, 10 each.
  - name: participants
    settings: [1]
    participants: [seen, unseen_1, unseen_2]
    trials: 10
    tables: [participant, timing, flags]
  # Appendix C: the human points from further away.  Run with --blocks staged,far_hand.
  - name: far_hand
    settings: [1, 2]
    participants: [seen]
    trials: 15
    far_hand: true
    optional: true
    tables: [staged, timing, flags]
