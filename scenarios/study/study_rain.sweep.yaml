# The depth series that decides the paper's central claim (issue 20): the paper's set-up at
# full size (d = 1.5 mm, container 50 d x 130 d, L = 20 d, L/D = 6, 832 triangles, 0.5 turn/s)
# with its preparation, beads rained in from the top (fill.method: rain; the stirrer placed at
# h when the bed reaches it, the rain going on to the top), on the plateau of Fig. 3.
#   warpdem sweep scenarios/study/study_rain.sweep.yaml -o results/study_rain --max-wall 540
# (run it again, on the same or the next GPU machine, until every point is complete). The
# points run in the order listed: the two ends h/L 1 and 3.9 at 150 MPa, which decide the
# depth question; then the controls, which say what moves it (the rained ends depend on
# depth, and their side wall carries 2.5 % of the weight above the deep stirrer against the
# loose lattice pour's 46 %); then the 1.5 GPa ends, which test the third suspect, the
# stiffness (the paper's Figs. 2b and 4-7 are at 1.5 GPa), and last the middle depths, which
# give the shape of a depth dependence the ends have already shown.
#
# Points (the stationary drag is the mean over the last stationary_turns turns):
#   rain_E150MPa_h{1,3.9,2,3}L    150 MPa (E* = 4.1e6), 6 turns = the paper's 12 s, last 2 turns
#   rain_E1.5GPa_h{1,3.9}L        1.5 GPa (E* = 4.1e7, Figs. 2b, 4-7), 2 turns, last turn
#   lattice_E150MPa_h{1,3.9}L     control: the lattice pour instead of the rain, 3 turns
#   rain_wallmu_E150MPa_h{1,3.9}L control: side-wall friction on during the fill, 3 turns
# GPU cost at 1.26e9 particle-steps/s (H100, 302,043 beads): ~21 min a 150 MPa 6-turn point
# (4.64e6 rotation steps at dt = 2.59e-6 s, 18 min, the rain and settling ~3 min), ~25 min a
# 1.5 GPa 2-turn point (4.89e6 rotation steps at dt = 8.18e-7 s, the rain ~5 min), ~11 min a
# 3-turn control: about 3 hours in all. One point fits in one 30-minute GPU session only when
# the sweep starts on the session's first minutes (bench/gpu_session.sh study, calls of ~540 s).
base:
  seed: 1
  beads: {d: 1.5e-3, density: 2500.0, E: 1.5e+8, nu: 0.45, e: 0.6, mu: 0.5}
  container: {diameter: 0.075, height: 0.195}
  stirrer: {length: 0.030, diameter: 0.005, facets: 32, segments: 12, depth: 0.03, rate: 0.5, turns: 6}
  time_step: {rayleigh_fraction: 0.15}
  # beads rain with their friction; the side wall is frictionless during the fill and gets
  # walls.mu before the rotation (stage settle_wall); the count assumes a rained packing
  # fraction of 0.62, the depth obtained is measured after settling (depth_over_L)
  fill: {packing_fraction: 0.62, method: rain, rain_rate: 150000.0, rain_velocity: 0.5, side_wall_mu_during_fill: 0.0}
  settle: {max_time: 0.5}
  output: {timeseries_every: 1000, snapshot_every_turns: 0.5, stationary_turns: 2, checkpoint_every_seconds: 300}
  # a rigid stirrer driven at a set speed can pinch a bead transiently beyond the 0.1 d default
  engine: {check_every: 500, max_overlap_fraction: 0.3}
zip:
  name: [rain_E150MPa_h1L, rain_E150MPa_h3.9L, rain_wallmu_E150MPa_h3.9L, rain_wallmu_E150MPa_h1L, lattice_E150MPa_h3.9L, lattice_E150MPa_h1L, rain_E1.5GPa_h1L, rain_E1.5GPa_h3.9L, rain_E150MPa_h2L, rain_E150MPa_h3L]
  beads.E:                        [1.5e+8, 1.5e+8, 1.5e+8, 1.5e+8, 1.5e+8, 1.5e+8, 1.5e+9, 1.5e+9, 1.5e+8, 1.5e+8]
  stirrer.depth_over_L:           [1, 3.9, 3.9, 1, 3.9, 1, 1, 3.9, 2, 3]
  stirrer.turns:                  [6, 6, 3, 3, 3, 3, 2, 2, 6, 6]
  output.stationary_turns:        [2, 2, 1, 1, 1, 1, 1, 1, 2, 2]
  fill.method:                    [rain, rain, rain, rain, lattice, lattice, rain, rain, rain, rain]
  fill.side_wall_mu_during_fill:  [0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
