"""Shared device types of the step: closed sets as IntEnum, the structs the kernels pass
around, and the helper that records a launch.

Layout conventions of every kernel module
- Per-particle arrays are in *storage order*, which the rebuild re-sorts along the cell grid;
  `particle_id[i]` (State) is the persistent id of storage slot i. History is keyed by persistent ids.
- Per-slot tables (neighbours, pair springs, wall springs) are 2D arrays of shape
  (slots, n_particles), so that consecutive threads read consecutive addresses on the GPU.
- Positions are float64 (`wp.vec3d`), velocities and spins `vec_v`, radii `radius_t` (float64,
  below); forces, torques and springs are float32.
- Runtime parameters (dt, gravity, mesh motion, pair tables) are read from device arrays, so a
  captured CUDA graph never replays a stale scalar.
- Kernel parameters are grouped model / control / state in / state out, in that order.
"""

from enum import IntEnum

import warp as wp

# no adjoints: nothing differentiates through the step, and CI compiles half the code
wp.set_module_options({"enable_backward": False})

# The storage type of per-particle velocities [m/s] and spins [rad/s], in every kernel that
# reads or writes them. float64: at glass stiffness (dt ~ 50 ns) a half kick is a few float32
# ulps of v, and adding it in float32 rounds with a bias (a free fall ends percent off); the
# half kicks add in float64 whatever this is. `wp.vec3` stores them in float32.
vec_v = wp.vec3d

# The storage type of per-particle radii [m]. float64: an overlap r_i + r_j - |x_i - x_j| is
# ~1e-6 r at glass stiffness and a float32 radius is off by up to 6e-8 r: 4.5 % of the force
# on a 1 mm bead resting at 70 GPa. Overlaps are taken in float64 whatever this is.
# `wp.float32` stores them in float32.
radius_t = wp.float64


class Flag(IntEnum):
    """Entries of the int32 `flags` array. REBUILD asks for a neighbour-list rebuild; the others
    stop the run: set to 1 (plain stores: every writer writes the same value), read by the host
    every `check_every` steps."""

    REBUILD = 0
    NEIGHBOR_OVERFLOW = 1
    MESH_CANDIDATE_OVERFLOW = 2
    NEAR_MESH_OVERFLOW = 3
    MESH_CONTACT_OVERFLOW = 4
    NAN = 5
    LOST = 6
    OVERLAP = 7
    RECORD_OVERFLOW = 8
    WALL_OVERLAP = 9
    MESH_OVERLAP = 10


FLAG_COUNT = len(Flag)


class WallKind(IntEnum):
    """Analytic walls: an infinite plane, or an infinite cylinder with the particles inside or outside."""

    PLANE = 0
    CYLINDER_INSIDE = 1
    CYLINDER_OUTSIDE = 2


class ContactKind(IntEnum):
    """`ContactRecord.kind`: what particle id_i touches."""

    PARTICLE = 0
    WALL = 1
    MESH = 2


class Region(IntEnum):
    """Voronoi region of a triangle's closest point (`geometry.closest_point_triangle`), vertices
    v0, v1, v2: the face, edge k joining v_k and v_(k+1), vertex k."""

    FACE = 0
    EDGE0 = 1
    EDGE1 = 2
    EDGE2 = 3
    VERTEX0 = 4
    VERTEX1 = 5
    VERTEX2 = 6


@wp.struct
class PairMaterial:
    """Per material-pair tables, flattened [mat_i * n_materials + mat_j]."""

    n_materials: int
    y_eff: wp.array(dtype=float)  # Y* [Pa]
    g_eff: wp.array(dtype=float)  # G* [Pa]
    beta: wp.array(dtype=float)  # ln(e)/sqrt(ln(e)^2 + pi^2) [-]
    mu: wp.array(dtype=float)  # Coulomb friction [-]


@wp.struct
class ContactRecord:
    """Per-contact output of a recorded step (snapshots): each pair once, walls and meshes.

    force is the force on particle id_i from its partner [N]; branch runs from the partner's
    centre (particle) or the contact point (wall, mesh: r - delta/2 from the centre,
    `walls.wall_lever`) to the centre of id_i [m]."""

    enabled: int
    count: wp.array(dtype=wp.int32)
    kind: wp.array(dtype=wp.int32)
    id_i: wp.array(dtype=wp.int32)
    id_j: wp.array(dtype=wp.int32)
    force: wp.array(dtype=wp.vec3)
    branch: wp.array(dtype=wp.vec3d)


@wp.func
def record_contact(
    rec: ContactRecord, kind: int, id_i: int, id_j: int, force: wp.vec3, branch: wp.vec3d, flags: wp.array(dtype=wp.int32)
):
    slot = wp.atomic_add(rec.count, 0, 1)
    if slot < rec.kind.shape[0]:
        rec.kind[slot] = kind
        rec.id_i[slot] = id_i
        rec.id_j[slot] = id_j
        rec.force[slot] = force
        rec.branch[slot] = branch
    else:
        flags[Flag.RECORD_OVERFLOW] = 1


@wp.struct
class CellGrid:
    """Dense cell grid over a box; particles outside are clamped into the border cells."""

    lo: wp.vec3d  # [m]
    inv_cell: wp.float64  # [1/m]
    dims: wp.vec3i


def contact_record(capacity: int, enabled: bool, device) -> ContactRecord:
    """An empty contact list of `capacity` entries (a disabled one of 1 for unrecorded steps)."""
    r = ContactRecord()
    r.enabled = int(enabled)
    r.count = wp.zeros(1, dtype=wp.int32, device=device)
    r.kind = wp.zeros(capacity, dtype=wp.int32, device=device)
    r.id_i = wp.zeros(capacity, dtype=wp.int32, device=device)
    r.id_j = wp.zeros(capacity, dtype=wp.int32, device=device)
    r.force = wp.zeros(capacity, dtype=wp.vec3, device=device)
    r.branch = wp.zeros(capacity, dtype=wp.vec3d, device=device)
    return r


def record(kernel, dim, inputs, device) -> wp.Launch | None:
    """`kernel` over `dim` recorded as a wp.Launch to replay (cheap on the CPU, and what a CUDA
    graph captures); None for an empty dimension (nothing to launch)."""
    if (dim if isinstance(dim, int) else min(dim)) <= 0:
        return None
    return wp.launch(kernel, dim=dim, inputs=inputs, device=device, record_cmd=True)
