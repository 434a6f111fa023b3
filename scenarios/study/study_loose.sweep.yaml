# GPU study (issue 6), loose beds: the set-up of study_dense.sweep.yaml (the paper's, at full
# size, one turn; the stationary window is the second half turn), poured WITH bead friction (a
# looser bed, packing fraction ~0.58-0.60 instead of 0.64): against the dense beds, which the
# stirring lifts against the side wall (docs/reproduction.md). Filled at the target E.
#   warpdem sweep scenarios/study/study_loose.sweep.yaml -o results/study_loose
# The points keep the names of the former scenarios/study/study_loose_E*.yaml (and of results/*.h5):
# h = 1, 2, 3.9 L at 5 and 50 MPa (Figs. 2 and 4), and 5 to 500 MPa at h = 3.9 L (Fig. 3).
base:
  seed: 1
  beads: {d: 1.5e-3, density: 2500.0, E: 5.0e+6, nu: 0.45, e: 0.6, mu: 0.5}
  container: {diameter: 0.075, height: 0.195}
  stirrer: {length: 0.030, diameter: 0.005, facets: 32, segments: 12, depth: 0.03, rate: 0.5, turns: 1.0}
  time_step: {rayleigh_fraction: 0.15}
  # The side wall is frictionless while pouring and settling, then gets walls.mu and the bed
  # settles again (stage settle_wall): no reversed wall friction from the pour's rebound.
  fill: {packing_fraction: 0.60, side_wall_mu_during_fill: 0.0}
  settle: {max_time: 0.4}
  output: {timeseries_every: 1000, snapshot_every_turns: 0.25, checkpoint_every_seconds: 60, progress_every_seconds: 30}
  # a rigid stirrer driven at a set speed can pinch a bead transiently beyond the 0.1 d default
  engine: {check_every: 500, max_overlap_fraction: 0.3}
zip:
  name:                        [study_loose_E5MPa_h1L, study_loose_E5MPa_h2L, study_loose_E5MPa_h3.9L, study_loose_E50MPa_h1L, study_loose_E50MPa_h2L, study_loose_E50MPa_h3.9L, study_loose_E15MPa_h3.9L, study_loose_E150MPa_h3.9L, study_loose_E500MPa_h3.9L]
  beads.E:                     [5.0e+6,                5.0e+6,                5.0e+6,                  5.0e+7,                 5.0e+7,                 5.0e+7,                   1.5e+7,                   1.5e+8,                    5.0e+8]
  stirrer.depth_over_L:        [1,                     2,                     3.9,                     1,                      2,                      3.9,                      3.9,                      3.9,                       3.9]
  # the deep runs (Figs. 3, 5-7): snapshots every eighth of a turn
  output.snapshot_every_turns: [0.25,                  0.25,                  0.125,                   0.25,                   0.25,                   0.125,                    0.125,                    0.125,                     0.125]
