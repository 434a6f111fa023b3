# GPU study run (issue 6): the paper's set-up (Guillard, Forterre & Pouliquen, PRE 91, 022201, 2015)
# at full size (d = 1.5 mm, container 50 d x 130 d, L = 20 d, L/D = 6, 832 triangles, 0.5 turn/s),
# with one turn instead of the paper's 20 to fit the GPU budget (see docs/reproduction.md);
# the stationary window is the second half turn.
# Poured WITH bead friction (a looser bed, packing fraction ~0.58-0.60 instead of 0.64): against
# study_E50MPa_h3.9L, whose dense bed the stirring lifts against the side wall (docs/reproduction.md).
# Filled at the target E (no fill.E_during_fill: the unloading rearranges the bed, docs/scenarios.md, stage 5).
name: study_loose_E150MPa_h3.9L
seed: 1
beads: {d: 1.5e-3, density: 2500.0, E: 1.5e+08, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.075, height: 0.195}
stirrer: {length: 0.030, diameter: 0.005, facets: 32, segments: 12, depth: 0.117, rate: 0.5, turns: 1.0}
time_step: {rayleigh_fraction: 0.15}
# The side wall is frictionless while pouring and settling, then gets walls.mu and the bed
# settles again (stage settle_wall): no reversed wall friction from the pour's rebound.
fill: {packing_fraction: 0.60, side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.4}
output: {timeseries_every: 1000, snapshot_every_turns: 0.125, checkpoint_every_seconds: 60, progress_every_seconds: 30}
# a rigid stirrer driven at a set speed can pinch a bead transiently beyond the 0.1 d default
engine: {check_every: 500, max_overlap_fraction: 0.3}
