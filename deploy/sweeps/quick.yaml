# A small version of the paper's sweeps for a first look and for the tests: both games,
# both regularisers, a few seeds, short training. Finishes in well under a minute on 2 cores.
name: quick
game: nav5x5
alice:
  regularizer: [action, state]
  beta: [0.025, 0.0, -0.025]
  seeds: 2
  steps: 30000
bob:
  per_alice: 2
  steps: 30000
  eval_episodes: 2000
