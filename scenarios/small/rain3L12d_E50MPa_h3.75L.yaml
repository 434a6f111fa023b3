# rain3L12d_E50MPa_h2.5L.yaml with the stirrer deeper, at h/L 3.75 instead of 2.5 (d = 2 mm,
# L = 12 d = 24 mm, D = L/3, container 1.75 L wide, E = 50 MPa, E* = 1.0e6, three turns): the
# third depth of the rained stand-in with the longer stirrer, to see whether its drag levels off
# beyond h/L 2.5, as the paper's stiff drag does, or keeps growing as the 8 d stand-in's does.
# Beads rain in at 18,000 beads/s with 0.3 m/s downwards, with their friction; the side wall is
# frictionless during the fill and gets walls.mu before the rotation (stage settle_wall).
name: rain3L12d_E50MPa_h3.75L
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.042, height: 0.114}
stirrer: {length: 0.024, diameter: 0.008, depth: 0.090, rate: 1.0, turns: 3.0}
fill: {method: rain, rain_rate: 18000.0, rain_velocity: 0.3, side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.6}
output: {timeseries_every: 100, snapshot_every_turns: 1.0, checkpoint_every_seconds: 120, stationary_turns: 1.0}
engine: {max_overlap_fraction: 0.3}
