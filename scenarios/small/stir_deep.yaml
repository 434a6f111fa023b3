# A deep, narrow version of the stirring experiment that a 2-core CPU runs in ~3 minutes:
# about 5,000 beads of d = 2 mm, E = 5 MPa (E* = 1e5), L = 8 d, L/D = 3, axis depth
# h = 2.5 L below the target surface, container 1.75 L wide, one turn at 1 turn/s.
# The beads are poured without friction (fill.mu_during_pour: 0; friction is restored before
# settling), which gives a dense bed (phi ~ 0.6); poured with friction from the insertion
# lattice the bed stays loose (phi ~ 0.55) and the drag does not drop after the first half
# turn. With this preparation it drops to about half (the paper's Fig. 2 effect).
name: stir_deep
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e6, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.056}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.040, rate: 1.0, turns: 1.0}
fill: {mu_during_pour: 0.0}
settle: {max_time: 0.3}
output: {timeseries_every: 100, snapshot_every_turns: 0.5, checkpoint_every_seconds: 120}
# a rigid stirrer driven at a set speed can pinch a soft bead transiently beyond the 0.1 d
# default (seen on a GPU-filled bed of this scenario: 0.103 d at 0.05 turn, then back)
engine: {max_overlap_fraction: 0.3}
