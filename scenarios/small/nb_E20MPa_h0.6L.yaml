# Small CPU stand-in for the paper's figures (notebooks/, when results/*.h5 are absent or
# WARPDEM_NOTEBOOK_SMALL=1): the tiny.yaml geometry (d = 2 mm, L = 8 d, L/D = 3, container
# 1.75 L), a dense bed (frictionless pour), one turn at 2 turn/s, stiff beads E = 20MPa
# (E* = E/(rho_g g d) = 4e+05), axis h = 0.6 L below the target surface. Four such runs (E = 5 and 20 MPa,
# h/L = 0.6 and 1.25) stand in for Figs. 2-7; they show the drag drop after the first
# half turn but are far too small and too soft for the paper's depth independence.
name: nb_E20MPa_h0.6L
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 2.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.020}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.010, rate: 2.0, turns: 1.0}
fill: {lattice_spacing: 1.1, mu_during_pour: 0.0}
settle: {ke_per_bead: 5.0e-12, max_time: 0.15}
output: {timeseries_every: 100, snapshot_every_turns: 0.125, checkpoint_every_seconds: 600, progress_every_seconds: 30}
