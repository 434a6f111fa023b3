"""Warp device code of warpdem (installed as `warpdem.kernels`).

- contact_law: the Hertz-Mindlin contact law as small pure @wp.func's.
- geometry: closest point on a triangle, rotations (float64).
- dem: every step and rebuild kernel (one module, compiled once).
"""

from . import contact_law, dem, geometry  # noqa: F401
