# stir_deep.yaml (4,888 beads, E = 5 MPa, 1.75 L wide) poured WITH bead friction (a looser bed),
# the side wall frictionless until the second settling, as pour_dense_E5MPa.yaml otherwise.
# About 6 minutes on one core.
name: pour_loose_E5MPa
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e6, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.056}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.040, rate: 1.0, turns: 1.0}
fill: {side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.6}
output: {timeseries_every: 100, snapshot_every_turns: 0.5, checkpoint_every_seconds: 120}
engine: {max_overlap_fraction: 0.3}
