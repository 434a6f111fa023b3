"""The stirring experiment of Guillard et al. 2015 on the engine.

config (the typed scenario), apparatus (container, stirrer, materials, bead insertion),
protocol (one class per stage), measure (bed and drag measurements), record (time series,
snapshots), progress (logging and progress bars), runner (the stages in order, checkpoints,
resume).
"""
