"""Warp device code of warpdem (installed as `warpdem.kernels`).

- contact_law: the Hertz-Mindlin contact law as small pure @wp.func's.
- geometry: closest point on a triangle, rotations (float64).
- dem: every step and rebuild kernel (one module, compiled once).
- coarse: coarse-graining of stress and volume fraction on a grid (analysis, issue 4).
"""

from . import coarse, contact_law, dem, geometry  # noqa: F401
