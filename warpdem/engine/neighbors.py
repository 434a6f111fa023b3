"""The neighbour-list rebuild on the host side: the cell grid, the sort buffers, the storage
re-sort of the State and Contacts, and the order of the rebuild's launches (all on the device:
the host never reads anything, so a rebuild can sit in a conditional node of a CUDA graph)."""

from __future__ import annotations

import numpy as np
import warp as wp

from warpdem.kernels import mesh_candidates, neighbors
from warpdem.kernels.pairs import ALL_LIVE_64
from warpdem.kernels.types import CellGrid
from warpdem.kernels.walls import ALL_WALLS_LIVE

# the most cells of the dense grid; a larger domain gets larger cells
MAX_CELLS = 1 << 23


class NeighborSearch:
    """Cell grid over the domain (or the initial bounding box), sort buffers, the permutation
    of a re-sort, and the recorded launches of a rebuild."""

    def __init__(self, model, state, contacts, config, skin: float):
        self.model, self.state, self.contacts = model, state, contacts
        self.device = model.device
        self.skin = float(skin)
        self.alternate_sort = bool(config.alternate_sort)
        self._setup_grid(config.domain)
        n = model.particle_count
        dev = self.device
        self.sort_keys = wp.zeros(2 * n, dtype=wp.int32, device=dev)
        self.sort_values = wp.zeros(2 * n, dtype=wp.int32, device=dev)
        self.perm = self.sort_values[:n]
        self.mesh_lo = wp.zeros(model.mesh_count, dtype=wp.vec3d, device=dev)
        self.mesh_hi = wp.zeros(model.mesh_count, dtype=wp.vec3d, device=dev)
        moved = state.per_particle() + contacts.per_particle()
        stash = contacts.stash()
        self._scratch = {a.ptr: wp.empty_like(a) for a in moved + stash}
        self._gathers = [(neighbors.gather(a, self.perm, self._scratch[a.ptr]), a) for a in moved]
        self._stash_gathers = [(neighbors.gather(a, self.perm, self._scratch[a.ptr]), a) for a in stash]
        st, c = state, contacts
        self._keys = neighbors.cell_keys(st, c, self)
        self._stash = neighbors.stash_history(st, c, self)
        self._ranges = neighbors.ranges(st, self)
        self._neighbors = neighbors.neighbors(st, c, self)
        self._remap = neighbors.remap_history(st, c)
        self._mirror = neighbors.pair_mirror(st, c) if c.lower_side else None
        self._bounds = mesh_candidates.bounds(model, st, self)
        self._candidates = mesh_candidates.candidates(model, st, c, self)
        self._mark_near = mesh_candidates.near_flags(model, st, c)
        self._clear_far = mesh_candidates.clear_far(model, st, c)
        self._at_build = neighbors.at_build(st, c)
        self._flags = neighbors.rebuild_flags(st, c, self.alternate_sort)

    def _setup_grid(self, domain):
        m = self.model
        cell = 2.0 * float(m.particle_radius_host.max()) + self.skin
        if domain is not None:
            lo, hi = (np.asarray(c, dtype=np.float64) for c in domain)
        else:
            pts = [m.initial_x]
            if m.mesh_vertex_count:
                pts.append(m.vertex_local.numpy())  # reference pose = pose at t = 0
            allp = np.vstack(pts)
            lo, hi = allp.min(axis=0) - cell, allp.max(axis=0) + cell
        extent = np.maximum(hi - lo, cell)
        while np.prod(np.ceil(extent / cell)) > MAX_CELLS:
            cell *= 1.25
        dims = np.maximum(np.ceil(extent / cell).astype(int), 1)
        self.grid = CellGrid()
        self.grid.lo = wp.vec3d(*lo)
        self.grid.inv_cell = wp.float64(1.0 / cell)
        self.grid.dims = wp.vec3i(*[int(d) for d in dims])
        self.cell_size = cell
        ncell = int(np.prod(dims))
        # one more entry: the sentinel cell of parked particles (kernels.insert), never visited
        self.cell_start = wp.zeros(ncell + 1, dtype=wp.int32, device=self.device)
        self.cell_end = wp.zeros(ncell + 1, dtype=wp.int32, device=self.device)

    def rebuild(self, from_stash: bool = False):
        """Re-sort particles along the grid, rebuild the lists, carry the history over.

        from_stash: the pair history was loaded into the stash (in the current storage
        order) by `load_state`, instead of being read from the current lists."""
        c = self.contacts
        _launch(self._keys)
        wp.utils.radix_sort_pairs(self.sort_keys, self.sort_values, self.model.particle_count)
        if from_stash:
            self._permute(self._stash_gathers)
        else:
            _launch(self._stash)
        self._permute(self._gathers)
        self.cell_start.zero_()
        self.cell_end.zero_()
        _launch(self._ranges)
        _launch(self._neighbors)
        _launch(self._remap)
        _launch(self._mirror)
        if self.model.mesh_count:
            _launch(self._bounds)
            c.near_count.zero_()
            _launch(self._candidates)
            c.near_flag.zero_()
            _launch(self._mark_near)
            _launch(self._clear_far)
            wp.copy(c.vertex_at_build, self.state.vertex_world)
        _launch(self._at_build)
        _launch(self._flags)

    def _permute(self, gathers):
        """Gather arrays through perm into scratch and copy back (pointers stay fixed)."""
        for launch, a in gathers:
            launch.launch()
            wp.copy(a, self._scratch[a.ptr])

    def to_id_order(self):
        """Re-sort the State and Contacts into persistent-id order."""
        self.perm.assign(np.argsort(self.state.particle_id.numpy()).astype(np.int32))
        self._permute(self._gathers)

    def refresh_derived(self):
        """The arrays derived from the lists, after they were written from outside (an exact
        state): the near-mesh flags, the lower-id walk's mirror slots and an empty record box,
        and every slot and wall live."""
        c = self.contacts
        c.pair_live.fill_(ALL_LIVE_64)
        c.wall_live.fill_(ALL_WALLS_LIVE)
        if self.model.mesh_count:
            c.near_flag.zero_()
            _launch(self._mark_near)
        if c.lower_side:
            _launch(self._mirror)
            c.pair_recv.zero_()

    def warm_sort(self):
        """The radix sort reserves its temporary memory on first use: do it outside a capture."""
        wp.copy(self.sort_keys, self.sort_keys)
        tmp_k = wp.clone(self.sort_keys)
        tmp_v = wp.clone(self.sort_values)
        wp.utils.radix_sort_pairs(tmp_k, tmp_v, self.model.particle_count)


def _launch(launch):
    if launch is not None:
        launch.launch()
