# The rain fill on a small CPU run (about 3,200 beads, a few minutes on one core): beads are
# inserted during the run at 8,000 beads/s (0.084 kg/s, the surface rising ~0.07 m/s) from
# a slab 5 d above the container's height, with 0.3 m/s downwards, up to the stirrer's level;
# the stirrer is placed there and the rain goes on to the top (docs/scenarios.md, The rain
# fill). With friction throughout the rain; the side wall is frictionless during the fill and
# gets walls.mu before the rotation (stage settle_wall). Not physics-grade: the container is
# only 1.75 L wide; the bed is tall enough for a bulk packing fraction below the stirrer.
# Measured (CPU, one core, ~5 minutes): the rained column below the stirrer 0.603, the bed
# 0.604 (bulk), h/L = 0.70; drag 0.154 N in the first half turn, 0.135 N over the second.
name: rain_small
seed: 5
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e6, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.036}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.010, rate: 1.0, turns: 1.0}
fill: {method: rain, rain_rate: 8000.0, rain_velocity: 0.3, side_wall_mu_during_fill: 0.0}
settle: {max_time: 0.3}
output: {timeseries_every: 100, snapshot_every_turns: 0.5, checkpoint_every_seconds: 120, progress_every_seconds: 10}
# a rigid stirrer driven at a set speed can pinch a soft bead transiently beyond the 0.1 d default
engine: {max_overlap_fraction: 0.3}
