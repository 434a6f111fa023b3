# loose3_E50MPa_h2.5L.yaml (d = 2 mm, L = 8 d, container 1.75 L wide, E = 50 MPa, E* = 1.0e6, three
# turns) with the rain fill instead of the lattice pour, all else equal: the CPU stand-in of
# issue 20's control 'the lattice pour against the rain'. Beads rain in at 8,000 beads/s with
# 0.3 m/s downwards (as rain_small.yaml), with their friction; the side wall is frictionless
# during the fill and gets walls.mu before the rotation (stage settle_wall).
name: rain3_E50MPa_h2.5L
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.056}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.040, rate: 1.0, turns: 3.0}
fill: {method: rain, rain_rate: 8000.0, rain_velocity: 0.3, side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.6}
output: {timeseries_every: 100, snapshot_every_turns: 1.0, checkpoint_every_seconds: 120, stationary_turns: 1.0}
engine: {max_overlap_fraction: 0.3}
