# GPU study (issue 6), loose beds stirred for three turns: the set-up of study_loose.sweep.yaml
# at 50 MPa with three turns instead of the paper's 20 (see docs/reproduction.md); the stationary
# window is the last 1.5 turns (the default: half the turns).
#   warpdem sweep scenarios/study/study_loose3.sweep.yaml -o results/study_loose3
# The points keep the names of the former scenarios/study/study_loose3_E50MPa_h*.yaml (names: below).
base:
  seed: 1
  beads: {d: 1.5e-3, density: 2500.0, E: 5.0e+7, nu: 0.45, e: 0.6, mu: 0.5}
  container: {diameter: 0.075, height: 0.195}
  stirrer: {length: 0.030, diameter: 0.005, facets: 32, segments: 12, depth: 0.03, rate: 0.5, turns: 3.0}
  time_step: {rayleigh_fraction: 0.15}
  # The side wall is frictionless while pouring and settling, then gets walls.mu and the bed
  # settles again (stage settle_wall): no reversed wall friction from the pour's rebound.
  fill: {packing_fraction: 0.60, side_wall_mu_during_fill: 0.0}
  settle: {max_time: 0.4}
  output: {timeseries_every: 1000, snapshot_every_turns: 0.125, checkpoint_every_seconds: 60, progress_every_seconds: 30}
  # a rigid stirrer driven at a set speed can pinch a bead transiently beyond the 0.1 d default
  engine: {check_every: 500, max_overlap_fraction: 0.3}
name: study_loose3
grid:
  stirrer.depth_over_L: [1, 2, 3.9]
names:
  study_loose3__stirrer.depth_over_L=1: study_loose3_E50MPa_h1L
  study_loose3__stirrer.depth_over_L=2: study_loose3_E50MPa_h2L
  study_loose3__stirrer.depth_over_L=3.9: study_loose3_E50MPa_h3.9L
