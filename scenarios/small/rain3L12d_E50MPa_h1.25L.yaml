# rain3_E50MPa_h1.25L.yaml with a stirrer 12 d long instead of 8 d (d = 2 mm, L = 24 mm, D = L/3,
# container 1.75 L wide, E = 50 MPa, E* = 1.0e6, three turns): the rained CPU stand-in of the
# stiff depth pair with 1.5 times more beads across the stirrer, to see whether the depth
# dependence of the stand-ins shrinks as L/d grows towards the paper's 20. Beads rain in at
# 18,000 beads/s (the narrow stand-in's rise speed of the surface in a 2.25 times larger
# cross-section) with 0.3 m/s downwards, with their friction; the side wall is frictionless
# during the fill and gets walls.mu before the rotation (stage settle_wall).
name: rain3L12d_E50MPa_h1.25L
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.042, height: 0.054}
stirrer: {length: 0.024, diameter: 0.008, depth: 0.030, rate: 1.0, turns: 3.0}
fill: {method: rain, rain_rate: 18000.0, rain_velocity: 0.3, side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.6}
output: {timeseries_every: 100, snapshot_every_turns: 1.0, checkpoint_every_seconds: 120, stationary_turns: 1.0}
engine: {max_overlap_fraction: 0.3}
