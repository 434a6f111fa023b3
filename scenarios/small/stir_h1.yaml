# The stirring experiment scaled down to run on a 2-core CPU in a few minutes:
# about 4,000 beads of d = 2 mm, E = 5 MPa (E* = 1e5), cylinder L = 8 d = 16 mm, L/D = 6,
# container diameter 2.5 L = 40 mm, axis depth h = 1.25 L, 2 turns at 1 turn/s.
name: stir_h1
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e6, nu: 0.45, e: 0.6, mu: 0.5}
walls: {mu: 0.5}
container: {diameter: 0.040, height: 0.040}
stirrer: {length: 0.016, diameter: 0.002667, depth: 0.020, rate: 1.0, turns: 2}
time_step: {rayleigh_fraction: 0.15}
settle: {max_time: 0.6}
output: {timeseries_every: 100, snapshot_every_turns: 0.5, checkpoint_every_seconds: 60}
