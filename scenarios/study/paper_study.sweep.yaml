# The paper's whole study as one sweep (issue 22), for a machine of several GPUs: one point a GPU
# (`warpdem sweep` starts one Dask worker per GPU), each the set-up of study_rain.sweep.yaml (the
# paper's size: d = 1.5 mm, container 50 d x 130 d, L = 20 d, L/D = 6, 832 triangles, 0.5 turn/s;
# beads rained in, the stirrer placed at h when the bed reaches it) for the paper's 12 s (6 turns,
# the stationary drag over the last 2):
#   Figs. 2a, 2b and 4: E = 5 MPa and 1.5 GPa at h/L = 1, 2, 3, 3.9 (the grid, 8 points)
#   Fig. 3: E = 5, 15, 50, 150, 500 MPa and 1.5 GPa at h/L = 3.7 (the points, 6)
#   warpdem sweep scenarios/study/paper_study.sweep.yaml -o runs/paper --max-wall 540
# (run it again on the warm machine until every point is complete; DIR/calls.jsonl records each
# call's points, particle-steps and aggregate rate: docs/sweep.md). GPU cost at 1.26e9
# particle-steps/s (H100), growing as sqrt(E) (dt ~ E^-1/2): ~21 min a 150 MPa point, ~1 h a
# 1.5 GPa one, ~4 min a 5 MPa one; about 7 GPU hours in all, a little over an hour on eight GPUs
# (the five 1.5 GPa points set the length).
base:
  seed: 1
  beads: {d: 1.5e-3, density: 2500.0, E: 1.5e+8, nu: 0.45, e: 0.6, mu: 0.5}
  container: {diameter: 0.075, height: 0.195}
  stirrer: {length: 0.030, diameter: 0.005, facets: 32, segments: 12, depth: 0.03, rate: 0.5, turns: 6}
  time_step: {rayleigh_fraction: 0.15}
  fill: {packing_fraction: 0.62, method: rain, rain_rate: 150000.0, rain_velocity: 0.5, side_wall_mu_during_fill: 0.0}
  settle: {max_time: 0.5}
  output: {timeseries_every: 1000, snapshot_every_turns: 0.5, stationary_turns: 2, checkpoint_every_seconds: 300}
  # a rigid stirrer driven at a set speed can pinch a bead transiently beyond the 0.1 d default
  engine: {check_every: 500, max_overlap_fraction: 0.3}
name: "paper_E{beads.E:g}_h{stirrer.depth_over_L}L"
grid:
  beads.E: [5.0e+6, 1.5e+9]
  stirrer.depth_over_L: [1, 2, 3, 3.9]
points:
  - {beads.E: 5.0e+6, stirrer.depth_over_L: 3.7, name: paper_fig3_E5e+06}
  - {beads.E: 1.5e+7, stirrer.depth_over_L: 3.7, name: paper_fig3_E1.5e+07}
  - {beads.E: 5.0e+7, stirrer.depth_over_L: 3.7, name: paper_fig3_E5e+07}
  - {beads.E: 1.5e+8, stirrer.depth_over_L: 3.7, name: paper_fig3_E1.5e+08}
  - {beads.E: 5.0e+8, stirrer.depth_over_L: 3.7, name: paper_fig3_E5e+08}
  - {beads.E: 1.5e+9, stirrer.depth_over_L: 3.7, name: paper_fig3_E1.5e+09}
