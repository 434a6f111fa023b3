# The CPU stand-in of the stiff depth pair in a container 2.5 L wide, as the paper's (stir_deep
# is 1.75 L wide): E = 50 MPa (E* = 1.0e6), d = 2 mm, L = 8 d, L/D = 3, the axis 0.016 m above
# the floor, h = 1.25 L below the target surface, one turn at 1 turn/s. About 20 minutes on one core.
name: wide_E50MPa_h1.25L
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.040, height: 0.036}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.020, rate: 1.0, turns: 1.0}
fill: {mu_during_pour: 0.0}
settle: {max_time: 0.3}
output: {timeseries_every: 100, snapshot_every_turns: 0.5, checkpoint_every_seconds: 120}
# a rigid stirrer driven at a set speed can pinch a bead transiently beyond the 0.1 d default
engine: {max_overlap_fraction: 0.3}
