# Strouse et al. 2018, key and door (Figure 3): action information, beta +0.25 / 0 / -0.25,
# 250k Alice steps, 10 Alices per beta (the paper's "about half of initializations" needs
# a count), 10 Bobs per Alice. Both places for the information term (docs/model.md,
# info_in_return): in the return as Algorithm 1 writes it, and as the local KL gradient
# only, as the authors' code did at the time of the paper.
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
