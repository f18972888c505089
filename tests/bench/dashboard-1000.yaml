# A sweep of 1,000 short jobs for the dashboard's benchmark: 100 Alices over two
# regularisers and five betas, nine Bobs each, so that figure 2 has 100 lines to draw.
name: bench-1000
game: nav5x5
alice:
  regularizer: [action, state]
  beta: [0.05, 0.025, 0.0, -0.025, -0.05]
  seeds: 10
  steps: 3000
bob:
  per_alice: 9
  steps: 3000
  eval_episodes: 200
