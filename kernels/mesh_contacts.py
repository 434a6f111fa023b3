"""Particle-mesh contacts of a step: the sphere-triangle contacts of each near-mesh particle's
candidates (`mesh_candidates`), one per surface feature (flat face, sharp edge or corner),
with their tangential history keyed by feature."""

import warp as wp

from .geometry import closest_point_on
from .integrate import total_force
from .types import ContactKind, ContactRecord, Flag, PairMaterial, Region, radius_t, record, record_contact, vec_v
from .walls import wall_contact, wall_lever

wp.set_module_options({"enable_backward": False})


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
    if region == Region.FACE:
        return tri_group[t]
    if region < Region.VERTEX0:
        e = tri_edges[t][region - Region.EDGE0]
        g = edge_group[e]
        if g >= 0:
            return g
        return n_groups + e
    vtx = tri_indices[t][region - Region.VERTEX0]
    g = vertex_group[vtx]
    if g >= 0:
        return g
    return n_groups + n_edges + vtx


@wp.func
def region_of(p: wp.vec3d, t: int, tri_indices: wp.array(dtype=wp.vec3i), vertex_world: wp.array(dtype=wp.vec3d)):
    cp, region = closest_point_on(p, tri_indices[t], vertex_world)
    return region


MESH_LANES = wp.constant(8)  # threads per near-mesh particle in mesh_touching


@wp.func
def owns_contact(
    xi: wp.vec3d,
    t: int,
    region: int,
    tri_indices: wp.array(dtype=wp.vec3i),
    tri_edges: wp.array(dtype=wp.vec3i),
    edge_tris: wp.array(dtype=wp.vec2i),
    edge_group: wp.array(dtype=wp.int32),
    vertex_group: wp.array(dtype=wp.int32),
    vertex_tri_start: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    vertex_world: wp.array(dtype=wp.vec3d),
):
    """Whether triangle t owns a contact of the centre xi closest to its `region`: an edge
    contact is left to the other triangle of that edge when it sees the centre over its face; a
    corner contact to any triangle at that corner that sees it over a face or an edge."""
    if region >= Region.EDGE0 and region <= Region.EDGE2:
        e = tri_edges[t][region - Region.EDGE0]
        if edge_group[e] < 0:
            et = edge_tris[e]
            other = et[0]
            if other == t:
                other = et[1]
            if other >= 0:
                if region_of(xi, other, tri_indices, vertex_world) == Region.FACE:
                    return False
    elif region >= Region.VERTEX0:
        vtx = tri_indices[t][region - Region.VERTEX0]
        if vertex_group[vtx] < 0:
            for q in range(vertex_tri_start[vtx], vertex_tri_start[vtx + 1]):
                t2 = vertex_tris[q]
                if t2 != t:
                    if region_of(xi, t2, tri_indices, vertex_world) < Region.VERTEX0:
                        return False
    return True


@wp.func
def touches_and_owns(
    xi: wp.vec3d,
    ri64: wp.float64,
    t: int,
    tri_indices: wp.array(dtype=wp.vec3i),
    tri_edges: wp.array(dtype=wp.vec3i),
    edge_tris: wp.array(dtype=wp.vec2i),
    edge_group: wp.array(dtype=wp.int32),
    vertex_group: wp.array(dtype=wp.int32),
    vertex_tri_start: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    vertex_world: wp.array(dtype=wp.vec3d),
):
    """True when the sphere (xi, ri64) touches triangle t at a feature that t owns."""
    cp, region = closest_point_on(xi, tri_indices[t], vertex_world)
    dvec = xi - cp
    if wp.dot(dvec, dvec) >= ri64 * ri64:
        return False
    return owns_contact(
        xi, t, region, tri_indices, tri_edges, edge_tris, edge_group, vertex_group, vertex_tri_start, vertex_tris, vertex_world
    )


@wp.kernel
def mesh_touching(
    # model
    tri_indices: wp.array(dtype=wp.vec3i),
    tri_edges: wp.array(dtype=wp.vec3i),
    edge_tris: wp.array(dtype=wp.vec2i),
    edge_group: wp.array(dtype=wp.int32),
    vertex_group: wp.array(dtype=wp.int32),
    vertex_tri_start: wp.array(dtype=wp.int32),
    vertex_tris: wp.array(dtype=wp.int32),
    # state in
    x: wp.array(dtype=wp.vec3d),
    radius: wp.array(dtype=radius_t),
    vertex_world: wp.array(dtype=wp.vec3d),
    near_count: wp.array(dtype=wp.int32),
    near_particle: wp.array(dtype=wp.int32),
    near_ntris: wp.array(dtype=wp.int32),
    near_tris: wp.array2d(dtype=wp.int32),
    stride: int,
    # out
    touching: wp.array2d(dtype=wp.int32),
):
    """MESH_LANES threads per near-mesh particle, lane l over its candidates l, l + MESH_LANES,
    ...: bit j of touching[l, k] says that candidate l + j MESH_LANES of near slot k touches
    and owns its contact (`touches_and_owns`). The particle's candidates are tested side by
    side instead of one after the other in `mesh_forces`, whose thread then only merges and
    evaluates the contacts flagged here. Launched over stride x MESH_LANES threads, a
    grid-stride loop covers the near_count slots."""
    tid = wp.tid()
    lane = tid % MESH_LANES
    k = tid / MESH_LANES
    while k < near_count[0]:
        i = near_particle[k]
        xi = x[i]
        ri64 = wp.float64(radius[i])
        bits = int(0)
        j = int(0)
        for c in range(lane, near_ntris[k], MESH_LANES):
            t = near_tris[c, k]
            if touches_and_owns(
                xi,
                ri64,
                t,
                tri_indices,
                tri_edges,
                edge_tris,
                edge_group,
                vertex_group,
                vertex_tri_start,
                vertex_tris,
                vertex_world,
            ):
                bits = bits | (1 << j)
            j += 1
        touching[lane, k] = bits
        k += stride


def _mesh_forces(flagged: bool):
    """mesh_forces taking the candidates that `mesh_touching` flagged (flagged, CUDA) or testing
    them itself (the CPU, where the eight lanes run one after the other: bench/RESULTS.md)."""

    def mesh_forces(
        # model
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
        # control
        pairs: PairMaterial,
        mesh_omega: wp.array(dtype=wp.float64),
        mesh_velocity: wp.array(dtype=wp.vec3d),
        max_overlap_fraction: float,
        dt: wp.array(dtype=wp.float64),
        # state in
        x: wp.array(dtype=wp.vec3d),
        v: wp.array(dtype=vec_v),
        w: wp.array(dtype=vec_v),
        radius: wp.array(dtype=radius_t),
        inv_mass: wp.array(dtype=float),
        material: wp.array(dtype=wp.int32),
        particle_id: wp.array(dtype=wp.int32),
        mesh_offset: wp.array(dtype=wp.vec3d),
        vertex_world: wp.array(dtype=wp.vec3d),
        near_count: wp.array(dtype=wp.int32),
        near_particle: wp.array(dtype=wp.int32),
        near_ntris: wp.array(dtype=wp.int32),
        near_tris: wp.array2d(dtype=wp.int32),
        touching: wp.array2d(dtype=wp.int32),
        # scratch (per near slot)
        scratch_key: wp.array2d(dtype=wp.int32),
        scratch_point: wp.array2d(dtype=wp.vec3d),
        scratch_tri: wp.array2d(dtype=wp.int32),
        scratch_spring: wp.array2d(dtype=wp.vec3),
        # state in/out
        mesh_contact_key: wp.array2d(dtype=wp.int32),
        mesh_contact_spring: wp.array2d(dtype=wp.vec3),
        # state out
        scratch_mesh_f: wp.array(dtype=wp.vec3),
        scratch_mesh_t: wp.array(dtype=wp.vec3),
        mesh_force: wp.array(dtype=wp.vec3d),
        mesh_torque: wp.array(dtype=wp.vec3d),
        flags: wp.array(dtype=wp.int32),
        rec: ContactRecord,
    ):
        """One thread per near-mesh particle: sphere-triangle contacts, one per surface feature.

        1. Each candidate triangle that the particle touches at a feature the triangle owns
           (`owns_contact`; on CUDA flagged beforehand by `mesh_touching`) gives its closest
           point and region. Contacts with the same feature key (the same flat face, edge or
           corner) are merged, keeping the deepest, so a bead on coplanar triangles feels one.
        2. Forces use the spring stored under the same key (zero for a new contact).
        3. The particle's mesh-history row is rewritten with the contacts that remain open.
        4. The particle's mesh force [N] and torque [N m] go to its near slot k, not to f: the
           kernel may run on a second stream beside the particle forces; `integrate_end` (or
           `apply_mesh_forces`) adds them.
        5. The reaction on the mesh goes to mesh_force and, applied at the particle's contact
           point (`walls.wall_contact`), to mesh_torque about the mesh's pivot + offset.
        """
        k = wp.tid()
        if k >= near_count[0]:
            return
        i = near_particle[k]
        xi = x[i]
        ri64 = wp.float64(radius[i])
        ri = float(ri64)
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
            if wp.static(flagged):
                if (touching[c % MESH_LANES, k] >> (c / MESH_LANES)) & 1 == 0:
                    continue
            t = near_tris[c, k]
            cp, region = closest_point_on(xi, tri_indices[t], vertex_world)
            dvec = xi - cp
            dist_sq = wp.dot(dvec, dvec)
            if wp.static(not flagged):
                if dist_sq >= ri64 * ri64:
                    continue
                if not owns_contact(
                    xi,
                    t,
                    region,
                    tri_indices,
                    tri_edges,
                    edge_tris,
                    edge_group,
                    vertex_group,
                    vertex_tri_start,
                    vertex_tris,
                    vertex_world,
                ):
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
            flags[Flag.MESH_CONTACT_OVERFLOW] = 1
            found = capacity

        h = float(dt[0])
        vi = wp.vec3d(v[i])
        wi = wp.vec3(w[i])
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
                flags[Flag.MESH_OVERLAP] = 1
            n = wp.vec3(0.0)
            if dist > wp.float64(0.0):
                n = wp.vec3(dvec / dist)
            else:
                tri = tri_indices[t]
                v0 = vertex_world[tri[0]]
                n = wp.vec3(wp.normalize(wp.cross(vertex_world[tri[1]] - v0, vertex_world[tri[2]] - v0)))
            origin = mesh_pivot[m] + mesh_offset[m]
            # the velocity relative to the mesh's at the closest point, in float64, then float32 for the law
            vr = wp.vec3(vi - mesh_velocity[m] - wp.cross(mesh_axis[m] * mesh_omega[m], cp - origin))
            spring = wp.vec3(0.0)
            for slot in range(mesh_contact_key.shape[0]):
                if mesh_contact_key[slot, i] == key:
                    spring = mesh_contact_spring[slot, i]
            kk = material[i] * pairs.n_materials + mesh_material[m]
            force, tq, spring = wall_contact(
                delta, n, vr, wi, ri, mi, pairs.y_eff[kk], pairs.g_eff[kk], pairs.beta[kk], pairs.mu[kk], spring, h
            )
            scratch_spring[q, k] = spring
            fsum = fsum + force
            tsum = tsum + tq
            fm = -wp.vec3d(force)
            # the mesh's torque from the particle's contact point, r - delta/2 from its centre
            branch = wp.vec3d(n) * wall_lever(ri64, dist)
            wp.atomic_add(mesh_force, m, fm)
            wp.atomic_add(mesh_torque, m, wp.cross(xi - branch - origin, fm))
            if rec.enabled != 0:
                record_contact(rec, ContactKind.MESH, particle_id[i], m, force, branch, flags)
        for slot in range(mesh_contact_key.shape[0]):
            if slot < found:
                mesh_contact_key[slot, i] = scratch_key[slot, k]
                mesh_contact_spring[slot, i] = scratch_spring[slot, k]
            else:
                mesh_contact_key[slot, i] = -1
                mesh_contact_spring[slot, i] = wp.vec3(0.0)
        scratch_mesh_f[k] = fsum
        scratch_mesh_t[k] = tsum

    return wp.kernel(mesh_forces, name="mesh_forces_flagged" if flagged else "mesh_forces")


mesh_forces = _mesh_forces(False)
mesh_forces_flagged = _mesh_forces(True)


@wp.kernel
def apply_mesh_forces(
    # state in
    inv_mass: wp.array(dtype=float),
    # state in/out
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


# ----------------------------------------------------------------------------------------
# launch wrappers: each returns the recorded wp.Launch (None when there is nothing to launch)
# ----------------------------------------------------------------------------------------


def candidates_flagged(is_cuda: bool) -> bool:
    """Whether a particle's candidate triangles are tested in MESH_LANES lanes first
    (`mesh_touching`, then `mesh_forces_flagged`): on CUDA; on the CPU the lanes would run one
    after the other, and `mesh_forces` tests them itself."""
    return is_cuda


def forces(model, state, control, contacts, rec: ContactRecord):
    """The launches of the mesh contacts, in order: on CUDA the candidates' tests
    (`mesh_touching`), then the forces."""
    m, st, ctl, c = model, state, control, contacts
    if not m.mesh_count:
        return None
    inputs = [
        m.tri_indices,
        m.tri_edges,
        m.tri_group,
        m.tri_mesh,
        m.edge_tris,
        m.edge_group,
        m.vertex_group,
        m.vertex_tri_start,
        m.vertex_tris,
        int(m.mesh_group_count),
        m.mesh_material,
        m.mesh_pivot,
        m.mesh_axis,
        ctl.pairs,
        ctl.mesh_omega,
        ctl.mesh_velocity,
        float(ctl.max_overlap_fraction),
        ctl.dt,
        st.particle_x,
        st.particle_v,
        st.particle_w,
        st.particle_radius,
        st.particle_inv_mass,
        st.particle_material,
        st.particle_id,
        st.mesh_offset,
        st.vertex_world,
        c.near_count,
        c.near_particle,
        c.near_ntris,
        c.near_tris,
        c.scratch_touching,
        c.scratch_key,
        c.scratch_point,
        c.scratch_tri,
        c.scratch_spring,
        c.mesh_contact_key,
        c.mesh_contact_spring,
        c.scratch_mesh_f,
        c.scratch_mesh_t,
        st.mesh_force,
        st.mesh_torque,
        st.flags,
        rec,
    ]
    if not candidates_flagged(st.device.is_cuda):
        return (record(mesh_forces, c.near_capacity, inputs, st.device),)
    stride = -(-c.near_capacity // MESH_LANES)  # a thread per lane of every near slot, at most
    touch = record(
        mesh_touching,
        stride * MESH_LANES,
        [
            m.tri_indices,
            m.tri_edges,
            m.edge_tris,
            m.edge_group,
            m.vertex_group,
            m.vertex_tri_start,
            m.vertex_tris,
            st.particle_x,
            st.particle_radius,
            st.vertex_world,
            c.near_count,
            c.near_particle,
            c.near_ntris,
            c.near_tris,
            stride,
            c.scratch_touching,
        ],
        st.device,
    )
    return touch, record(mesh_forces_flagged, c.near_capacity, inputs, st.device)


def apply_forces(model, state, contacts):
    """The near slots' mesh forces added to f and torque, outside a step."""
    st, c = state, contacts
    if not model.mesh_count:
        return None
    return record(
        apply_mesh_forces,
        st.particle_count,
        [st.particle_inv_mass, st.particle_f, st.particle_t, c.near_flag, c.scratch_mesh_f, c.scratch_mesh_t],
        st.device,
    )
