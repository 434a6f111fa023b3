"""The neighbour-list rebuild: cell keys and ranges of the grid sort, the particle permutation,
the full Verlet list, the pair history carried to the new slots, and the lower-id walk's mirror slots."""

from typing import Any

import warp as wp

from .types import CellGrid, Flag, radius_t, record
from .walls import ALL_WALLS_LIVE

wp.set_module_options({"enable_backward": False})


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
    # rebuild
    grid: CellGrid,
    # state in
    x: wp.array(dtype=wp.vec3d),
    parked: wp.array(dtype=wp.int32),
    sort_reverse: wp.array(dtype=wp.int32),
    # out
    keys: wp.array(dtype=wp.int32),
    values: wp.array(dtype=wp.int32),
):
    """The cell key of each particle; a parked one (kernels.insert) gets the sentinel key one
    past the last cell, so the sort puts it at the end and no cell range holds it."""
    i = wp.tid()
    if parked[i] != 0:
        keys[i] = grid.dims[0] * grid.dims[1] * grid.dims[2]
    else:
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
    # rebuild
    perm: wp.array(dtype=wp.int32),
    # state in
    particle_id: wp.array(dtype=wp.int32),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    pair_spring: wp.array2d(dtype=wp.vec3),
    # out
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
for _t in (wp.vec3d, wp.vec3, wp.float64, wp.float32, wp.int32):
    wp.overload(gather_1d, {"src": wp.array(dtype=_t), "perm": wp.array(dtype=wp.int32), "dst": wp.array(dtype=_t)})
for _t in (wp.vec3, wp.int32):
    wp.overload(gather_cols, {"src": wp.array2d(dtype=_t), "perm": wp.array(dtype=wp.int32), "dst": wp.array2d(dtype=_t)})


@wp.kernel
def build_neighbors(
    # rebuild
    grid: CellGrid,
    # state in
    x: wp.array(dtype=wp.vec3d),
    radius: wp.array(dtype=radius_t),
    parked: wp.array(dtype=wp.int32),
    skin: wp.float64,
    sort_reverse: wp.array(dtype=wp.int32),
    cell_start: wp.array(dtype=wp.int32),
    cell_end: wp.array(dtype=wp.int32),
    # out
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    flags: wp.array(dtype=wp.int32),
):
    """Full (both-way) Verlet list: all j != i with |x_i - x_j| < r_i + r_j + skin; none for a
    parked particle (no cell holds parked ones, so none is anyone's neighbour either)."""
    i = wp.tid()
    if parked[i] != 0:
        nbr_count[i] = 0
        return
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
        flags[Flag.NEIGHBOR_OVERFLOW] = 1
        count = capacity
    nbr_count[i] = count


@wp.kernel
def remap_pair_history(
    # state in
    particle_id: wp.array(dtype=wp.int32),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    stash_count: wp.array(dtype=wp.int32),
    stash_partner: wp.array2d(dtype=wp.int32),
    stash_spring: wp.array2d(dtype=wp.vec3),
    # out
    pair_spring: wp.array2d(dtype=wp.vec3),
    pair_live: wp.array(dtype=wp.uint64),
    wall_live: wp.array(dtype=wp.int32),
):
    """After the new list is built: put each stashed spring into the slot of its partner,
    from the stash of the pair's lower-id particle (the two sides' springs are equal when
    both partners evaluate the pair; with the lower-id walk only that side's is kept up to date).
    Every slot and wall becomes live: the storage order changed, and wall_contact_force is not
    permuted."""
    i = wp.tid()
    pid_i = particle_id[i]
    pair_live[i] = ~wp.uint64(0)
    wall_live[i] = ALL_WALLS_LIVE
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
    # state in
    particle_id: wp.array(dtype=wp.int32),
    nbr_count: wp.array(dtype=wp.int32),
    nbr_index: wp.array2d(dtype=wp.int32),
    # out
    pair_side: wp.array(dtype=wp.uint64),
    pair_mirror: wp.array2d(dtype=wp.int32),
):
    """For the lower-id walk (`particle_contacts.particle_forces_once`), after a rebuild: bit s
    of pair_side[i] is set when the neighbour in slot s has the lower persistent id (it
    evaluates the pair); for the other slots, the ones i evaluates, pair_mirror[s, i] is the
    slot of i in that neighbour's list, where i leaves the pair's record (-1 if missing: only
    after a list overflow, which stops the run)."""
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
    flags[Flag.REBUILD] = 0
    rebuild_count[0] = rebuild_count[0] + 1
    if alternate_sort != 0:
        sort_reverse[0] = 1 - sort_reverse[0]


# ----------------------------------------------------------------------------------------
# launch wrappers: each returns the recorded wp.Launch (None when there is nothing to launch).
# `search` is the host side of the grid sort (warpdem.engine.neighbors.NeighborSearch).
# ----------------------------------------------------------------------------------------


def cell_keys(state, contacts, search):
    return record(
        compute_cell_keys,
        state.particle_count,
        [search.grid, state.particle_x, state.particle_parked, contacts.sort_reverse, search.sort_keys, search.sort_values],
        state.device,
    )


def stash_history(state, contacts, search):
    c = contacts
    return record(
        stash_pair_history,
        state.particle_count,
        [search.perm, state.particle_id, c.nbr_count, c.nbr_index, c.pair_spring, c.stash_count, c.stash_partner, c.stash_spring],
        state.device,
    )


def ranges(state, search):
    n = state.particle_count
    return record(cell_ranges, n, [search.sort_keys, n, search.cell_start, search.cell_end], state.device)


def neighbors(state, contacts, search):
    st, c = state, contacts
    return record(
        build_neighbors,
        st.particle_count,
        [
            search.grid,
            st.particle_x,
            st.particle_radius,
            st.particle_parked,
            wp.float64(search.skin),
            c.sort_reverse,
            search.cell_start,
            search.cell_end,
            c.nbr_count,
            c.nbr_index,
            st.flags,
        ],
        st.device,
    )


def remap_history(state, contacts):
    c = contacts
    return record(
        remap_pair_history,
        state.particle_count,
        [
            state.particle_id,
            c.nbr_count,
            c.nbr_index,
            c.stash_count,
            c.stash_partner,
            c.stash_spring,
            c.pair_spring,
            c.pair_live,
            c.wall_live,
        ],
        state.device,
    )


def pair_mirror(state, contacts):
    c = contacts
    return record(
        build_pair_mirror,
        state.particle_count,
        [state.particle_id, c.nbr_count, c.nbr_index, c.pair_side, c.pair_mirror],
        state.device,
    )


def at_build(state, contacts):
    return record(finish_rebuild, state.particle_count, [state.particle_x, contacts.x_at_build], state.device)


def rebuild_flags(state, contacts, alternate_sort: bool):
    c = contacts
    return record(finish_rebuild_flags, 1, [state.flags, c.rebuild_count, int(alternate_sort), c.sort_reverse], state.device)


def gather(array, perm, out):
    """out[k] = array[perm[k]] (columns of a 2D array), for the storage re-sort."""
    return record(gather_1d if array.ndim == 1 else gather_cols, array.shape, [array, perm, out], array.device)
