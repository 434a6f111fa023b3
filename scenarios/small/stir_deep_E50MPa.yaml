# scenarios/small/stir_deep.yaml with beads 10 times stiffer, E = 50 MPa (E* = 1.0e6, the
# paper's plateau threshold): the CPU check of the paper's "with stiffer particles the drag
# after the first half turn exhibits a more pronounced decrease". dt is 3.2 times smaller,
# so it takes ~3 times longer (about 10 minutes on one busy core).
name: stir_deep_E50MPa
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.056}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.040, rate: 1.0, turns: 1.0}
fill: {mu_during_pour: 0.0}
settle: {max_time: 0.3}
output: {timeseries_every: 100, snapshot_every_turns: 0.5, checkpoint_every_seconds: 120}
# a rigid stirrer driven at a set speed can pinch a soft bead transiently beyond the 0.1 d
# default (seen on a GPU-filled bed of stir_deep.yaml: 0.103 d at 0.05 turn, then back)
engine: {max_overlap_fraction: 0.3}
