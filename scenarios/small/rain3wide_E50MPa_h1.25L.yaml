# rain3_E50MPa_h1.25L.yaml in a container 2.5 L wide (as wide_E50MPa_h1.25L.yaml) instead of 1.75 L: the rained
# CPU stand-in of the stiff depth pair (E = 50 MPa, E* = 1.0e6, d = 2 mm, L = 8 d, three turns) with
# less of the side wall's screening. Beads rain in at 16,000 beads/s (the same rise speed of the surface
# as 8,000 beads/s in the narrow container) with 0.3 m/s downwards.
name: rain3wide_E50MPa_h1.25L
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.040, height: 0.036}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.020, rate: 1.0, turns: 3.0}
fill: {method: rain, rain_rate: 16000.0, rain_velocity: 0.3, side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.6}
output: {timeseries_every: 100, snapshot_every_turns: 1.0, checkpoint_every_seconds: 120, stationary_turns: 1.0}
engine: {max_overlap_fraction: 0.3}
