# GPU study (issue 6), dense beds: the paper's set-up (Guillard, Forterre & Pouliquen, PRE 91,
# 022201, 2015) at full size (d = 1.5 mm, container 50 d x 130 d, L = 20 d, L/D = 6, 832
# triangles, 0.5 turn/s), with one turn instead of the paper's 20 to fit the GPU budget (see
# docs/reproduction.md); the stationary window is the second half turn. Poured without bead
# friction (fill.mu_during_pour = 0: packing fraction ~0.64).
#   warpdem sweep scenarios/study/study_dense.sweep.yaml -o results/study_dense
# The points keep the names of the former scenarios/study/study_E*.yaml (and of results/*.h5).
# Fig. 3 (drag against stiffness at one depth): 5, 15 and 50 MPa (E* = 1.4e5, 4.1e5, 1.4e6) at
# h = 3.9 L; Figs. 2 and 4 (drag against depth): h = 1, 2, 3.9 L at 5 and 50 MPa. Filled at the
# target E (no fill.E_during_fill: the unloading rearranges the bed, docs/scenarios.md, stage 5).
base:
  seed: 1
  beads: {d: 1.5e-3, density: 2500.0, E: 5.0e+6, nu: 0.45, e: 0.6, mu: 0.5}
  container: {diameter: 0.075, height: 0.195}
  stirrer: {length: 0.030, diameter: 0.005, facets: 32, segments: 12, depth: 0.03, rate: 0.5, turns: 1.0}
  time_step: {rayleigh_fraction: 0.15}
  # The side wall is frictionless while pouring and settling, then gets walls.mu and the bed
  # settles again (stage settle_wall): no reversed wall friction from the pour's rebound.
  fill: {packing_fraction: 0.63, mu_during_pour: 0.0, side_wall_mu_during_fill: 0.0}
  settle: {max_time: 0.4}
  output: {timeseries_every: 1000, snapshot_every_turns: 0.25, checkpoint_every_seconds: 60, progress_every_seconds: 30}
  # a rigid stirrer driven at a set speed can pinch a bead transiently beyond the 0.1 d default
  engine: {check_every: 500, max_overlap_fraction: 0.3}
zip:
  name:                        [study_E5MPa_h1L, study_E5MPa_h2L, study_E5MPa_h3.9L, study_E50MPa_h1L, study_E50MPa_h2L, study_E50MPa_h3.9L, study_E15MPa_h3.9L]
  beads.E:                     [5.0e+6,          5.0e+6,          5.0e+6,            5.0e+7,           5.0e+7,           5.0e+7,             1.5e+7]
  stirrer.depth_over_L:        [1,               2,               3.9,               1,                2,                3.9,                3.9]
  # the stiff deep run is the one Figs. 5-7 draw: snapshots every eighth of a turn
  output.snapshot_every_turns: [0.25,            0.25,            0.25,              0.25,             0.25,             0.125,              0.25]
