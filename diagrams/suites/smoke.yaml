# A 2-episode sweep to check the evaluation pipeline end to end (a minute or so).
#   python -m give_drake.evaluate --scenario diagrams/suites/smoke.yaml --workers 2
name: smoke
policies: [expert]
seed: 0
blocks:
  - name: smoke
    settings: [1]
    locations: [A, B]
    objects: [peach, mango]
    participants: [seen]
    trials: 2
