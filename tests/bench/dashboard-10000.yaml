# 10,000 one-step Alices for the dashboard's results benchmark (the rows, not the
# training, are what it measures).
name: bench-10000
game: nav5x5
alice:
  regularizer: [action, state]
  beta: [0.05, 0.025, 0.0, -0.025, -0.05]
  seeds: 1000
  steps: 1
