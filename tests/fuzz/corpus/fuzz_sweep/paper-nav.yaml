# Strouse et al. 2018, spatial navigation (Figures 1 and 2): both regularisers, beta
# +0.025 / 0 / -0.025, 5 Alices each, 10 Bobs per Alice; the paper's hyper-parameters
# (the defaults: Alice 100k steps, lr 2.5e-2, eta 0.5 -> 0.005; Bob 200k steps,
# lr 5e-5, eta 0.5 -> 0.01; gamma 0.8, value weight 0.5, 100-step episodes).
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
