# rain3_E50MPa_h3.75L.yaml with the side wall's friction on during the fill (0.5, the walls.mu it
# keeps for the rotation, as beads.mu), all else equal: the CPU stand-in
# of issue 20's control 'wall friction during the fill on against off' (the paper-size points
# rain_wallmu_E150MPa_h{1,3.9}L of scenarios/study/study_rain.sweep.yaml). The rained
# paper-size bed, filled with a frictionless side wall, hangs 2.5 % of the weight above the deep
# stirrer on the wall, where the paper reports 45 %.
name: rain3wallmu_E50MPa_h3.75L
seed: 1
beads: {d: 2.0e-3, density: 2500.0, E: 5.0e7, nu: 0.45, e: 0.6, mu: 0.5}
container: {diameter: 0.028, height: 0.076}
stirrer: {length: 0.016, diameter: 0.00533, depth: 0.060, rate: 1.0, turns: 3.0}
fill: {method: rain, rain_rate: 8000.0, rain_velocity: 0.3, side_wall_mu_during_fill: 0.5}
settle: {max_time: 0.6}
output: {timeseries_every: 100, snapshot_every_turns: 1.0, checkpoint_every_seconds: 120, stationary_turns: 1.0}
engine: {max_overlap_fraction: 0.3}
