# stir_deep.yaml (4,888 beads, E = 5 MPa, h/L = 2.4, 1.75 L wide) with the study's fill: poured
# without bead friction (a dense bed), the side wall frictionless until the second settling.
# Against pour_loose_E5MPa.yaml: does the stirring lift the bed against its side wall?
# About 6 minutes on one core.
name: pour_dense_E5MPa
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e6, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.056}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.040, rate: 1.0, turns: 1.0}
fill: {mu_during_pour: 0.0, side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.6}
output: {timeseries_every: 100, snapshot_every_turns: 0.5, checkpoint_every_seconds: 120}
engine: {max_overlap_fraction: 0.3}
