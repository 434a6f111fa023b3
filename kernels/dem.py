"""All DEM step and rebuild kernels (one Warp module, so CI compiles it once).

Layout conventions
- Per-particle arrays are in *storage order*, which the rebuild re-sorts along the cell grid;
  `particle_id[i]` is the persistent id of storage slot i. History is keyed by persistent ids.
- Per-slot tables (neighbours, pair springs, wall springs) are 2D arrays of shape
  (slots, n_particles), so that consecutive threads read consecutive addresses on the GPU.
- Positions are float64 (`wp.vec3d`); velocities, forces, torques and springs are float32.
- Runtime parameters (dt, mesh angular velocity) are read from device arrays, so a captured
  CUDA graph never replays a stale scalar.

Flags (int32 array `flags`): FLAG_REBUILD asks for a neighbour-list rebuild; the other
entries are error conditions, set to 1 (plain stores: every writer writes the same value)
and read by the host every `check_every` steps.
"""

from typing import Any

import warp as wp

from .contact_law import coulomb_cap, hertz_normal_force, hertz_tangential_coefficients, tangential_spring_update
from .geometry import closest_point_triangle, rotate_about_axis

# no adjoints: nothing differentiates through the step, and CI compiles half the code
wp.set_module_options({"enable_backward": False})

FLAG_REBUILD = wp.constant(0)
ERR_NEIGHBOR_OVERFLOW = wp.constant(1)
ERR_MESH_CANDIDATE_OVERFLOW = wp.constant(2)
ERR_NEAR_MESH_OVERFLOW = wp.constant(3)
ERR_MESH_CONTACT_OVERFLOW = wp.constant(4)
ERR_NAN = wp.constant(5)
ERR_LOST = wp.constant(6)
ERR_OVERLAP = wp.constant(7)
ERR_RECORD_OVERFLOW = wp.constant(8)
ERR_WALL_OVERLAP = wp.constant(9)
ERR_MESH_OVERLAP = wp.constant(10)
NUM_FLAGS = 11

CONTACT_PARTICLE = wp.constant(0)
CONTACT_WALL = wp.constant(1)
CONTACT_MESH = wp.constant(2)

WALL_PLANE = wp.constant(0)
WALL_CYLINDER_INSIDE = wp.constant(1)
WALL_CYLINDER_OUTSIDE = wp.constant(2)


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
    centre (particle) or the contact point (wall, mesh) to the centre of id_i [m]."""

    enabled: int
    count: wp.array(dtype=wp.int32)
    kind: wp.array(dtype=wp.int32)
    id_i: wp.array(dtype=wp.int32)
    id_j: wp.array(dtype=wp.int32)
    force: wp.array(dtype=wp.vec3)
    branch: wp.array(dtype=wp.vec3d)


@wp.func
def record_contact(rec: ContactRecord, kind: int, id_i: int, id_j: int, force: wp.vec3, branch: wp.vec3d, flags: wp.array(dtype=wp.int32)):
    slot = wp.atomic_add(rec.count, 0, 1)
    if slot < rec.kind.shape[0]:
        rec.kind[slot] = kind
        rec.id_i[slot] = id_i
        rec.id_j[slot] = id_j
        rec.force[slot] = force
        rec.branch[slot] = branch
    else:
        flags[ERR_RECORD_OVERFLOW] = 1


@wp.struct
class CellGrid:
    """Dense cell grid over a box; particles outside are clamped into the border cells."""

    lo: wp.vec3d  # [m]
    inv_cell: wp.float64  # [1/m]
    dims: wp.vec3i


# ----------------------------------------------------------------------------------------
# Clock, mesh kinematics and integration
# ----------------------------------------------------------------------------------------


@wp.kernel
def advance_clock(
    dt: wp.array(dtype=wp.float64),
    time: wp.array(dtype=wp.float64),
    step: wp.array(dtype=wp.int64),
    force_rebuild_every: int,
    mesh_omega: wp.array(dtype=wp.float64),
    mesh_velocity: wp.array(dtype=wp.vec3d),
    mesh_angle: wp.array(dtype=wp.float64),
    mesh_offset: wp.array(dtype=wp.vec3d),
    mesh_force: wp.array(dtype=wp.vec3d),
    mesh_torque: wp.array(dtype=wp.vec3d),
    flags: wp.array(dtype=wp.int32),
):
    """One thread: advance time and the prescribed mesh motion, and clear the mesh force
    reductions (the wall sums are made on demand: `sum_wall_forces`)."""
    h = dt[0]
    time[0] = time[0] + h
    step[0] = step[0] + wp.int64(1)
    if force_rebuild_every > 0:
        if step[0] % wp.int64(force_rebuild_every) == wp.int64(0):
            flags[FLAG_REBUILD] = 1
    for m in range(mesh_angle.shape[0]):
        mesh_angle[m] = mesh_angle[m] + mesh_omega[m] * h
        mesh_offset[m] = mesh_offset[m] + mesh_velocity[m] * h
        mesh_force[m] = wp.vec3d(0.0, 0.0, 0.0)
        mesh_torque[m] = wp.vec3d(0.0, 0.0, 0.0)


@wp.kernel
def update_mesh_vertices(
    vertex_local: wp.array(dtype=wp.vec3d),
    vertex_mesh: wp.array(dtype=wp.int32),
    mesh_pivot: wp.array(dtype=wp.vec3d),
    mesh_axis: wp.array(dtype=wp.vec3d),
    mesh_angle: wp.array(dtype=wp.float64),
    mesh_offset: wp.array(dtype=wp.vec3d),
    vertex_at_build: wp.array(dtype=wp.vec3d),
    half_skin_sq: wp.float64,
    vertex_world: wp.array(dtype=wp.vec3d),
    flags: wp.array(dtype=wp.int32),
):
    """World position of each vertex: pivot + offset + R(axis, angle) (local - pivot)."""
    v = wp.tid()
    m = vertex_mesh[v]
    p = mesh_pivot[m]
    xw = p + mesh_offset[m] + rotate_about_axis(vertex_local[v] - p, mesh_axis[m], mesh_angle[m])
    vertex_world[v] = xw
    d = xw - vertex_at_build[v]
    if wp.dot(d, d) > half_skin_sq:
        flags[FLAG_REBUILD] = 1


@wp.struct
class Integrator:
    """What the half kicks and the drift read besides the state: masses, gravity, damping,
    the time step and the rebuild and domain checks."""

    inv_mass: wp.array(dtype=float)  # [1/kg], 0: fixed particle
    inv_inertia: wp.array(dtype=float)  # [1/(kg m^2)]
    gravity: wp.array(dtype=wp.vec3)  # [m/s^2], one element
    damping: float  # [1/s]
    dt: wp.array(dtype=wp.float64)  # [s], one element (a device array: graphs replay it)
    x_at_build: wp.array(dtype=wp.vec3d)  # [m], positions at the last rebuild
    half_skin_sq: wp.float64  # [m^2]
    check_domain: int
    domain_lo: wp.vec3d  # [m]
    domain_hi: wp.vec3d  # [m]


@wp.func
def half_kick(vi: wp.vec3, wi: wp.vec3, fi: wp.vec3, ti: wp.vec3, fe: wp.vec3, im: float, inv_i: float, g: wp.vec3, damping: float, h: float):
    """v += a dt/2, w += alpha dt/2 with a = (f + f_ext)/m + g - damping v [m/s^2]."""
    return vi + ((fi + fe) * im + g - damping * vi) * (0.5 * h), wi + (ti * inv_i - damping * wi) * (0.5 * h)


@wp.func
def drift(i: int, vi: wp.vec3, wi: wp.vec3, h: float, p: Integrator, x: wp.array(dtype=wp.vec3d), flags: wp.array(dtype=wp.int32)):
    """x += v dt [m]; flags a NaN, a particle outside the domain, and a move of more than half
    the skin since the last build (FLAG_REBUILD)."""
    xi = x[i] + wp.vec3d(vi) * wp.float64(h)
    x[i] = xi
    if not (wp.isfinite(xi) and wp.isfinite(vi) and wp.isfinite(wi)):
        flags[ERR_NAN] = 1
    if p.check_domain != 0:
        for k in range(3):
            if xi[k] < p.domain_lo[k] or xi[k] > p.domain_hi[k]:
                flags[ERR_LOST] = 1
    d = xi - p.x_at_build[i]
    if wp.dot(d, d) > p.half_skin_sq:
        flags[FLAG_REBUILD] = 1


@wp.func
def total_force(
    i: int,
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    near_flag: wp.array(dtype=wp.int32),
    scratch_mesh_f: wp.array(dtype=wp.vec3),
    scratch_mesh_t: wp.array(dtype=wp.vec3),
):
    """Contact force [N] and torque [N m]: the particle kernel's, plus for a near-mesh particle
    the mesh kernel's from its near slot near_flag[i] - 1 (written back to f and torque)."""
    fi = f[i]
    ti = torque[i]
    kn = near_flag[i]
    if kn > 0:
        fi = fi + scratch_mesh_f[kn - 1]
        ti = ti + scratch_mesh_t[kn - 1]
        f[i] = fi
        torque[i] = ti
    return fi, ti


@wp.kernel
def integrate_begin(
    p: Integrator,
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    f_ext: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
):
    """Velocity Verlet, first half: v += a dt/2, w += alpha dt/2, x += v dt.

    a = (f + f_ext)/m + g - damping v. Particles with inv_mass = 0 are fixed.
    Sets FLAG_REBUILD when the particle moved more than half the skin since the last build.
    """
    i = wp.tid()
    im = p.inv_mass[i]
    if im == 0.0:
        return
    h = float(p.dt[0])
    vi, wi = half_kick(v[i], w[i], f[i], torque[i], f_ext[i], im, p.inv_inertia[i], p.gravity[0], p.damping, h)
    v[i] = vi
    w[i] = wi
    drift(i, vi, wi, h, p, x, flags)


@wp.kernel
def integrate_end(
    p: Integrator,
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    f_ext: wp.array(dtype=wp.vec3),
    near_flag: wp.array(dtype=wp.int32),
    scratch_mesh_f: wp.array(dtype=wp.vec3),
    scratch_mesh_t: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
):
    """Velocity Verlet, second half: v += a dt/2 with the new forces (`total_force`: the mesh
    kernel leaves its forces in near slots, so that it can run beside the particle kernel)."""
    i = wp.tid()
    im = p.inv_mass[i]
    if im == 0.0:
        return
    fi, ti = total_force(i, f, torque, near_flag, scratch_mesh_f, scratch_mesh_t)
    vi, wi = half_kick(v[i], w[i], fi, ti, f_ext[i], im, p.inv_inertia[i], p.gravity[0], p.damping, float(p.dt[0]))
    v[i] = vi
    w[i] = wi


@wp.kernel
def integrate_end_begin(
    p: Integrator,
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    f_ext: wp.array(dtype=wp.vec3),
    near_flag: wp.array(dtype=wp.int32),
    scratch_mesh_f: wp.array(dtype=wp.vec3),
    scratch_mesh_t: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
):
    """`integrate_end` of one step and `integrate_begin` of the next in one pass, inside a
    block of steps: the same arithmetic in the same order (bitwise the same state), with the
    velocities, forces and masses read once instead of twice."""
    i = wp.tid()
    im = p.inv_mass[i]
    if im == 0.0:
        return
    h = float(p.dt[0])
    g = p.gravity[0]
    inv_i = p.inv_inertia[i]
    fe = f_ext[i]
    fi, ti = total_force(i, f, torque, near_flag, scratch_mesh_f, scratch_mesh_t)
    vi, wi = half_kick(v[i], w[i], fi, ti, fe, im, inv_i, g, p.damping, h)
    vi, wi = half_kick(vi, wi, fi, ti, fe, im, inv_i, g, p.damping, h)
    v[i] = vi
    w[i] = wi
    drift(i, vi, wi, h, p, x, flags)


# ----------------------------------------------------------------------------------------
# Rebuild: cell sort, particle permutation, neighbour list, history remap, mesh candidates
# ----------------------------------------------------------------------------------------


@wp.func
def cell_coord(grid: CellGrid, x: wp.vec3d):
    q = (x - grid.lo) * grid.inv_cell
    ix = wp.clamp(int(wp.floor(q[0])), 0, grid.dims[0] - 1)
    iy = wp.clamp(int(wp.floor(q[1])), 0, grid.dims[1] - 1)
    iz = wp.clamp(int(wp.floor(q[2])), 0, grid.dims[2] - 1)
    return wp.vec3i(ix, iy, iz)


@wp.func
def cell_key(grid: CellGrid, c: wp.vec3i, reverse: int):
    key = c[0] + grid.dims[0] * (c[1] + grid.dims[1] * c[2])
    if reverse != 0:
        key = grid.dims[0] * grid.dims[1] * grid.dims[2] - 1 - key
    return key


@wp.kernel
def compute_cell_keys(
    grid: CellGrid,
    x: wp.array(dtype=wp.vec3d),
    sort_reverse: wp.array(dtype=wp.int32),
    keys: wp.array(dtype=wp.int32),
    values: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    keys[i] = cell_key(grid, cell_coord(grid, x[i]), sort_reverse[0])
    values[i] = i


@wp.kernel
def cell_ranges(keys: wp.array(dtype=wp.int32), n: int, cell_start: wp.array(dtype=wp.int32), cell_end: wp.array(dtype=wp.int32)):
    """Start/end of each occupied cell in the sorted key array (empty cells stay 0, 0)."""
    k = wp.tid()
    key = keys[k]
    if k == 0:
        cell_start[key] = k
    elif keys[k - 1] != key:
        cell_start[key] = k
    if k == n - 1:
        cell_end[key] = k + 1
    elif keys[k + 1] != key:
        cell_end[key] = k + 1


@wp.kernel
def stash_pair_history(
    perm: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_spring: wp.array2d(dtype=wp.vec3),
    stash_count: wp.array(dtype=wp.int32),
    stash_partner: wp.array2d(dtype=wp.int32),
    stash_spring: wp.array2d(dtype=wp.vec3),
):
    """Before re-sorting: copy each particle's non-zero springs with partners of higher
    persistent id (the pair's own orientation, the one `remap_pair_history` reads), keyed by
    the partner's id, into the new storage slot k (old slot perm[k])."""
    k = wp.tid()
    p = perm[k]
    pid_p = particle_id[p]
    count = int(0)
    for s in range(nbr_count[p]):
        spring = pair_spring[s, p]
        pid_q = particle_id[nbr_index[s, p]]
        if wp.length_sq(spring) > 0.0 and pid_q > pid_p:
            stash_partner[count, k] = pid_q
            stash_spring[count, k] = spring
            count += 1
    stash_count[k] = count


@wp.kernel
def gather_1d(src: wp.array(dtype=Any), perm: wp.array(dtype=wp.int32), dst: wp.array(dtype=Any)):
    k = wp.tid()
    dst[k] = src[perm[k]]


@wp.kernel
def gather_cols(src: wp.array2d(dtype=Any), perm: wp.array(dtype=wp.int32), dst: wp.array2d(dtype=Any)):
    s, k = wp.tid()
    dst[s, k] = src[s, perm[k]]


# Explicit overloads, declared here so the module is complete at import and compiles once.
for _t in (wp.vec3d, wp.vec3, wp.float32, wp.int32):
    wp.overload(gather_1d, {"src": wp.array(dtype=_t), "perm": wp.array(dtype=wp.int32), "dst": wp.array(dtype=_t)})
for _t in (wp.vec3, wp.int32):
    wp.overload(gather_cols, {"src": wp.array2d(dtype=_t), "perm": wp.array(dtype=wp.int32), "dst": wp.array2d(dtype=_t)})


@wp.kernel
def build_neighbors(
    grid: CellGrid,
    x: wp.array(dtype=wp.vec3d),
    radius: wp.array(dtype=float),
    skin: wp.float64,
    sort_reverse: wp.array(dtype=wp.int32),
    cell_start: wp.array(dtype=wp.int32),
    cell_end: wp.array(dtype=wp.int32),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    flags: wp.array(dtype=wp.int32),
):
    """Full (both-way) Verlet list: all j != i with |x_i - x_j| < r_i + r_j + skin."""
    i = wp.tid()
    xi = x[i]
    ri = wp.float64(radius[i])
    c = cell_coord(grid, xi)
    capacity = nbr_index.shape[0]
    rev = sort_reverse[0]
    count = int(0)
    for q in range(27):
        # with the reversed sort order, visit cells and cell members backwards too, so that
        # alternate_sort also changes every particle's neighbour-slot order
        qq = q
        if rev != 0:
            qq = 26 - q
        cc = wp.vec3i(c[0] + qq % 3 - 1, c[1] + (qq / 3) % 3 - 1, c[2] + qq / 9 - 1)
        if cc[0] >= 0 and cc[0] < grid.dims[0] and cc[1] >= 0 and cc[1] < grid.dims[1] and cc[2] >= 0 and cc[2] < grid.dims[2]:
            key = cell_key(grid, cc, rev)
            start = cell_start[key]
            end = cell_end[key]
            for jj in range(start, end):
                j = jj
                if rev != 0:
                    j = end - 1 - (jj - start)
                if j != i:
                    d = xi - x[j]
                    cut = ri + wp.float64(radius[j]) + skin
                    if wp.dot(d, d) < cut * cut:
                        if count < capacity:
                            nbr_index[count, i] = j
                        count += 1
    if count > capacity:
        flags[ERR_NEIGHBOR_OVERFLOW] = 1
        count = capacity
    nbr_count[i] = count


@wp.kernel
def remap_pair_history(
    particle_id: wp.array(dtype=wp.int32),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    stash_count: wp.array(dtype=wp.int32),
    stash_partner: wp.array2d(dtype=wp.int32),
    stash_spring: wp.array2d(dtype=wp.vec3),
    pair_spring: wp.array2d(dtype=wp.vec3),
):
    """After the new list is built: put each stashed spring into the slot of its partner,
    from the stash of the pair's lower-id particle (the two sides' springs are equal when
    both partners evaluate the pair; with pair_once only that side's is kept up to date)."""
    i = wp.tid()
    pid_i = particle_id[i]
    for s in range(nbr_count[i]):
        j = nbr_index[s, i]
        pid_j = particle_id[j]
        lo = i
        key = pid_j
        if pid_j < pid_i:
            lo = j
            key = pid_i
        spring = wp.vec3(0.0)
        for q in range(stash_count[lo]):
            if stash_partner[q, lo] == key:
                spring = stash_spring[q, lo]
        pair_spring[s, i] = spring


@wp.kernel
def build_pair_mirror(
    particle_id: wp.array(dtype=wp.int32),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_side: wp.array(dtype=wp.uint64),
    pair_mirror: wp.array2d(dtype=wp.int32),
):
    """For pair_once, after a rebuild: bit s of pair_side[i] is set when the neighbour in
    slot s has the lower persistent id (it evaluates the pair); for the other slots, the ones
    i evaluates, pair_mirror[s, i] is the slot of i in that neighbour's list, where i leaves
    the pair's record (-1 if missing: only after a list overflow, which stops the run)."""
    i = wp.tid()
    pid_i = particle_id[i]
    side = wp.uint64(0)
    for s in range(nbr_count[i]):
        j = nbr_index[s, i]
        if particle_id[j] < pid_i:
            side = side | (wp.uint64(1) << wp.uint64(s))
        else:
            m = int(-1)
            for q in range(nbr_count[j]):
                if nbr_index[q, j] == i:
                    m = q
            pair_mirror[s, i] = m
    pair_side[i] = side


@wp.kernel
def mesh_bounds(
    mesh_vertex_start: wp.array(dtype=wp.int32),
    vertex_world: wp.array(dtype=wp.vec3d),
    mesh_lo: wp.array(dtype=wp.vec3d),
    mesh_hi: wp.array(dtype=wp.vec3d),
):
    m = wp.tid()
    lo = vertex_world[mesh_vertex_start[m]]
    hi = lo
    for v in range(mesh_vertex_start[m], mesh_vertex_start[m + 1]):
        p = vertex_world[v]
        lo = wp.min(lo, p)
        hi = wp.max(hi, p)
    mesh_lo[m] = lo
    mesh_hi[m] = hi


@wp.func
def in_box(p: wp.vec3d, lo: wp.vec3d, hi: wp.vec3d):
    return p[0] >= lo[0] and p[0] <= hi[0] and p[1] >= lo[1] and p[1] <= hi[1] and p[2] >= lo[2] and p[2] <= hi[2]


@wp.func
def point_triangle_distance_sq(p: wp.vec3d, tri: wp.vec3i, vertex_world: wp.array(dtype=wp.vec3d)):
    cp, region = closest_point_triangle(p, vertex_world[tri[0]], vertex_world[tri[1]], vertex_world[tri[2]])
    d = p - cp
    return wp.dot(d, d)


@wp.kernel
def build_mesh_candidates(
    x: wp.array(dtype=wp.vec3d),
    radius: wp.array(dtype=float),
    skin: wp.float64,
    mesh_tri_start: wp.array(dtype=wp.int32),
    mesh_lo: wp.array(dtype=wp.vec3d),
    mesh_hi: wp.array(dtype=wp.vec3d),
    tri_indices: wp.array(dtype=wp.vec3i),
    vertex_world: wp.array(dtype=wp.vec3d),
    near_count: wp.array(dtype=wp.int32),
    near_particle: wp.array(dtype=wp.int32),
    near_ntris: wp.array(dtype=wp.int32),
    near_tris: wp.array2d(dtype=wp.int32),
    flags: wp.array(dtype=wp.int32),
):
    """Particles within r + skin of some triangle get a slot in the near-mesh list with the
    triangles they may touch before the next rebuild (only beads near a mesh pay for it)."""
    i = wp.tid()
    xi = x[i]
    reach = wp.float64(radius[i]) + skin
    reach_sq = reach * reach
    pad = wp.vec3d(reach, reach, reach)
    count = int(0)
    for m in range(mesh_lo.shape[0]):
        if in_box(xi, mesh_lo[m] - pad, mesh_hi[m] + pad):
            for t in range(mesh_tri_start[m], mesh_tri_start[m + 1]):
                if point_triangle_distance_sq(xi, tri_indices[t], vertex_world) < reach_sq:
                    count += 1
    if count == 0:
        return
    slot = wp.atomic_add(near_count, 0, 1)
    if slot >= near_particle.shape[0]:
        flags[ERR_NEAR_MESH_OVERFLOW] = 1
        return
    capacity = near_tris.shape[0]
    if count > capacity:
        flags[ERR_MESH_CANDIDATE_OVERFLOW] = 1
    near_particle[slot] = i
    written = int(0)
    for m in range(mesh_lo.shape[0]):
        if in_box(xi, mesh_lo[m] - pad, mesh_hi[m] + pad):
            for t in range(mesh_tri_start[m], mesh_tri_start[m + 1]):
                if point_triangle_distance_sq(xi, tri_indices[t], vertex_world) < reach_sq:
                    if written < capacity:
                        near_tris[written, slot] = t
                    written += 1
    near_ntris[slot] = wp.min(written, capacity)


@wp.kernel
def finish_rebuild(
    x: wp.array(dtype=wp.vec3d),
    x_at_build: wp.array(dtype=wp.vec3d),
):
    i = wp.tid()
    x_at_build[i] = x[i]


@wp.kernel
def finish_rebuild_flags(
    flags: wp.array(dtype=wp.int32),
    rebuild_count: wp.array(dtype=wp.int32),
    alternate_sort: int,
    sort_reverse: wp.array(dtype=wp.int32),
):
    flags[FLAG_REBUILD] = 0
    rebuild_count[0] = rebuild_count[0] + 1
    if alternate_sort != 0:
        sort_reverse[0] = 1 - sort_reverse[0]


# ----------------------------------------------------------------------------------------
# Forces
# ----------------------------------------------------------------------------------------


@wp.func
def wall_gap(kind: int, point: wp.vec3d, axis: wp.vec3d, wall_radius: wp.float64, xi: wp.vec3d):
    """Distance [m] from the particle centre to an analytic wall and the unit normal from the
    wall towards the centre."""
    if kind == WALL_PLANE:
        return wp.dot(xi - point, axis), wp.vec3(axis)
    rel = xi - point
    radial = rel - axis * wp.dot(rel, axis)
    rho = wp.length(radial)
    if rho == wp.float64(0.0):
        return wall_radius, wp.vec3(0.0)
    u = wp.vec3(radial / rho)
    if kind == WALL_CYLINDER_INSIDE:
        return wall_radius - rho, -u
    return rho - wall_radius, u


@wp.func
def wall_contact(
    delta: float,
    n: wp.vec3,
    vi: wp.vec3,
    wi: wp.vec3,
    wall_v: wp.vec3,
    ri: float,
    mi: float,
    y_eff: float,
    g_eff: float,
    beta: float,
    mu: float,
    spring: wp.vec3,
    h: float,
):
    """Force [N] and torque [N m] on a particle from a wall (R* = r, m* = m), with the new spring.

    The lever arm is r - delta, the distance from the centre to the wall surface, so that the
    torque on the wall about any point balances the particle's force and torque exactly."""
    c = ri - delta
    vr = vi - wall_v
    vn = wp.dot(vr, n)
    vt = vr - n * vn
    vtr = vt + wp.cross(n, wi * c)
    fn = hertz_normal_force(delta, vn, y_eff, ri, mi, beta)
    kt, gamma_t = hertz_tangential_coefficients(delta, g_eff, ri, mi, beta)
    s = tangential_spring_update(spring, vtr, n, h)
    ft, s = coulomb_cap(s, vtr, fn, kt, gamma_t, mu)
    force = n * fn + ft
    tq = -c * wp.cross(n, ft)
    return force, tq, s


@wp.func
def pair_touches(xi: wp.vec3d, ri: float, j: int, x: wp.array(dtype=wp.vec3d), radius: wp.array(dtype=float)):
    """Whether particle j overlaps a particle of radius ri [m] at xi [m] (in float64)."""
    dq = xi - x[j]
    rs = wp.float64(ri) + wp.float64(radius[j])
    return wp.dot(dq, dq) < rs * rs


@wp.func
def pop_lowest_bit(mask: wp.uint64):
    """The index of the lowest set bit of mask, and mask without it."""
    return wp.bit_count(mask ^ (mask - wp.uint64(1))) - 1, mask & (mask - wp.uint64(1))


@wp.func
def pop_lowest_bit(mask: wp.uint32):
    """The index of the lowest set bit of mask, and mask without it."""
    return wp.bit_count(mask ^ (mask - wp.uint32(1))) - 1, mask & (mask - wp.uint32(1))


@wp.func
def own_slots(side: wp.uint64, count: int):
    """pair_once: the bits of the first `count` slots whose pair this particle evaluates (the
    partner has the higher id: the bits pair_side leaves clear)."""
    mine = ~side
    if count < 64:
        mine = mine & ((wp.uint64(1) << wp.uint64(count)) - wp.uint64(1))
    return mine


# pair_once: the record a pair's lower-id particle leaves for its partner: the force on
# itself [N] (0-2), n x ft [N] (3-5), the overlap [m] (6); 32 bytes, one sector to gather
vec8f = wp.types.vector(length=8, dtype=wp.float32)


@wp.func
def pair_contact(
    i: int,
    s: int,
    pid_i: int,
    radius: wp.array(dtype=float),
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    pairs: PairMaterial,
    max_overlap_fraction: float,
    h: float,
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_spring: wp.array2d(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
    once: int,
    pair_mirror: wp.array2d(dtype=wp.int32),
    pair_recv: wp.array(dtype=wp.uint64),
    pair_out: wp.array2d(dtype=vec8f),
    fsum: wp.vec3,
    tsum: wp.vec3,
):
    """fsum, tsum plus the force [N] and torque [N m] on particle i from the touching partner
    in its slot s (added term by term, in a fixed order), and the slot's new spring. The pair is evaluated in a canonical orientation (a = lower
    persistent id), so both partners compute bitwise the same force and spring; the partners'
    data is read here rather than passed in (fewer live registers; the reads hit the cache).
    once != 0 (pair_once; then i is a): the force on a is added as one vector and stored with
    n x ft and the overlap in b's own slot of a (pair_out[pair_mirror[s, i], b]), whose bit it
    sets in pair_recv[b] (an atomic OR: the same bits in any order), for b to subtract
    (`add_mirrored_pair_forces`)."""
    j = nbr_index[s, i]
    a = i
    b = j
    if particle_id[j] < pid_i:
        a = j
        b = i
    d = x[a] - x[b]
    ra = radius[a]
    rb = radius[b]
    rsum = wp.float64(ra) + wp.float64(rb)
    dist = wp.sqrt(wp.dot(d, d))
    delta = float(rsum - dist)
    n = wp.vec3(d / dist)
    if delta > max_overlap_fraction * (ra + rb):
        flags[ERR_OVERLAP] = 1
    k = material[a] * pairs.n_materials + material[b]
    r_eff = ra * rb / (ra + rb)
    m_eff = 1.0 / (inv_mass[a] + inv_mass[b])
    vr = v[a] - v[b]
    vn = wp.dot(vr, n)
    vt = vr - n * vn
    ca = ra - 0.5 * delta
    cb = rb - 0.5 * delta
    vtr = vt + wp.cross(n, w[a] * ca + w[b] * cb)
    beta = pairs.beta[k]
    fn = hertz_normal_force(delta, vn, pairs.y_eff[k], r_eff, m_eff, beta)
    kt, gamma_t = hertz_tangential_coefficients(delta, pairs.g_eff[k], r_eff, m_eff, beta)
    spring = tangential_spring_update(pair_spring[s, i], vtr, n, h)
    ft, spring = coulomb_cap(spring, vtr, fn, kt, gamma_t, pairs.mu[k])
    pair_spring[s, i] = spring
    nxft = wp.cross(n, ft)
    if once != 0:
        force = n * fn + ft
        mb = pair_mirror[s, i]
        if mb >= 0:
            pair_out[mb, b] = vec8f(force[0], force[1], force[2], nxft[0], nxft[1], nxft[2], delta, 0.0)
            wp.atomic_or(pair_recv, b, wp.uint64(1) << wp.uint64(mb))
        if rec.enabled != 0:
            record_contact(rec, CONTACT_PARTICLE, pid_i, particle_id[b], force, d, flags)
        return fsum + force, tsum - ca * nxft
    # one force vector added once: fsum + force, not (fsum + n fn) + ft, so that the force of one
    # slot stored alone (pair_slot_forces) and summed later gives bitwise the same fsum
    force = n * fn + ft
    if a == i:
        if rec.enabled != 0:
            record_contact(rec, CONTACT_PARTICLE, pid_i, particle_id[b], force, d, flags)
        return fsum + force, tsum - ca * nxft
    return fsum - force, tsum - cb * nxft


# 48 registers (sm_90, bench/registers.py): 5 blocks of 256 a multiprocessor (40 warps), with
# an 8 B spill; uncapped 54 registers, no spill, 4 blocks. Not yet timed on a GPU.
@wp.kernel(cuda_max_registers=48)
def pair_slot_forces(
    # model
    radius: wp.array(dtype=float),
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    pairs: PairMaterial,
    max_overlap_fraction: float,
    dt: wp.array(dtype=wp.float64),
    # state in
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_mirror: wp.array2d(dtype=wp.int32),
    # state in/out
    pair_spring: wp.array2d(dtype=wp.vec3),
    # out
    pair_recv: wp.array(dtype=wp.uint64),
    pair_out: wp.array2d(dtype=vec8f),
    slot_force: wp.array2d(dtype=wp.vec3),
    slot_torque: wp.array2d(dtype=wp.vec3),
    slot_touch: wp.array2d(dtype=wp.int8),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
):
    """SimulationConfig.pair_slots: one thread per neighbour slot (launch dim (max_neighbors,
    particles); slot-major, so a warp holds one slot of 32 consecutive particles). The slot's
    overlap test, then, where it touches, `pair_contact` alone: its force [N] and torque [N m]
    on particle i go to slot_force / slot_torque[s, i] and slot_touch[s, i] = 1 (else 0, and
    the spring is cleared); `particle_forces_slots` sums them in slot order. One contact per
    thread instead of a serial walk over ~9 slots: more independent gathers in flight.
    (pair_mirror, pair_recv, pair_out: pair_contact's pair_once arguments, unused; rec is
    disabled: record_step uses particle_forces.)"""
    s, i = wp.tid()
    if s >= nbr_count[i]:
        return
    ri = radius[i]
    if pair_touches(x[i], ri, nbr_index[s, i], x, radius):
        # from zero: 0 + force is force, and 0 - t is -t, so the later sum is particle_forces' (bitwise
        # on the CPU; on CUDA nvcc may fuse particle_forces' torque multiply-subtract, not this one)
        fs, ts = pair_contact(i, s, particle_id[i], radius, inv_mass, material, particle_id, pairs, max_overlap_fraction, float(dt[0]),
                              x, v, w, nbr_index, pair_spring, flags, rec, 0, pair_mirror, pair_recv, pair_out, wp.vec3(0.0), wp.vec3(0.0))
        slot_force[s, i] = fs
        slot_torque[s, i] = ts
        slot_touch[s, i] = wp.int8(1)
    else:
        pair_spring[s, i] = wp.vec3(0.0)
        slot_touch[s, i] = wp.int8(0)


@wp.func
def add_wall_forces(
    i: int,
    pid_i: int,
    xi: wp.vec3d,
    ri: float,
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    pairs: PairMaterial,
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    wall_material: wp.array(dtype=wp.int32),
    max_overlap_fraction: float,
    h: float,
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    wall_spring: wp.array2d(dtype=wp.vec3),
    wall_contact_force: wp.array2d(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
    fsum: wp.vec3,
    tsum: wp.vec3,
):
    """fsum, tsum plus the force [N] and torque [N m] of every analytic wall particle i
    touches; updates its wall springs and leaves each wall's force in wall_contact_force[wl, i]
    (zero where it does not touch: `sum_wall_forces` reads it)."""
    nm = pairs.n_materials
    vi = v[i]
    wi = w[i]
    im = inv_mass[i]
    mi = float(0.0)
    if im > 0.0:
        mi = 1.0 / im
    for wl in range(wall_kind.shape[0]):
        gap, n = wall_gap(wall_kind[wl], wall_point[wl], wall_axis[wl], wall_radius[wl], xi)
        delta = float(wp.float64(ri) - gap)  # in float64: the gap is ~r, the overlap ~1e-5 r
        if delta > 0.0 and im > 0.0:
            if delta > max_overlap_fraction * 2.0 * ri:
                flags[ERR_WALL_OVERLAP] = 1
            k = material[i] * nm + wall_material[wl]
            force, tq, spring = wall_contact(
                delta, n, vi, wi, wp.vec3(0.0), ri, mi, pairs.y_eff[k], pairs.g_eff[k], pairs.beta[k], pairs.mu[k], wall_spring[wl, i], h
            )
            wall_spring[wl, i] = spring
            wall_contact_force[wl, i] = force
            fsum = fsum + force
            tsum = tsum + tq
            if rec.enabled != 0:
                record_contact(rec, CONTACT_WALL, pid_i, wl, force, wp.vec3d(n) * gap, flags)
        else:
            wall_spring[wl, i] = wp.vec3(0.0)
            wall_contact_force[wl, i] = wp.vec3(0.0)
    return fsum, tsum


# 80 registers: 3 blocks of 256 threads per multiprocessor, the occupancy of the one-pass
# kernel of 2026-12-12 (78); uncapped this one takes 90 (2 blocks). Capped, the sm_90 build
# spills 32 bytes a thread (nvrtc, warp 1.19; `python bench/registers.py`; 40 with the walls'
# atomics, until the seventh session). Timed on the H100 (350k beads): capped 217.9 us, uncapped 241.1 us: the
# occupancy is worth more than the spill (bench/RESULTS.md, seventh session).
@wp.kernel(cuda_max_registers=80)
def particle_forces(
    # model
    radius: wp.array(dtype=float),
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    pairs: PairMaterial,
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    wall_material: wp.array(dtype=wp.int32),
    max_overlap_fraction: float,
    two_pass: int,
    once: int,
    dt: wp.array(dtype=wp.float64),
    # state in
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_side: wp.array(dtype=wp.uint64),
    pair_mirror: wp.array2d(dtype=wp.int32),
    # state in/out
    pair_spring: wp.array2d(dtype=wp.vec3),
    wall_spring: wp.array2d(dtype=wp.vec3),
    # out
    pair_recv: wp.array(dtype=wp.uint64),
    pair_out: wp.array2d(dtype=vec8f),
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    wall_contact_force: wp.array2d(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
):
    """One thread per particle gathers its particle-particle and analytic-wall forces
    (`pair_contact` for each touching slot, in slot order: the sum is deterministic without
    atomics, and Newton's third law holds exactly). The force [N] of each wall on the
    particle is also left in wall_contact_force[wall, i] (zero where it does not touch):
    `sum_wall_forces` reduces it per wall when the host asks, because float64 atomics on one
    address per wall, here, cost 15.7 us of a 263 us step (H100, 350k beads).

    two_pass = 0: one walk over the slots, the contact law where a slot touches (the CPU
    default). two_pass = 1 (the CUDA default): the slots in chunks of 32, first a cheap
    overlap test per slot (clearing the springs of open pairs), then the law for the touching
    slots only, taken in slot order from a bit mask. About half the slots touch, at different
    slot numbers in neighbouring threads, so in one walk a warp runs the law with most of its
    threads idle (Nsight Compute on the H100: 14.3 of 32 active); in two, the k-th contact of
    every thread runs together. Both give bitwise the same result (and so do
    `pair_slot_forces` + `particle_forces_slots` on the CPU); two_pass is uniform over the launch, so the
    branch costs nothing.

    once = 1 (SimulationConfig.pair_once): each pair is evaluated by its lower-id particle
    only (the slots not flagged in pair_side), which adds its force and leaves it in the
    partner's slot (pair_recv, pair_out); `add_mirrored_pair_forces` then subtracts it from
    the partner: half the contact laws, no float atomics, an exact action-reaction."""
    i = wp.tid()
    h = float(dt[0])
    pid_i = particle_id[i]
    xi = x[i]
    ri = radius[i]
    fsum = wp.vec3(0.0)
    tsum = wp.vec3(0.0)
    count = nbr_count[i]
    if once != 0:
        # the slots this particle evaluates, visited by their bits: no per-slot branch for the others
        mine = own_slots(pair_side[i], count)
        touch = wp.uint64(0)
        for _m in range(wp.bit_count(mine)):
            s, mine = pop_lowest_bit(mine)
            if pair_touches(xi, ri, nbr_index[s, i], x, radius):
                touch = touch | (wp.uint64(1) << wp.uint64(s))
            else:
                pair_spring[s, i] = wp.vec3(0.0)
        for _t in range(wp.bit_count(touch)):
            s, touch = pop_lowest_bit(touch)
            fsum, tsum = pair_contact(i, s, pid_i, radius, inv_mass, material, particle_id, pairs, max_overlap_fraction, h,
                                      x, v, w, nbr_index, pair_spring, flags, rec, 1, pair_mirror, pair_recv, pair_out, fsum, tsum)
    elif two_pass == 0:
        for s in range(count):
            if pair_touches(xi, ri, nbr_index[s, i], x, radius):
                fsum, tsum = pair_contact(i, s, pid_i, radius, inv_mass, material, particle_id, pairs, max_overlap_fraction, h,
                                       x, v, w, nbr_index, pair_spring, flags, rec, 0, pair_mirror, pair_recv, pair_out, fsum, tsum)
            else:
                pair_spring[s, i] = wp.vec3(0.0)
    else:
        for base in range(0, count, 32):
            mask = wp.uint32(0)
            for q in range(wp.min(32, count - base)):
                if pair_touches(xi, ri, nbr_index[base + q, i], x, radius):
                    mask = mask | (wp.uint32(1) << wp.uint32(q))
                else:
                    pair_spring[base + q, i] = wp.vec3(0.0)
            for _t in range(wp.bit_count(mask)):
                q, mask = pop_lowest_bit(mask)
                fsum, tsum = pair_contact(i, base + q, pid_i, radius, inv_mass, material, particle_id, pairs, max_overlap_fraction, h,
                                       x, v, w, nbr_index, pair_spring, flags, rec, 0, pair_mirror, pair_recv, pair_out, fsum, tsum)

    # the walls: add_wall_forces written out, because called as a function here the sm_90
    # build spills 48 B instead of 32 (bench/registers.py); test_pair_kernel_walks_agree_bitwise
    # holds this copy and particle_forces_slots' call bitwise equal
    nm = pairs.n_materials
    vi = v[i]
    wi = w[i]
    im = inv_mass[i]
    mi = float(0.0)
    if im > 0.0:
        mi = 1.0 / im
    for wl in range(wall_kind.shape[0]):
        gap, n = wall_gap(wall_kind[wl], wall_point[wl], wall_axis[wl], wall_radius[wl], xi)
        delta = float(wp.float64(ri) - gap)  # in float64: the gap is ~r, the overlap ~1e-5 r
        if delta > 0.0 and im > 0.0:
            if delta > max_overlap_fraction * 2.0 * ri:
                flags[ERR_WALL_OVERLAP] = 1
            k = material[i] * nm + wall_material[wl]
            force, tq, spring = wall_contact(
                delta, n, vi, wi, wp.vec3(0.0), ri, mi, pairs.y_eff[k], pairs.g_eff[k], pairs.beta[k], pairs.mu[k], wall_spring[wl, i], h
            )
            wall_spring[wl, i] = spring
            wall_contact_force[wl, i] = force
            fsum = fsum + force
            tsum = tsum + tq
            if rec.enabled != 0:
                record_contact(rec, CONTACT_WALL, pid_i, wl, force, wp.vec3d(n) * gap, flags)
        else:
            wall_spring[wl, i] = wp.vec3(0.0)
            wall_contact_force[wl, i] = wp.vec3(0.0)
    f[i] = fsum
    torque[i] = tsum


# 80 registers, no spill: 3 blocks of 256 (uncapped 84: 2 blocks; at 64 it spills 56 B)
@wp.kernel(cuda_max_registers=80)
def particle_forces_slots(
    # model
    radius: wp.array(dtype=float),
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    pairs: PairMaterial,
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    wall_material: wp.array(dtype=wp.int32),
    max_overlap_fraction: float,
    dt: wp.array(dtype=wp.float64),
    # state in
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    nbr_count: wp.array(dtype=wp.int32),
    slot_force: wp.array2d(dtype=wp.vec3),
    slot_torque: wp.array2d(dtype=wp.vec3),
    slot_touch: wp.array2d(dtype=wp.int8),
    # state in/out
    wall_spring: wp.array2d(dtype=wp.vec3),
    # out
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    wall_contact_force: wp.array2d(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
):
    """SimulationConfig.pair_slots: one thread per particle sums the forces and torques
    `pair_slot_forces` left in its touching slots, in slot order, then adds the walls: the same
    f and torque as particle_forces with both-sides evaluation (bitwise on the CPU, to float32
    rounding on CUDA)."""
    i = wp.tid()
    fsum = wp.vec3(0.0)
    tsum = wp.vec3(0.0)
    for s in range(nbr_count[i]):
        if slot_touch[s, i] != wp.int8(0):
            fsum = fsum + slot_force[s, i]
            tsum = tsum + slot_torque[s, i]
    fsum, tsum = add_wall_forces(i, particle_id[i], x[i], radius[i], inv_mass, material, pairs, wall_kind, wall_point, wall_axis, wall_radius,
                                 wall_material, max_overlap_fraction, float(dt[0]), v, w, wall_spring, wall_contact_force, flags, rec, fsum, tsum)
    f[i] = fsum
    torque[i] = tsum


@wp.kernel
def sum_wall_forces(
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    x: wp.array(dtype=wp.vec3d),
    wall_contact_force: wp.array2d(dtype=wp.vec3),
    wall_force: wp.array(dtype=wp.vec3d),
    wall_torque: wp.array(dtype=wp.vec3d),
):
    """One thread per particle, on the host's demand (outside any step): adds the force [N] on
    each wall from this particle at the last evaluation of `particle_forces`, and its torque
    [N m] about the origin, into wall_force / wall_torque (zeroed by the caller). The contact
    point is recomputed from the current position, which is the evaluation's: the drift
    comes before the evaluation in a step (integrate_begin), the step's end (integrate_end)
    changes only v and w. These are the sums particle_forces made with atomics in every step
    before; on the CPU (threads in order) bitwise equal to them."""
    i = wp.tid()
    xi = x[i]
    for wl in range(wall_kind.shape[0]):
        force = wall_contact_force[wl, i]
        if force[0] != 0.0 or force[1] != 0.0 or force[2] != 0.0:  # skipping a zero adds nothing
            gap, n = wall_gap(wall_kind[wl], wall_point[wl], wall_axis[wl], wall_radius[wl], xi)
            fw = -wp.vec3d(force)
            wp.atomic_add(wall_force, wl, fw)
            wp.atomic_add(wall_torque, wl, wp.cross(xi - wp.vec3d(n) * gap, fw))


@wp.kernel
def copy_springs_to_partners(
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_side: wp.array(dtype=wp.uint64),
    pair_mirror: wp.array2d(dtype=wp.int32),
    pair_spring: wp.array2d(dtype=wp.vec3),
):
    """Leaving pair_once: the springs only the lower-id side kept up to date, copied into the
    partners' slots, so that both-sides evaluation finds equal springs on both sides."""
    i = wp.tid()
    mine = own_slots(pair_side[i], nbr_count[i])
    for _m in range(wp.bit_count(mine)):
        s, mine = pop_lowest_bit(mine)
        m = pair_mirror[s, i]
        if m >= 0:
            pair_spring[m, nbr_index[s, i]] = pair_spring[s, i]


@wp.kernel
def add_mirrored_pair_forces(
    radius: wp.array(dtype=float),
    pair_recv: wp.array(dtype=wp.uint64),
    pair_out: wp.array2d(dtype=vec8f),
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
):
    """pair_once, after particle_forces: each particle subtracts the records its lower-id
    partners left in its own slots this step (slot order: a deterministic sum), with the
    torque -(r - overlap/2) n x ft about its own centre, and clears its bits for the next step."""
    i = wp.tid()
    recv = pair_recv[i]
    if recv == wp.uint64(0):
        return
    ri = radius[i]
    fsum = f[i]
    tsum = torque[i]
    for _t in range(wp.bit_count(recv)):
        s, recv = pop_lowest_bit(recv)
        o = pair_out[s, i]
        fsum = fsum - wp.vec3(o[0], o[1], o[2])
        tsum = tsum - (ri - 0.5 * o[6]) * wp.vec3(o[3], o[4], o[5])
    f[i] = fsum
    torque[i] = tsum
    pair_recv[i] = wp.uint64(0)


@wp.func
def feature_key(
    t: int,
    region: int,
    tri_indices: wp.array(dtype=wp.vec3i),
    tri_edges: wp.array(dtype=wp.vec3i),
    tri_group: wp.array(dtype=wp.int32),
    edge_group: wp.array(dtype=wp.int32),
    vertex_group: wp.array(dtype=wp.int32),
    n_groups: int,
    n_edges: int,
):
    """History key of a contact: the flat-face group for a face, or for an edge or vertex
    inside a flat face (so a bead sliding across coplanar triangles keeps its spring);
    otherwise a unique id of the sharp edge or corner."""
    if region == 0:
        return tri_group[t]
    if region < 4:
        e = tri_edges[t][region - 1]
        g = edge_group[e]
        if g >= 0:
            return g
        return n_groups + e
    vtx = tri_indices[t][region - 4]
    g = vertex_group[vtx]
    if g >= 0:
        return g
    return n_groups + n_edges + vtx


@wp.func
def region_of(p: wp.vec3d, t: int, tri_indices: wp.array(dtype=wp.vec3i), vertex_world: wp.array(dtype=wp.vec3d)):
    tri = tri_indices[t]
    cp, region = closest_point_triangle(p, vertex_world[tri[0]], vertex_world[tri[1]], vertex_world[tri[2]])
    return region


@wp.kernel
def mesh_forces(
    # model
    radius: wp.array(dtype=float),
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    pairs: PairMaterial,
    tri_indices: wp.array(dtype=wp.vec3i),
    tri_edges: wp.array(dtype=wp.vec3i),
    tri_group: wp.array(dtype=wp.int32),
    tri_mesh: wp.array(dtype=wp.int32),
    edge_tris: wp.array(dtype=wp.vec2i),
    edge_group: wp.array(dtype=wp.int32),
    vertex_group: wp.array(dtype=wp.int32),
    vertex_tri_start: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    n_groups: int,
    mesh_material: wp.array(dtype=wp.int32),
    mesh_pivot: wp.array(dtype=wp.vec3d),
    mesh_axis: wp.array(dtype=wp.vec3d),
    mesh_omega: wp.array(dtype=wp.float64),
    mesh_velocity: wp.array(dtype=wp.vec3d),
    mesh_offset: wp.array(dtype=wp.vec3d),
    vertex_world: wp.array(dtype=wp.vec3d),
    max_overlap_fraction: float,
    dt: wp.array(dtype=wp.float64),
    # state in
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    near_count: wp.array(dtype=wp.int32),
    near_particle: wp.array(dtype=wp.int32),
    near_ntris: wp.array(dtype=wp.int32),
    near_tris: wp.array2d(dtype=wp.int32),
    # scratch (per near slot)
    scratch_key: wp.array2d(dtype=wp.int32),
    scratch_point: wp.array2d(dtype=wp.vec3d),
    scratch_tri: wp.array2d(dtype=wp.int32),
    scratch_spring: wp.array2d(dtype=wp.vec3),
    # state in/out
    mesh_contact_key: wp.array2d(dtype=wp.int32),
    mesh_contact_spring: wp.array2d(dtype=wp.vec3),
    scratch_mesh_f: wp.array(dtype=wp.vec3),
    scratch_mesh_t: wp.array(dtype=wp.vec3),
    mesh_force: wp.array(dtype=wp.vec3d),
    mesh_torque: wp.array(dtype=wp.vec3d),
    flags: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    rec: ContactRecord,
):
    """One thread per near-mesh particle: sphere-triangle contacts, one per surface feature.

    1. Each candidate triangle gives its closest point and region. An edge contact is dropped
       when the other triangle of that edge sees the centre over its face; a corner contact is
       dropped when any triangle at that corner sees it over a face or an edge (that feature
       owns the contact). Contacts with the same feature key (the same flat face, edge or
       corner) are merged, keeping the deepest, so a bead on coplanar triangles feels one.
    2. Forces use the spring stored under the same key (zero for a new contact).
    3. The particle's mesh-history row is rewritten with the contacts that remain open.
    4. The particle's mesh force [N] and torque [N m] go to its near slot k, not to f: the
       kernel may run on a second stream beside `particle_forces`; `integrate_end` (or
       `apply_mesh_forces`) adds them.
    """
    k = wp.tid()
    if k >= near_count[0]:
        return
    i = near_particle[k]
    xi = x[i]
    ri = radius[i]
    ri64 = wp.float64(ri)
    im = inv_mass[i]
    if im == 0.0:
        scratch_mesh_f[k] = wp.vec3(0.0)
        scratch_mesh_t[k] = wp.vec3(0.0)
        return
    mi = 1.0 / im
    n_edges = edge_tris.shape[0]
    capacity = scratch_key.shape[0]
    found = int(0)
    for c in range(near_ntris[k]):
        t = near_tris[c, k]
        tri = tri_indices[t]
        cp, region = closest_point_triangle(xi, vertex_world[tri[0]], vertex_world[tri[1]], vertex_world[tri[2]])
        dvec = xi - cp
        dist_sq = wp.dot(dvec, dvec)
        if dist_sq >= ri64 * ri64:
            continue
        keep = bool(True)
        if region >= 1 and region <= 3:
            e = tri_edges[t][region - 1]
            if edge_group[e] < 0:
                et = edge_tris[e]
                other = et[0]
                if other == t:
                    other = et[1]
                if other >= 0:
                    if region_of(xi, other, tri_indices, vertex_world) == 0:
                        keep = False
        elif region >= 4:
            vtx = tri[region - 4]
            if vertex_group[vtx] < 0:
                for q in range(vertex_tri_start[vtx], vertex_tri_start[vtx + 1]):
                    t2 = vertex_tris[q]
                    if t2 != t:
                        if region_of(xi, t2, tri_indices, vertex_world) < 4:
                            keep = False
        if not keep:
            continue
        key = feature_key(t, region, tri_indices, tri_edges, tri_group, edge_group, vertex_group, n_groups, n_edges)
        merged = bool(False)
        for q in range(wp.min(found, capacity)):
            if scratch_key[q, k] == key:
                merged = True
                prev = xi - scratch_point[q, k]
                if dist_sq < wp.dot(prev, prev):
                    scratch_point[q, k] = cp
                    scratch_tri[q, k] = t
        if not merged:
            if found < capacity:
                scratch_key[found, k] = key
                scratch_point[found, k] = cp
                scratch_tri[found, k] = t
            found += 1
    if found > capacity:
        flags[ERR_MESH_CONTACT_OVERFLOW] = 1
        found = capacity

    h = float(dt[0])
    vi = v[i]
    wi = w[i]
    fsum = wp.vec3(0.0)
    tsum = wp.vec3(0.0)
    for q in range(found):
        key = scratch_key[q, k]
        cp = scratch_point[q, k]
        t = scratch_tri[q, k]
        m = tri_mesh[t]
        dvec = xi - cp
        dist = wp.length(dvec)
        delta = float(ri64 - dist)
        if delta > max_overlap_fraction * 2.0 * ri:
            flags[ERR_MESH_OVERLAP] = 1
        n = wp.vec3(0.0)
        if dist > wp.float64(0.0):
            n = wp.vec3(dvec / dist)
        else:
            tri = tri_indices[t]
            n = wp.vec3(wp.normalize(wp.cross(vertex_world[tri[1]] - vertex_world[tri[0]], vertex_world[tri[2]] - vertex_world[tri[0]])))
        origin = mesh_pivot[m] + mesh_offset[m]
        wall_v = wp.vec3(mesh_velocity[m] + wp.cross(mesh_axis[m] * mesh_omega[m], cp - origin))
        spring = wp.vec3(0.0)
        for slot in range(mesh_contact_key.shape[0]):
            if mesh_contact_key[slot, i] == key:
                spring = mesh_contact_spring[slot, i]
        kk = material[i] * pairs.n_materials + mesh_material[m]
        force, tq, spring = wall_contact(
            delta, n, vi, wi, wall_v, ri, mi, pairs.y_eff[kk], pairs.g_eff[kk], pairs.beta[kk], pairs.mu[kk], spring, h
        )
        scratch_spring[q, k] = spring
        fsum = fsum + force
        tsum = tsum + tq
        fm = -wp.vec3d(force)
        wp.atomic_add(mesh_force, m, fm)
        wp.atomic_add(mesh_torque, m, wp.cross(cp - origin, fm))
        if rec.enabled != 0:
            record_contact(rec, CONTACT_MESH, particle_id[i], m, force, dvec, flags)
    for slot in range(mesh_contact_key.shape[0]):
        if slot < found:
            mesh_contact_key[slot, i] = scratch_key[slot, k]
            mesh_contact_spring[slot, i] = scratch_spring[slot, k]
        else:
            mesh_contact_key[slot, i] = -1
            mesh_contact_spring[slot, i] = wp.vec3(0.0)
    scratch_mesh_f[k] = fsum
    scratch_mesh_t[k] = tsum


@wp.kernel
def apply_mesh_forces(
    inv_mass: wp.array(dtype=float),
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    near_flag: wp.array(dtype=wp.int32),
    scratch_mesh_f: wp.array(dtype=wp.vec3),
    scratch_mesh_t: wp.array(dtype=wp.vec3),
):
    """`total_force` alone: the near slots' mesh forces added to f and torque (the set-up
    evaluation; in a step the second half kick does it)."""
    i = wp.tid()
    if inv_mass[i] != 0.0:
        total_force(i, f, torque, near_flag, scratch_mesh_f, scratch_mesh_t)


@wp.kernel
def clear_mesh_history_if_far(
    near_flag: wp.array(dtype=wp.int32),
    mesh_contact_key: wp.array2d(dtype=wp.int32),
    mesh_contact_spring: wp.array2d(dtype=wp.vec3),
):
    """Rows of particles that left the near-mesh list hold no open contact; make it explicit."""
    slot, i = wp.tid()
    if near_flag[i] == 0:
        mesh_contact_key[slot, i] = -1
        mesh_contact_spring[slot, i] = wp.vec3(0.0)


@wp.kernel
def mark_near(near_count: wp.array(dtype=wp.int32), near_particle: wp.array(dtype=wp.int32), near_flag: wp.array(dtype=wp.int32)):
    k = wp.tid()
    if k < near_count[0]:
        near_flag[near_particle[k]] = k + 1  # the near slot + 1; 0: not near a mesh


@wp.kernel
def diagnostics(
    radius: wp.array(dtype=float),
    inv_mass: wp.array(dtype=float),
    particle_id: wp.array(dtype=wp.int32),
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=wp.vec3),
    w: wp.array(dtype=wp.vec3),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    mesh_contact_key: wp.array2d(dtype=wp.int32),
    kinetic_energy: wp.array(dtype=wp.float64),
    angular_momentum: wp.array(dtype=wp.vec3d),
    contacts: wp.array(dtype=wp.int32),
):
    """Kinetic energy [J] (translation + rotation, free particles), angular momentum about
    the origin [kg m^2/s] and contact counts
    (particle pairs, wall, mesh), reduced on the device for the time series."""
    i = wp.tid()
    im = inv_mass[i]
    if im > 0.0:
        m = wp.float64(1.0 / im)
        r = wp.float64(radius[i])
        vi = wp.vec3d(v[i])
        wi = wp.vec3d(w[i])
        e = wp.float64(0.5) * m * (wp.dot(vi, vi) + wp.float64(0.4) * r * r * wp.dot(wi, wi))
        wp.atomic_add(kinetic_energy, 0, e)
        wp.atomic_add(angular_momentum, 0, m * wp.cross(x[i], vi) + wp.float64(0.4) * m * r * r * wi)
    xi = x[i]
    pid = particle_id[i]
    n_pp = int(0)
    for s in range(nbr_count[i]):
        j = nbr_index[s, i]
        if particle_id[j] > pid:
            d = xi - x[j]
            rs = wp.float64(radius[i]) + wp.float64(radius[j])
            if wp.dot(d, d) < rs * rs:
                n_pp += 1
    n_w = int(0)
    for wl in range(wall_kind.shape[0]):
        gap, n = wall_gap(wall_kind[wl], wall_point[wl], wall_axis[wl], wall_radius[wl], xi)
        if gap < wp.float64(radius[i]):
            n_w += 1
    n_m = int(0)
    for s in range(mesh_contact_key.shape[0]):
        if mesh_contact_key[s, i] >= 0:
            n_m += 1
    if n_pp > 0:
        wp.atomic_add(contacts, 0, n_pp)
    if n_w > 0:
        wp.atomic_add(contacts, 1, n_w)
    if n_m > 0:
        wp.atomic_add(contacts, 2, n_m)
