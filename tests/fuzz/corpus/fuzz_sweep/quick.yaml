# The paper's two experiments at reduced size, for a first look and for the tests:
# the same shape as paper.yaml (both regularisers and three betas on nav5x5; keydoor with
# both info_in_return settings) with fewer seeds, Bobs and steps. Under a minute on 2 cores.
name: quick-nav
game: nav5x5
alice:
  regularizer: [action, state]
  beta: [0.025, 0.0, -0.025]
  seeds: 2
  steps: 60000
bob:
  per_alice: 2
  steps: 60000
  eval_episodes: 2000
# The ideal observer and two untrained Bobs for every Alice (docs/model.md).
observer: true

---
name: quick-keydoor
game: keydoor
alice:
  regularizer: action
  info_in_return: [true, false]
  beta: [0.25, 0.0, -0.25]
  seeds: 2
  steps: 150000
bob:
  per_alice: 1
  steps: 60000
  eval_episodes: 2000
# The ideal observer and two untrained Bobs for every Alice (docs/model.md).
observer: true
