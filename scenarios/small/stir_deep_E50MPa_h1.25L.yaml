# scenarios/small/stir_deep_E50MPa.yaml with the axis at the same height above the floor but h = 1.25 L
# below the surface (container height 0.036 m instead of 0.056 m): the depth pair of the CPU stand-in.
name: stir_deep_E50MPa_h1.25L
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.036}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.020, rate: 1.0, turns: 1.0}
fill: {mu_during_pour: 0.0}
settle: {max_time: 0.3}
output: {timeseries_every: 100, snapshot_every_turns: 0.5, checkpoint_every_seconds: 120}
# a rigid stirrer driven at a set speed can pinch a soft bead transiently beyond the 0.1 d
# default (seen on a GPU-filled bed of stir_deep.yaml: 0.103 d at 0.05 turn, then back)
engine: {max_overlap_fraction: 0.3}
