# The smallest stirring run (about 1,300 beads, ~30 s on one CPU core): the CI end-to-end
# test and a quick check of an installation. Not physics-grade: the container is only
# 1.75 L wide and the bed 1.25 L deep.
name: tiny
seed: 3
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e6, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.020}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.010, rate: 1.0, turns: 1.5}
settle: {max_time: 0.4}
output: {timeseries_every: 100, snapshot_every_turns: 0.5, checkpoint_every_seconds: 600, progress_every_seconds: 10}
