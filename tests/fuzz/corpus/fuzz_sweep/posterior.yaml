# The paper's navigation setup with the action regulariser, once against the paper's base
# policy (prior: sum_g rho(g) pi_g) and once against the exact marginal p(a|s) =
# sum_g p(g|s) pi_g (posterior), an option beside the paper's: does measuring the
# information against what a goal-blind observer really sees change what it is worth to
# Bob? 5 Alices per cell, 10 Bobs each, the paper's hyper-parameters.
#   sh deploy/reproduce.sh posterior      # report in out/posterior/
name: posterior-nav
game: nav5x5
alice:
  regularizer: action
  beta: [0.025, -0.025]
  base_policy: [prior, posterior]
  seeds: 5
  steps: 100000
bob:
  per_alice: 10
  steps: 200000
# The ideal observer and two untrained Bobs for every Alice (docs/model.md).
observer: true
