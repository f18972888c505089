# A sweep that is still running while the browser test watches its progress (it is
# cancelled from the page before it ends).
name: live
game: nav5x5
alice:
  beta: [0.025, -0.025]
  seeds: 8
  steps: 60000
bob:
  per_alice: 2
  steps: 60000
