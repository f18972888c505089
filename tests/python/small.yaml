# A sweep small enough for the Python client's tests: four Alices, a Bob each, observers.
name: py-small
game: nav5x5
alice:
  beta: [0.025, -0.025]
  seeds: 2
  steps: 20000
bob:
  per_alice: 1
  steps: 20000
  eval_episodes: 1000
observer:
  eval_episodes: 1000
