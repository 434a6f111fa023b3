# stir_deep_E50MPa.yaml (d = 2 mm, L = 8 d, container 1.75 L wide, E = 50 MPa, E* = 1.0e6) over three
# turns instead of one, poured WITHOUT bead friction (the dense bed of the study; loose3_* pour with
# friction), the side wall frictionless until a second settling with its friction. Does the drag
# stop depending on depth after a few turns, and what does the side wall carry? About 20-30
# minutes on one core (~4,900 beads).
name: dense3_E50MPa_h2.5L
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.056}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.040, rate: 1.0, turns: 3.0}
fill: {mu_during_pour: 0.0, side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.6}
output: {timeseries_every: 100, snapshot_every_turns: 1.0, checkpoint_every_seconds: 120, stationary_turns: 1.0}
engine: {max_overlap_fraction: 0.3}
