# Guillard, Forterre & Pouliquen, PRE 91, 022201 (2015): Fig. 3, h/L = 3.7, E = 5e+06 Pa (E* = 1.4e+05)
# d = 1.5 mm, rho_g = 2500, nu = 0.45, e = 0.6, mu = 0.5; container 50 d x 130 d;
# stirrer L = 20 d = 30 mm, L/D = 6, 832 triangles; 0.5 turn/s for 20 turns (the paper
# says both "0.5 rotation per second" and "12 s ... 20 rotations"; the rate is kept here).
# The paper quotes ~350,000 beads, which would need a packing fraction of 0.72 in this
# container; the bead count here follows from fill.packing_fraction = 0.63 (~305,000).
name: fig3_E5MPa_h3.7L
seed: 1
beads: {d: 1.5e-3, density: 2500.0, E: 5e+06, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.075, height: 0.195}
stirrer: {length: 0.030, diameter: 0.005, facets: 32, segments: 12, depth: 0.111, rate: 0.5, turns: 20}
time_step: {rayleigh_fraction: 0.15}
# Poured without friction (restored before settling): the insertion lattice falls only a few
# d, and poured with friction the bed stays loose (phi ~ 0.55), which hides the drag drop
# after the first half turn in the small runs (see scenarios/small/stir_deep.yaml).
# The side wall is frictionless while pouring and settling, then gets walls.mu and the bed
# settles again (stage settle_wall): no reversed wall friction from the pour's rebound.
fill: {packing_fraction: 0.63, mu_during_pour: 0.0, side_wall_mu_during_fill: 0.0}
settle: {max_time: 3.0}
output: {timeseries_every: 1000, snapshot_every_turns: 0.5, checkpoint_every_seconds: 300}
# a rigid stirrer driven at a set speed can pinch a bead transiently beyond the 0.1 d default
engine: {check_every: 500, max_overlap_fraction: 0.3}
