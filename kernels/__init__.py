"""Warp device code of warpdem (installed as `warpdem.kernels`). Each step module holds its
kernels and, beside them, the plain wrappers that record their launches from (model, state,
control, contacts).

- types: closed sets (flags, wall kinds, contact kinds, triangle regions) and shared structs.
- contact_law: the Hertz-Mindlin contact law as small pure @wp.func's.
- geometry: closest point on a triangle, rotations (float64).
- integrate: clock, mesh pose, velocity Verlet.
- insert: parked beads activated at their scheduled step (insertion during a run).
- neighbors: cell sort, Verlet list, pair-history remap.
- pairs: one pair's contact from a neighbour slot, and the slot bit masks.
- particle_contacts: particle-particle forces (one walk per device), with the walls' share.
- walls: analytic walls: gap, contact law, per-wall sums.
- mesh_candidates: the near-mesh candidate triangles of a rebuild.
- mesh_contacts: particle-triangle forces (on CUDA the candidates tested in lanes first).
- diagnostics: energy, momentum and contact counts for the time series.
- coarse: coarse-graining of stress and volume fraction on a grid (analysis).
"""

from . import (  # noqa: F401
    coarse,
    contact_law,
    diagnostics,
    geometry,
    insert,
    integrate,
    mesh_candidates,
    mesh_contacts,
    neighbors,
    pairs,
    particle_contacts,
    types,
    walls,
)
