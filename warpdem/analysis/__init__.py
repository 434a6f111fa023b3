"""Analysis of outputs.

coarse         coarse graining of snapshots on a grid (stress, volume fraction, validity)
fields         `warpdem analyze`: time-averaged fields of a run written to analysis/<group>
runfile        reading run and reduced files (scenario, attributes, rotation rows)
profiles       the fields read back: axis profile, vertical cuts, stress ellipses
tables         run tables as pandas DataFrames: drag, series of runs, bubble sizes
notebook_data  the files the notebooks draw (results/, or cached small runs)
"""
