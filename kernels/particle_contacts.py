"""Particle-particle contacts: one thread per particle gathers its pair forces, then its wall
forces (`walls`).

Each device has one walk over a particle's neighbour slots, chosen at construction:

- `particle_forces_two_pass` (CUDA): both partners evaluate each pair, in the pair's canonical
  orientation (bitwise the same force on both sides); the slots in chunks of 32, first a cheap
  overlap test per slot (clearing the springs of open pairs), then the contact law for the
  touching slots only, taken in slot order from a bit mask. About half the slots touch, at
  different slot numbers in neighbouring threads: in one walk a warp would run the law with
  most of its threads idle; in two, the k-th contact of every thread runs together.
- `particle_forces_once` (CPU): each pair evaluated once, by its lower-id particle, which
  adds the force and leaves it in the partner's slot (pair_recv, pair_out); the short
  `add_mirrored_pair_forces` then subtracts it from the partner: half the contact laws, no
  float atomics, an exact action-reaction. Only that side's spring is kept up to date.

Sums run in slot order, so they are deterministic without atomics.
"""

import warp as wp

from .contact_law import coulomb_cap, hertz_normal_force, hertz_tangential_coefficients, tangential_spring_update
from .types import ContactKind, ContactRecord, Flag, PairMaterial, radius_t, record, record_contact, vec_v
from .walls import add_wall_forces, wall_contact, wall_gap, wall_lever

wp.set_module_options({"enable_backward": False})


@wp.func
def pair_touches(xi: wp.vec3d, ri: wp.float64, j: int, x: wp.array(dtype=wp.vec3d), radius: wp.array(dtype=radius_t)):
    """Whether particle j overlaps a particle of radius ri [m] at xi [m] (in float64)."""
    dq = xi - x[j]
    rs = ri + wp.float64(radius[j])
    return wp.dot(dq, dq) < rs * rs


@wp.func
def pop_lowest_bit(mask: wp.uint64):
    """The index of the lowest set bit of mask, and mask without it."""
    return wp.bit_count(mask ^ (mask - wp.uint64(1))) - 1, mask & (mask - wp.uint64(1))


# an overload (Warp dispatches on the argument type), for the two-pass walk's 32-slot chunks
@wp.func
def pop_lowest_bit(mask: wp.uint32):  # noqa: F811
    """The index of the lowest set bit of mask, and mask without it."""
    return wp.bit_count(mask ^ (mask - wp.uint32(1))) - 1, mask & (mask - wp.uint32(1))


@wp.func
def own_slots(side: wp.uint64, count: int):
    """The bits of the first `count` slots whose pair this particle evaluates in the lower-id walk
    (the partner has the higher id: the bits pair_side leaves clear)."""
    mine = ~side
    if count < 64:
        mine = mine & ((wp.uint64(1) << wp.uint64(count)) - wp.uint64(1))
    return mine


# the lower-id walk: the record a pair's lower-id particle leaves for its partner: the force on
# itself [N] (0-2), n x ft [N] (3-5), the overlap [m] (6); 32 bytes, one sector to gather
vec8f = wp.types.vector(length=8, dtype=wp.float32)


@wp.func
def pair_law(
    i: int,
    s: int,
    pid_i: int,
    pairs: PairMaterial,
    max_overlap_fraction: float,
    h: float,
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=vec_v),
    w: wp.array(dtype=vec_v),
    radius: wp.array(dtype=radius_t),
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_spring: wp.array2d(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
):
    """The contact of particle i with the touching partner in its slot s, evaluated in the
    pair's canonical orientation (a = lower persistent id), so that both partners compute
    bitwise the same force and spring; the partners' data is read here rather than passed in
    (fewer live registers; the reads hit the cache). Stores the slot's new spring. Returns the
    force on a [N], n x ft [N], the overlap [m], the lever arms of a and b [m], b, and the
    branch vector x_a - x_b [m]."""
    j = nbr_index[s, i]
    a = i
    b = j
    if particle_id[j] < pid_i:
        a = j
        b = i
    d = x[a] - x[b]
    ra64 = wp.float64(radius[a])
    rb64 = wp.float64(radius[b])
    rsum = ra64 + rb64
    dist = wp.sqrt(wp.dot(d, d))
    delta = float(rsum - dist)
    n = wp.vec3(d / dist)
    if delta > max_overlap_fraction * float(rsum):
        flags[Flag.OVERLAP] = 1
    k = material[a] * pairs.n_materials + material[b]
    r_eff = float(ra64 * rb64 / rsum)
    m_eff = 1.0 / (inv_mass[a] + inv_mass[b])
    # the relative velocity and the law in float32 (the difference taken in the storage type)
    vr = wp.vec3(v[a] - v[b])
    vn = wp.dot(vr, n)
    vt = vr - n * vn
    ca = float(ra64) - 0.5 * delta
    cb = float(rb64) - 0.5 * delta
    vtr = vt + wp.cross(n, wp.vec3(w[a]) * ca + wp.vec3(w[b]) * cb)
    beta = pairs.beta[k]
    fn = hertz_normal_force(delta, vn, pairs.y_eff[k], r_eff, m_eff, beta)
    kt, gamma_t = hertz_tangential_coefficients(delta, pairs.g_eff[k], r_eff, m_eff, beta)
    spring = tangential_spring_update(pair_spring[s, i], vtr, n, h)
    ft, spring = coulomb_cap(spring, vtr, fn, kt, gamma_t, pairs.mu[k])
    pair_spring[s, i] = spring
    nxft = wp.cross(n, ft)
    force = n * fn + ft
    return force, nxft, delta, ca, cb, b, d


@wp.func
def add_pair_both_sides(
    i: int,
    s: int,
    pid_i: int,
    pairs: PairMaterial,
    max_overlap_fraction: float,
    h: float,
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=vec_v),
    w: wp.array(dtype=vec_v),
    radius: wp.array(dtype=radius_t),
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_spring: wp.array2d(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
    fsum: wp.vec3,
    tsum: wp.vec3,
):
    """fsum, tsum plus the force [N] and torque [N m] on particle i from its partner in slot s
    (the pair recorded by its lower-id side)."""
    force, nxft, delta, ca, cb, b, d = pair_law(
        i,
        s,
        pid_i,
        pairs,
        max_overlap_fraction,
        h,
        x,
        v,
        w,
        radius,
        inv_mass,
        material,
        particle_id,
        nbr_index,
        pair_spring,
        flags,
    )
    if b != i:
        if rec.enabled != 0:
            record_contact(rec, ContactKind.PARTICLE, pid_i, particle_id[b], force, d, flags)
        return fsum + force, tsum - ca * nxft
    return fsum - force, tsum - cb * nxft


@wp.func
def add_pair_lower_side(
    i: int,
    s: int,
    pid_i: int,
    pairs: PairMaterial,
    max_overlap_fraction: float,
    h: float,
    x: wp.array(dtype=wp.vec3d),
    v: wp.array(dtype=vec_v),
    w: wp.array(dtype=vec_v),
    radius: wp.array(dtype=radius_t),
    inv_mass: wp.array(dtype=float),
    material: wp.array(dtype=wp.int32),
    particle_id: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_mirror: wp.array2d(dtype=wp.int32),
    pair_spring: wp.array2d(dtype=wp.vec3),
    pair_recv: wp.array(dtype=wp.uint64),
    pair_out: wp.array2d(dtype=vec8f),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
    fsum: wp.vec3,
    tsum: wp.vec3,
):
    """The lower-id walk (i is the pair's lower-id particle a): fsum, tsum plus the force [N]
    and torque [N m] on i from its partner b in slot s; the force, n x ft and the overlap go to
    b's own slot of i (pair_out[pair_mirror[s, i], b]), whose bit is set in pair_recv[b] (an
    atomic OR: the same bits in any order), for b to subtract (`add_mirrored_pair_forces`)."""
    force, nxft, delta, ca, cb, b, d = pair_law(
        i,
        s,
        pid_i,
        pairs,
        max_overlap_fraction,
        h,
        x,
        v,
        w,
        radius,
        inv_mass,
        material,
        particle_id,
        nbr_index,
        pair_spring,
        flags,
    )
    mb = pair_mirror[s, i]
    if mb >= 0:
        pair_out[mb, b] = vec8f(force[0], force[1], force[2], nxft[0], nxft[1], nxft[2], delta, 0.0)
        wp.atomic_or(pair_recv, b, wp.uint64(1) << wp.uint64(mb))
    if rec.enabled != 0:
        record_contact(rec, ContactKind.PARTICLE, pid_i, particle_id[b], force, d, flags)
    return fsum + force, tsum - ca * nxft


# 80 registers a thread: 3 blocks of 256 threads per multiprocessor on sm_90 (uncapped: 2); the
# occupancy is worth more than the small spill the cap causes (bench/registers.py, bench/RESULTS.md)
@wp.kernel(cuda_max_registers=80)
def particle_forces_two_pass(
    # model
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    wall_material: wp.array(dtype=wp.int32),
    # control
    pairs: PairMaterial,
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
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    # state in/out
    pair_spring: wp.array2d(dtype=wp.vec3),
    wall_spring: wp.array2d(dtype=wp.vec3),
    # state out
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    wall_contact_force: wp.array2d(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
):
    """The CUDA walk: both partners evaluate each pair; the slots in chunks of 32, the overlap
    tests first, then the law for the touching ones. Then the analytic walls, whose force [N]
    on the particle is also left in wall_contact_force[wall, i] (zero where it does not touch)
    for `sum_wall_forces`."""
    i = wp.tid()
    h = float(dt[0])
    pid_i = particle_id[i]
    xi = x[i]
    ri = wp.float64(radius[i])
    fsum = wp.vec3(0.0)
    tsum = wp.vec3(0.0)
    count = nbr_count[i]
    for base in range(0, count, 32):
        mask = wp.uint32(0)
        for q in range(wp.min(32, count - base)):
            if pair_touches(xi, ri, nbr_index[base + q, i], x, radius):
                mask = mask | (wp.uint32(1) << wp.uint32(q))
            else:
                pair_spring[base + q, i] = wp.vec3(0.0)
        for _t in range(wp.bit_count(mask)):
            q, mask = pop_lowest_bit(mask)
            fsum, tsum = add_pair_both_sides(
                i,
                base + q,
                pid_i,
                pairs,
                max_overlap_fraction,
                h,
                x,
                v,
                w,
                radius,
                inv_mass,
                material,
                particle_id,
                nbr_index,
                pair_spring,
                flags,
                rec,
                fsum,
                tsum,
            )
    # the walls written out: as a call of add_wall_forces the sm_90 build spills more (bench/registers.py)
    nm = pairs.n_materials
    vi = wp.vec3(v[i])
    wi = wp.vec3(w[i])
    r = float(ri)
    im = inv_mass[i]
    mi = float(0.0)
    if im > 0.0:
        mi = 1.0 / im
    for wl in range(wall_kind.shape[0]):
        gap, n = wall_gap(wall_kind[wl], wall_point[wl], wall_axis[wl], wall_radius[wl], xi)
        delta = float(ri - gap)  # in float64: the gap is ~r, the overlap ~1e-5 r
        if delta > 0.0 and im > 0.0:
            if delta > max_overlap_fraction * 2.0 * r:
                flags[Flag.WALL_OVERLAP] = 1
            k = material[i] * nm + wall_material[wl]
            force, tq, spring = wall_contact(
                delta,
                n,
                vi,
                wi,
                r,
                mi,
                pairs.y_eff[k],
                pairs.g_eff[k],
                pairs.beta[k],
                pairs.mu[k],
                wall_spring[wl, i],
                h,
            )
            wall_spring[wl, i] = spring
            wall_contact_force[wl, i] = force
            fsum = fsum + force
            tsum = tsum + tq
            if rec.enabled != 0:
                record_contact(rec, ContactKind.WALL, pid_i, wl, force, wp.vec3d(n) * wall_lever(ri, gap), flags)
        else:
            wall_spring[wl, i] = wp.vec3(0.0)
            wall_contact_force[wl, i] = wp.vec3(0.0)
    f[i] = fsum
    torque[i] = tsum


@wp.kernel
def particle_forces_once(
    # model
    wall_kind: wp.array(dtype=wp.int32),
    wall_point: wp.array(dtype=wp.vec3d),
    wall_axis: wp.array(dtype=wp.vec3d),
    wall_radius: wp.array(dtype=wp.float64),
    wall_material: wp.array(dtype=wp.int32),
    # control
    pairs: PairMaterial,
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
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_side: wp.array(dtype=wp.uint64),
    pair_mirror: wp.array2d(dtype=wp.int32),
    # state in/out
    pair_spring: wp.array2d(dtype=wp.vec3),
    wall_spring: wp.array2d(dtype=wp.vec3),
    # state out
    pair_recv: wp.array(dtype=wp.uint64),
    pair_out: wp.array2d(dtype=vec8f),
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    wall_contact_force: wp.array2d(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
):
    """The CPU walk: each pair evaluated by its lower-id particle only (the slots not flagged
    in pair_side, visited by their bits: no per-slot branch for the others), then the walls;
    `add_mirrored_pair_forces` completes the partners' sums."""
    i = wp.tid()
    h = float(dt[0])
    pid_i = particle_id[i]
    xi = x[i]
    ri = wp.float64(radius[i])
    fsum = wp.vec3(0.0)
    tsum = wp.vec3(0.0)
    mine = own_slots(pair_side[i], nbr_count[i])
    touch = wp.uint64(0)
    for _m in range(wp.bit_count(mine)):
        s, mine = pop_lowest_bit(mine)
        if pair_touches(xi, ri, nbr_index[s, i], x, radius):
            touch = touch | (wp.uint64(1) << wp.uint64(s))
        else:
            pair_spring[s, i] = wp.vec3(0.0)
    for _t in range(wp.bit_count(touch)):
        s, touch = pop_lowest_bit(touch)
        fsum, tsum = add_pair_lower_side(
            i,
            s,
            pid_i,
            pairs,
            max_overlap_fraction,
            h,
            x,
            v,
            w,
            radius,
            inv_mass,
            material,
            particle_id,
            nbr_index,
            pair_mirror,
            pair_spring,
            pair_recv,
            pair_out,
            flags,
            rec,
            fsum,
            tsum,
        )
    fsum, tsum = add_wall_forces(
        i,
        pid_i,
        xi,
        ri,
        wall_kind,
        wall_point,
        wall_axis,
        wall_radius,
        wall_material,
        pairs,
        max_overlap_fraction,
        h,
        v,
        w,
        inv_mass,
        material,
        wall_spring,
        wall_contact_force,
        flags,
        rec,
        fsum,
        tsum,
    )
    f[i] = fsum
    torque[i] = tsum


@wp.kernel
def add_mirrored_pair_forces(
    # state in
    radius: wp.array(dtype=radius_t),
    pair_recv: wp.array(dtype=wp.uint64),
    pair_out: wp.array2d(dtype=vec8f),
    # state in/out
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
):
    """The lower-id walk's second kernel, after `particle_forces_once`: each particle subtracts
    the records its lower-id partners left in its own slots this step (slot order: a deterministic sum), with the
    torque -(r - overlap/2) n x ft about its own centre, and clears its bits for the next step."""
    i = wp.tid()
    recv = pair_recv[i]
    if recv == wp.uint64(0):
        return
    ri = float(radius[i])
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


# ----------------------------------------------------------------------------------------
# launch wrappers: each returns the recorded wp.Launch (None when there is nothing to launch)
# ----------------------------------------------------------------------------------------


def particle_forces(model, state, control, contacts, rec: ContactRecord, lower_side: bool):
    """The particle and wall forces of the device's walk: `particle_forces_once` (lower_side) or
    `particle_forces_two_pass`; the lower-id walk also needs `mirrored_forces` after it."""
    m, st, ctl, c = model, state, control, contacts
    head = [
        m.wall_kind,
        m.wall_point,
        m.wall_axis,
        m.wall_radius,
        m.wall_material,
        ctl.pairs,
        float(ctl.max_overlap_fraction),
        ctl.dt,
        st.particle_x,
        st.particle_v,
        st.particle_w,
        st.particle_radius,
        st.particle_inv_mass,
        st.particle_material,
        st.particle_id,
        c.nbr_count,
        c.nbr_index,
    ]
    if lower_side:
        inputs = head + [
            c.pair_side,
            c.pair_mirror,
            c.pair_spring,
            c.wall_spring,
            c.pair_recv,
            c.pair_out,
            st.particle_f,
            st.particle_t,
            c.wall_contact_force,
            st.flags,
            rec,
        ]
        return record(particle_forces_once, st.particle_count, inputs, st.device)
    inputs = head + [c.pair_spring, c.wall_spring, st.particle_f, st.particle_t, c.wall_contact_force, st.flags, rec]
    return record(particle_forces_two_pass, st.particle_count, inputs, st.device)


def mirrored_forces(state, contacts):
    st, c = state, contacts
    return record(
        add_mirrored_pair_forces,
        st.particle_count,
        [st.particle_radius, c.pair_recv, c.pair_out, st.particle_f, st.particle_t],
        st.device,
    )
