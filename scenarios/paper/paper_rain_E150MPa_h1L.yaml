# Guillard, Forterre & Pouliquen, PRE 91, 022201 (2015), with the paper's preparation: "grains
# are first released from the top in the box under gravity", filled to h, the cylinder
# placed, the filling finished to the top (issue 20, the depth series at E = 150 MPa).
# d = 1.5 mm, rho_g = 2500, nu = 0.45, e = 0.6, mu = 0.5; container 50 d x 130 d;
# stirrer L = 20 d = 30 mm, L/D = 6, 832 triangles, axis h = 1 L below the target surface;
# E = 150 MPa (E* = 4.1e6, on the plateau of Fig. 3); 0.5 turn/s for the paper's 12 s (6 turns).
# The rain: 150,000 beads/s (0.44 kg/s; the surface rises ~0.1 m/s, about 2 s for the
# ~300,000 beads) from a slab 5 d above container.height, 0.5 m/s downwards: a batch of ~850
# beads every 5.7 ms in a one-diameter slab (volume fraction 0.11). The beads rain with their
# friction; the side wall is frictionless during the fill and gets walls.mu before the rotation
# (stage settle_wall). The bead count assumes a rained packing fraction of 0.62; the depth
# actually obtained is measured after settling (depth_over_L).
# GPU: about 1.4e12 particle-steps, ~17 minutes on one H100 at 1.4e9 particle-steps/s; split
# it over commands with --max-wall and --resume.
name: paper_rain_E150MPa_h1L
seed: 1
beads: {d: 1.5e-3, density: 2500.0, E: 1.5e+08, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.075, height: 0.195}
stirrer: {length: 0.030, diameter: 0.005, facets: 32, segments: 12, depth: 0.03, rate: 0.5, turns: 6}
time_step: {rayleigh_fraction: 0.15}
fill: {packing_fraction: 0.62, method: rain, rain_rate: 150000.0, rain_velocity: 0.5, side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.5}
output: {timeseries_every: 1000, snapshot_every_turns: 0.5, stationary_turns: 2, checkpoint_every_seconds: 300}
# a rigid stirrer driven at a set speed can pinch a bead transiently beyond the 0.1 d default
engine: {check_every: 500, max_overlap_fraction: 0.3}
