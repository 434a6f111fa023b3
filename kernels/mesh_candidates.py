"""The near-mesh candidate lists of a rebuild: the meshes' bounding boxes, for each particle
near one the triangles within r + skin (`mesh_contacts` tests them each step), the particles'
near flags, and the mesh history of the particles that left the list."""

import warp as wp

from .geometry import closest_point_on
from .types import Flag, radius_t, record

wp.set_module_options({"enable_backward": False})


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
    cp, region = closest_point_on(p, tri, vertex_world)
    d = p - cp
    return wp.dot(d, d)


@wp.kernel
def build_mesh_candidates(
    # state in
    x: wp.array(dtype=wp.vec3d),
    radius: wp.array(dtype=radius_t),
    skin: wp.float64,
    mesh_tri_start: wp.array(dtype=wp.int32),
    mesh_lo: wp.array(dtype=wp.vec3d),
    mesh_hi: wp.array(dtype=wp.vec3d),
    tri_indices: wp.array(dtype=wp.vec3i),
    vertex_world: wp.array(dtype=wp.vec3d),
    # out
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
        flags[Flag.NEAR_MESH_OVERFLOW] = 1
        return
    capacity = near_tris.shape[0]
    if count > capacity:
        flags[Flag.MESH_CANDIDATE_OVERFLOW] = 1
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
def clear_mesh_history_if_far(
    # state in
    near_flag: wp.array(dtype=wp.int32),
    # state out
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


# ----------------------------------------------------------------------------------------
# launch wrappers: each returns the recorded wp.Launch (None when there is nothing to launch).
# `search` is the host side of the rebuild (warpdem.engine.neighbors.NeighborSearch).
# ----------------------------------------------------------------------------------------


def bounds(model, state, search):
    if not model.mesh_count:
        return None
    return record(
        mesh_bounds, model.mesh_count, [model.mesh_vertex_start, state.vertex_world, search.mesh_lo, search.mesh_hi], state.device
    )


def candidates(model, state, contacts, search):
    st, c = state, contacts
    if not model.mesh_count:
        return None
    return record(
        build_mesh_candidates,
        st.particle_count,
        [
            st.particle_x,
            st.particle_radius,
            wp.float64(search.skin),
            model.mesh_tri_start,
            search.mesh_lo,
            search.mesh_hi,
            model.tri_indices,
            st.vertex_world,
            c.near_count,
            c.near_particle,
            c.near_ntris,
            c.near_tris,
            st.flags,
        ],
        st.device,
    )


def near_flags(model, state, contacts):
    c = contacts
    if not model.mesh_count:
        return None
    return record(mark_near, c.near_capacity, [c.near_count, c.near_particle, c.near_flag], state.device)


def clear_far(model, state, contacts):
    c = contacts
    if not model.mesh_count:
        return None
    return record(
        clear_mesh_history_if_far,
        c.mesh_contact_key.shape,
        [c.near_flag, c.mesh_contact_key, c.mesh_contact_spring],
        state.device,
    )
