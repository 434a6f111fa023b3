"""A particle pair's contact evaluated from a neighbour slot, and the slot bit masks of the
walks (`particle_contacts`): the overlap test, the law in the pair's canonical orientation
(`pair_law`), and what each walk adds of it to its particle's sums."""

import warp as wp

from .contact_law import coulomb_cap, hertz_normal_force, hertz_tangential_coefficients, tangential_spring_update
from .types import ContactKind, ContactRecord, Flag, PairMaterial, radius_t, record_contact, vec_v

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
def nth_set_bit(lo: wp.uint32, hi: wp.uint32, k: int):
    """The index (0-63) of the k-th (from 0) set bit of the 64-bit mask hi:lo."""
    c = wp.bit_count(lo)
    m = lo
    base = int(0)
    kk = k
    if kk >= c:
        m = hi
        base = 32
        kk = kk - c
    for _ in range(kk):
        m = m & (m - wp.uint32(1))
    q, m = pop_lowest_bit(m)
    return base + q


@wp.func
def own_slots(side: wp.uint64, count: int):
    """The bits of the first `count` slots whose pair this particle evaluates in the lower-id walk
    (the partner has the higher id: the bits pair_side leaves clear)."""
    mine = ~side
    if count < 64:
        mine = mine & ((wp.uint64(1) << wp.uint64(count)) - wp.uint64(1))
    return mine


# every bit of a pair_live mask (`Contacts`): all slots may hold a spring
ALL_LIVE_64 = 2**64 - 1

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
