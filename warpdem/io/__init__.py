"""Files: the HDF5 output layout, checkpoints and reduced results."""
