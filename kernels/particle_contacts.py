"""Particle-particle contacts: one thread per particle gathers its pair forces, then its wall
forces (`walls`); the pair itself is evaluated by the functions of `pairs`.

Each device has one walk over a particle's neighbour slots (`walk_for`, chosen at
construction); the bit masks of the first two hold 64 slots (MASK_SLOTS):

- `particle_forces_balanced` (CUDA): both partners evaluate each pair, in the pair's
  canonical orientation (bitwise the same force on both sides). Each thread first tests its
  slots' overlaps (clearing the springs of the pairs that opened since the last step: the live
  masks of `Contacts`), then the touching slots of the block's
  BALANCE_BLOCK particles are dealt out to its threads in rounds, so that every thread runs a
  contact law in every round although the particles have different numbers of contacts; each
  particle sums its own contacts' results in slot order.
- `particle_forces_once` (CPU): each pair evaluated once, by its lower-id particle, which
  adds the force and leaves it in the partner's slot (pair_recv, pair_out); the short
  `add_mirrored_pair_forces` then subtracts it from the partner: half the contact laws, no
  float atomics, an exact action-reaction. Only that side's spring is kept up to date.
- `particle_forces_two_pass` (either device, more than MASK_SLOTS slots): the balanced walk's
  arithmetic without the block: a thread tests its slots in chunks of 32, then runs the law
  for its own touching ones. On the CPU it is bitwise the balanced walk.

Sums run in slot order, so they are deterministic without atomics.
"""

import enum

import warp as wp

from .pairs import add_pair_both_sides, add_pair_lower_side, nth_set_bit, own_slots, pair_touches, pop_lowest_bit, vec8f
from .types import ContactRecord, PairMaterial, radius_t, record, vec_v
from .walls import ALL_WALLS_LIVE, add_wall_forces

wp.set_module_options({"enable_backward": False})

# the slots a bit mask of the balanced and lower-id walks holds
MASK_SLOTS = 64
# particles per block of the balanced walk: one warp, whose touching slots are dealt out to its
# threads in rounds of BALANCE_BLOCK (blocks of 64 and 128 measure slower: bench/RESULTS.md)
BALANCE_BLOCK = wp.constant(32)


class Walk(enum.Enum):
    """The walks over a particle's neighbour slots (the module's docstring)."""

    BALANCED = "balanced"
    LOWER_ID = "lower-id"
    TWO_PASS = "two-pass"


def walk_for(is_cuda: bool, max_neighbors: int) -> Walk:
    """The device's walk for `max_neighbors` slots per particle."""
    if max_neighbors > MASK_SLOTS:
        return Walk.TWO_PASS
    return Walk.BALANCED if is_cuda else Walk.LOWER_ID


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
    """The walk for more than MASK_SLOTS slots: both partners evaluate each pair; the slots in
    chunks of 32, the overlap tests first, then the law for the touching ones. Then the
    analytic walls, whose force [N] on the particle is also left in wall_contact_force[wall, i]
    (zero where it does not touch) for `sum_wall_forces`."""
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
    fsum, tsum, _live = add_wall_forces(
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
        ALL_WALLS_LIVE,
        flags,
        rec,
        fsum,
        tsum,
    )
    f[i] = fsum
    torque[i] = tsum


@wp.kernel(cuda_max_registers=80)
def particle_forces_balanced(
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
    n: int,
    # state in/out
    pair_spring: wp.array2d(dtype=wp.vec3),
    wall_spring: wp.array2d(dtype=wp.vec3),
    pair_live: wp.array(dtype=wp.uint64),
    wall_live: wp.array(dtype=wp.int32),
    # state out
    f: wp.array(dtype=wp.vec3),
    torque: wp.array(dtype=wp.vec3),
    wall_contact_force: wp.array2d(dtype=wp.vec3),
    flags: wp.array(dtype=wp.int32),
    rec: ContactRecord,
):
    """The CUDA walk (up to MASK_SLOTS slots): each thread tests its particle's slots, then the
    block's touching slots, in particle and slot order, are dealt out to its threads
    BALANCE_BLOCK at a time; each particle sums its own contacts' results in slot order. Then
    the analytic walls, as in `particle_forces_two_pass`. Launched over n rounded up to whole
    blocks: the threads past n take part in the block's tile operations only. Springs and wall
    forces are cleared only where pair_live / wall_live say they may be non-zero (writing the
    zeros of every open slot and wall costs more than the masks), and the masks become the
    slots and walls touching now."""
    i = wp.tid()
    lane = i % BALANCE_BLOCK
    first = i - lane
    valid = i < n
    h = float(dt[0])
    lo = wp.uint32(0)
    hi = wp.uint32(0)
    if valid:
        xi = x[i]
        ri = wp.float64(radius[i])
        count = nbr_count[i]
        for q in range(count):
            if pair_touches(xi, ri, nbr_index[q, i], x, radius):
                if q < 32:
                    lo = lo | (wp.uint32(1) << wp.uint32(q))
                else:
                    hi = hi | (wp.uint32(1) << wp.uint32(q - 32))
        live = pair_live[i]
        now = wp.uint64(lo) | (wp.uint64(hi) << wp.uint64(32))
        stale = live & ~now
        for _s in range(wp.bit_count(stale)):
            q, stale = pop_lowest_bit(stale)
            if q < count:
                pair_spring[q, i] = wp.vec3(0.0)
        if live != now:
            pair_live[i] = now
    t = wp.bit_count(lo) + wp.bit_count(hi)
    t_tile = wp.tile(t)
    off_tile = wp.tile_scan_exclusive(t_tile)
    lo_tile = wp.tile(lo)
    hi_tile = wp.tile(hi)
    off = wp.untile(off_tile)
    total = wp.tile_extract(off_tile, BALANCE_BLOCK - 1) + wp.tile_extract(t_tile, BALANCE_BLOCK - 1)
    fsum = wp.vec3(0.0)
    tsum = wp.vec3(0.0)
    for rnd in range((total + BALANCE_BLOCK - 1) // BALANCE_BLOCK):
        g = rnd * BALANCE_BLOCK + lane
        fc = wp.vec3(0.0)
        tc = wp.vec3(0.0)
        if g < total:
            # the bead owning item g: the last with off <= g (a bead without contacts has the
            # next one's offset, and the search takes the last of equal offsets)
            a = int(0)
            b = int(BALANCE_BLOCK - 1)
            while a < b:
                mid = (a + b + 1) // 2
                if wp.tile_extract(off_tile, mid) <= g:
                    a = mid
                else:
                    b = mid - 1
            s = nth_set_bit(wp.tile_extract(lo_tile, a), wp.tile_extract(hi_tile, a), g - wp.tile_extract(off_tile, a))
            owner = first + a
            fc, tc = add_pair_both_sides(
                owner,
                s,
                particle_id[owner],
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
                fc,
                tc,
            )
        fc_tile = wp.tile(fc, preserve_type=True)
        tc_tile = wp.tile(tc, preserve_type=True)
        for gg in range(wp.max(off, rnd * BALANCE_BLOCK), wp.min(off + t, (rnd + 1) * BALANCE_BLOCK)):
            fsum = fsum + wp.tile_extract(fc_tile, gg - rnd * BALANCE_BLOCK)
            tsum = tsum + wp.tile_extract(tc_tile, gg - rnd * BALANCE_BLOCK)
    if not valid:
        return
    xi = x[i]
    ri = wp.float64(radius[i])
    wlive = wall_live[i]
    fsum, tsum, wnow = add_wall_forces(
        i,
        particle_id[i],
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
        wlive,
        flags,
        rec,
        fsum,
        tsum,
    )
    if wlive != wnow:
        wall_live[i] = wnow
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
    fsum, tsum, _live = add_wall_forces(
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
        ALL_WALLS_LIVE,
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


def particle_forces(model, state, control, contacts, rec: ContactRecord, walk: Walk):
    """The particle and wall forces of `walk` (`walk_for`); the lower-id walk also needs
    `mirrored_forces` after it."""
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
    if walk is Walk.LOWER_ID:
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
    tail = [c.pair_spring, c.wall_spring, st.particle_f, st.particle_t, c.wall_contact_force, st.flags, rec]
    n = st.particle_count
    if walk is Walk.BALANCED and n > 0:
        tail = [c.pair_spring, c.wall_spring, c.pair_live, c.wall_live] + tail[2:]
        return wp.launch(
            particle_forces_balanced,
            dim=-(-n // BALANCE_BLOCK) * BALANCE_BLOCK,
            inputs=head + [n] + tail,
            device=st.device,
            block_dim=BALANCE_BLOCK,
            record_cmd=True,
        )
    return record(particle_forces_two_pass, n, head + tail, st.device)


def mirrored_forces(state, contacts):
    st, c = state, contacts
    return record(
        add_mirrored_pair_forces,
        st.particle_count,
        [st.particle_radius, c.pair_recv, c.pair_out, st.particle_f, st.particle_t],
        st.device,
    )
