name: m
game: maps/m.txt
alice:
  beta: [0.1, -0.1]
  seeds: [3, 4]
bob:
  per_alice: 2
