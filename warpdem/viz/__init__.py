"""Plots and 3D renderings of outputs."""
