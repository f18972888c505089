# Both of the paper's experiments: the sweeps of paper-nav.yaml and paper-keydoor.yaml,
# one YAML document each (`tells` submits every document of a file as its own sweep).
name: paper-nav
game: nav5x5
alice:
  regularizer: [action, state]
  beta: [0.025, 0.0, -0.025]
  seeds: 5
  steps: 100000
bob:
  per_alice: 10
  steps: 200000
# The ideal observer and two untrained Bobs for every Alice (docs/model.md).
observer: true

---
name: paper-keydoor
game: keydoor
alice:
  regularizer: action
  info_in_return: [true, false]
  beta: [0.25, 0.0, -0.25]
  seeds: 10
  steps: 250000
bob:
  per_alice: 10
  steps: 200000
# The ideal observer and two untrained Bobs for every Alice (docs/model.md).
observer: true
