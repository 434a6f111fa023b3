"""The step loop: state, contact buffers, neighbour-list rebuilds and CUDA-graph capture.

    sim = Simulation(model, dt=1e-6, config=SimulationConfig(skin=0.3e-3))
    sim.run(10_000)                 # steps; checks device error flags every `check_every`
    x = sim.positions()             # (N, 3) [m], in persistent-id order

One step (velocity Verlet, as LIGGGHTS `nve/sphere`):
  advance clock and mesh kinematics -> mesh vertices -> first half kick + drift
  -> [rebuild, only if some particle or vertex moved more than half the skin: a conditional
  graph node on CUDA, so the host never looks] -> particle/wall forces and mesh forces
  (on CUDA side by side on two streams) -> second half kick (which adds the mesh forces).
Inside a block of steps the second half kick of one step and the first of the next are one
kernel (same arithmetic). Nothing in a step allocates or reads device memory from the host;
on CUDA a block of `check_every` steps is captured once into a graph and replayed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np
import warp as wp

from warpdem.errors import ConfigError, SimulationError
from warpdem.kernels import dem
from warpdem.engine.model import Model

# the overlap stops (7, 9, 10): where the limit is set, and that a stopped run can go on
_RAISE_OVERLAP = "; the scenario key is engine.max_overlap_fraction, and a run stopped by it can --resume with a raised value"
ERROR_TEXT = {
    1: "a particle has more neighbours within r_i + r_j + skin than max_neighbors = {max_neighbors}: raise SimulationConfig.max_neighbors (or lower skin)",
    2: "a particle is within r + skin of more triangles than max_mesh_candidates = {max_mesh_candidates}: raise SimulationConfig.max_mesh_candidates",
    3: "more particles are near a mesh than max_near_mesh_particles = {max_near_mesh_particles}: raise SimulationConfig.max_near_mesh_particles",
    4: "a particle touches more mesh features than max_mesh_contacts = {max_mesh_contacts} (mesh contact history capacity): raise SimulationConfig.max_mesh_contacts",
    5: "a position or velocity became NaN or infinite: the time step is probably too large for the stiffness (try a smaller dt)",
    6: "a particle left the domain {domain}: check the walls, or enlarge SimulationConfig.domain",
    7: "a bead-bead overlap exceeded max_overlap_fraction = {max_overlap_fraction} of the pair's diameter: dt too large for the impact speeds, beads too soft for the load (soft beads pinched by a moving mesh reach it transiently), or beads inserted overlapping" + _RAISE_OVERLAP,
    9: "a bead-wall overlap exceeded max_overlap_fraction = {max_overlap_fraction} of the bead diameter: dt too large, beads too soft for the load, or a bead pushed through a wall" + _RAISE_OVERLAP,
    10: "a bead-mesh overlap exceeded max_overlap_fraction = {max_overlap_fraction} of the bead diameter: beads jammed against the moving mesh (too soft, or the mesh too fast), or a bead pushed through it" + _RAISE_OVERLAP,
    8: "a recorded step found more contacts than max_recorded_contacts = {max_recorded_contacts}: raise SimulationConfig.max_recorded_contacts",
}


@dataclass
class SimulationConfig:
    """Settings of the step loop. Lengths in metres, rates in 1/s.

    skin: Verlet skin [m]; the list holds pairs closer than r_i + r_j + skin and is rebuilt
        when something moved more than skin/2 (default 0.2 x the largest diameter).
    max_neighbors: neighbour (and pair-history) slots per particle.
    max_mesh_candidates: triangles remembered per near-mesh particle between rebuilds.
    max_mesh_contacts: mesh-contact history slots per particle (distinct features touched).
    max_near_mesh_particles: particles that may be near a mesh at once (default: all).
    max_overlap_fraction: an overlap above this fraction of the pair's diameter stops the run.
    max_recorded_contacts: capacity of the contact list of a recorded step (default 8 N + 1024).
    domain: ((x0, y0, z0), (x1, y1, z1)) [m]; a particle leaving it stops the run. Also the
        box of the cell grid. Default: no check, grid over the initial bounding box.
    damping: global viscous damping rate [1/s] on v and w (0: off).
    check_every: steps between host reads of the error flags (= steps per captured graph).
    force_rebuild_every: also rebuild every this many steps (0: only on displacement).
    alternate_sort: reverse the cell order at every rebuild, so storage slots change even
        when particles keep their cells (a test aid for history keyed by slot).
    use_graph: capture steps into a CUDA graph on CUDA devices.
    mesh_stream: on CUDA, run the mesh-contact kernel on a second stream beside the particle
        contacts (the same results bitwise; off: one after the other). Default (None): on
        CUDA, where it saves ~40 us of a 320 us step at 350k beads (H100, bench/RESULTS.md).
    pair_two_pass: walk each particle's neighbour slots twice (overlap test, then the contact
        law for the touching ones) instead of once: bitwise the same forces, fewer idle threads
        on a GPU, a little more work on a CPU core. Default (None): on CUDA only.
    pair_once: evaluate each particle pair once, by its lower-id particle, which stores the
        force for the partner to subtract (a second, short kernel), instead of once by each
        partner: half the contact laws, the same physics (forces equal to float32 rounding:
        the sums run in another order), 36 B more per bead and neighbour slot. Needs
        max_neighbors <= 64. Default (None): on on the CPU (one core: the pair work -20 to
        -24 %), off on CUDA, where it is slower (H100, 350k beads: a step 372 us against
        269 us: a warp waits for its slowest lane, and the records cost scattered writes); when on, `Simulation.set_pair_once` can switch it
        off and on again.
    pair_slots: one thread per neighbour slot instead of one per particle: `pair_slot_forces`
        (launch dim max_neighbors x particles) evaluates each touching slot's contact alone and
        stores its force and torque, then `particle_forces_slots` sums each particle's slots in
        slot order and adds the walls. The same forces as particle_forces (bitwise on the CPU;
        on CUDA to float32 rounding, where the compiler fuses a multiply-add differently),
        24 B + 1 B more memory per particle and slot (allocated when first switched on).
        Both-sides evaluation only (pair_once has its own walk). Default (None): off (not yet
        timed on a GPU); `Simulation.set_pair_slots` switches it. (It replaces pair_split,
        the overlap walk in a kernel of its own, which the H100 measured slower: 263.7
        against 256.8 us a step at 350k beads, bench/RESULTS.md.)
    """

    skin: float | None = None
    max_neighbors: int = 32
    max_mesh_candidates: int = 64
    max_mesh_contacts: int = 6
    max_near_mesh_particles: int | None = None
    max_overlap_fraction: float = 0.1
    max_recorded_contacts: int | None = None
    domain: tuple | None = None
    damping: float = 0.0
    check_every: int = 100
    force_rebuild_every: int = 0
    alternate_sort: bool = False
    use_graph: bool = True
    mesh_stream: bool | None = None
    pair_two_pass: bool | None = None
    pair_once: bool | None = None
    pair_slots: bool | None = None

    def problems(self, d_max: float) -> list[str]:
        p = []
        if self.skin is not None and not (0 < self.skin <= 2 * d_max):
            p.append(f"skin = {self.skin!r}: allowed range is (0, {2 * d_max:g}] m (twice the largest diameter)")
        for name, lo in (("max_neighbors", 1), ("max_mesh_candidates", 1), ("max_mesh_contacts", 1), ("check_every", 1), ("force_rebuild_every", 0)):
            val = getattr(self, name)
            if not isinstance(val, (int, np.integer)) or val < lo:
                p.append(f"{name} = {val!r}: must be an integer >= {lo}")
        if self.pair_once and self.max_neighbors > 64:
            p.append(f"max_neighbors = {self.max_neighbors!r}: pair_once allows at most 64 (a bit mask per particle); lower it or set pair_once = False")
        for name in ("max_near_mesh_particles", "max_recorded_contacts"):
            val = getattr(self, name)
            if val is not None and not (isinstance(val, (int, np.integer)) and val >= 1):
                p.append(f"{name} = {val!r}: must be an integer >= 1")
        if not (0 < self.max_overlap_fraction <= 0.5):
            p.append(f"max_overlap_fraction = {self.max_overlap_fraction!r}: allowed range is (0, 0.5]")
        if not (self.damping >= 0 and math.isfinite(self.damping)):
            p.append(f"damping = {self.damping!r}: must be >= 0 [1/s]")
        if self.domain is not None:
            lo, hi = (np.asarray(c, dtype=np.float64) for c in self.domain)
            if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
                p.append(f"domain = {self.domain!r}: must be ((x0, y0, z0), (x1, y1, z1)) with x1 > x0 etc. [m]")
        return p


class State:
    """Time-varying arrays, in storage order: positions [m] (float64), velocities [m/s],
    angular velocities [rad/s], contact forces [N] and torques [N m], external forces [N];
    mesh rotation angles [rad] and translation offsets [m]; time [s] and step count."""

    def __init__(self, model: Model):
        dev = model.device
        n = model.particle_count
        self.particle_x = wp.array(model.initial_x, dtype=wp.vec3d, device=dev)
        self.particle_v = wp.array(model.initial_v.astype(np.float32), dtype=wp.vec3, device=dev)
        self.particle_w = wp.array(model.initial_w.astype(np.float32), dtype=wp.vec3, device=dev)
        self.particle_f = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.particle_t = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.particle_f_ext = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.mesh_angle = wp.zeros(model.mesh_count, dtype=wp.float64, device=dev)
        self.mesh_offset = wp.zeros(model.mesh_count, dtype=wp.vec3d, device=dev)
        self.time = wp.zeros(1, dtype=wp.float64, device=dev)
        self.step = wp.zeros(1, dtype=wp.int64, device=dev)


class Contacts:
    """Neighbour list and contact history (fixed capacity, allocated once).

    pair_spring[s, i] is the tangential spring of particle i with its neighbour in slot s,
    in the orientation of the lower persistent id; at a rebuild springs are carried to the
    new slots by the partner's persistent id. mesh_contact_key/spring[s, i] hold the springs
    of particle i against mesh features (flat face, sharp edge or corner), keyed by feature
    id; wall_spring[w, i] against analytic wall w. wall_contact_force[w, i] is the force [N]
    of wall w on particle i at the last force evaluation (zero where they do not touch):
    `Simulation.wall_forces` sums it per wall on demand."""

    def __init__(self, model: Model, cfg: SimulationConfig, pair_once: bool = False):
        dev = model.device
        n = model.particle_count
        M = cfg.max_neighbors
        K = cfg.max_mesh_contacts
        cap = cfg.max_near_mesh_particles or n
        C = cfg.max_mesh_candidates
        self.nbr_count = wp.zeros(n, dtype=wp.int32, device=dev)
        self.nbr_index = wp.zeros((M, n), dtype=wp.int32, device=dev)
        self.pair_spring = wp.zeros((M, n), dtype=wp.vec3, device=dev)
        # pair_once (allocated only with SimulationConfig.pair_once, which may then be switched
        # off and on: 36 B per bead and slot): slots whose partner evaluates the pair, and for
        # the others the partner's slot of ours (rebuilt with the list); the records partners
        # left in our slots this step (bit per slot) and the records (force on the lower-id
        # particle [N], n x ft [N], overlap [m])
        self.pair_once_capable = bool(pair_once) and M <= 64
        Mo = M if self.pair_once_capable else 1
        no = n if self.pair_once_capable else 1
        self.pair_side = wp.zeros(no, dtype=wp.uint64, device=dev)
        self.pair_mirror = wp.zeros((Mo, no), dtype=wp.int32, device=dev)
        self.pair_recv = wp.zeros(no, dtype=wp.uint64, device=dev)
        self.pair_out = wp.zeros((Mo, no), dtype=dem.vec8f, device=dev)
        # pair_slots: each slot's force [N], torque [N m] and touch flag, written and read within
        # one evaluation (so never permuted); allocated by Simulation.set_pair_slots
        self.slot_force = self.slot_torque = self.slot_touch = None
        self.stash_count = wp.zeros(n, dtype=wp.int32, device=dev)
        self.stash_partner = wp.zeros((M, n), dtype=wp.int32, device=dev)
        self.stash_spring = wp.zeros((M, n), dtype=wp.vec3, device=dev)
        self.wall_spring = wp.zeros((max(model.wall_count, 1), n), dtype=wp.vec3, device=dev)
        # written by every evaluation, so (unlike wall_spring) not permuted at rebuilds: a
        # rebuild inside a step is followed by the evaluation, and load_state writes it after its own
        self.wall_contact_force = wp.zeros((max(model.wall_count, 1), n), dtype=wp.vec3, device=dev)
        self.mesh_contact_key = wp.full((K, n), -1, dtype=wp.int32, device=dev)
        self.mesh_contact_spring = wp.zeros((K, n), dtype=wp.vec3, device=dev)
        has_mesh = model.mesh_count > 0
        cap = cap if has_mesh else 1
        self.near_capacity = cap
        self.near_count = wp.zeros(1, dtype=wp.int32, device=dev)
        self.near_particle = wp.zeros(cap, dtype=wp.int32, device=dev)
        self.near_ntris = wp.zeros(cap, dtype=wp.int32, device=dev)
        self.near_tris = wp.zeros((C, cap), dtype=wp.int32, device=dev)
        self.near_flag = wp.zeros(n, dtype=wp.int32, device=dev)
        self.scratch_key = wp.zeros((K, cap), dtype=wp.int32, device=dev)
        self.scratch_point = wp.zeros((K, cap), dtype=wp.vec3d, device=dev)
        self.scratch_tri = wp.zeros((K, cap), dtype=wp.int32, device=dev)
        self.scratch_spring = wp.zeros((K, cap), dtype=wp.vec3, device=dev)
        # mesh force [N] and torque [N m] of each near slot, added to f by integrate_end
        self.scratch_mesh_f = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.scratch_mesh_t = wp.zeros(cap, dtype=wp.vec3, device=dev)


class Simulation:
    """Runs a `Model` forward in time with a fixed time step dt [s] (changeable: `set_dt`)."""

    def __init__(self, model: Model, dt: float, config: SimulationConfig | None = None, check_initial: bool = True):
        """`check_initial=False` skips the error check of the set-up evaluation at t = 0, for a
        simulation whose state `restore_exact_state` replaces next (a resume mid-rotation: the
        beads lie where the mesh, still at its initial pose here, was long ago)."""
        cfg = config or SimulationConfig()
        d_max = 2.0 * float(model.particle_radius_host.max())
        problems = cfg.problems(d_max)
        if not (isinstance(dt, (float, int)) and dt > 0 and math.isfinite(dt)):
            problems.append(f"dt = {dt!r}: must be a positive number of seconds")
        if problems:
            raise ConfigError(problems)
        self.model = model
        self.config = cfg
        self.device = model.device
        dev = self.device
        n = model.particle_count
        self.skin = float(cfg.skin if cfg.skin is not None else 0.2 * d_max)
        self.state = State(model)
        # pair_once by default on the CPU only: measured faster there and slower on the H100 (bench/RESULTS.md)
        once = cfg.pair_once if cfg.pair_once is not None else (dev.is_cpu and cfg.max_neighbors <= 64)
        self.contacts = Contacts(model, cfg, pair_once=once)
        self.dt = wp.array([float(dt)], dtype=wp.float64, device=dev)
        self._dt_host = float(dt)
        self.flags = wp.zeros(dem.NUM_FLAGS, dtype=wp.int32, device=dev)
        # capture_if takes a one-element condition; outside a graph on CUDA it reads it back
        self._rebuild_flag = self.flags[dem.FLAG_REBUILD : dem.FLAG_REBUILD + 1]
        self.rebuild_count = wp.zeros(1, dtype=wp.int32, device=dev)
        self.sort_reverse = wp.zeros(1, dtype=wp.int32, device=dev)
        self.x_at_build = wp.zeros(n, dtype=wp.vec3d, device=dev)
        M = model.mesh_count
        self.vertex_world = wp.zeros(model.mesh_vertex_count, dtype=wp.vec3d, device=dev)
        self.vertex_at_build = wp.zeros(model.mesh_vertex_count, dtype=wp.vec3d, device=dev)
        self.mesh_lo = wp.zeros(M, dtype=wp.vec3d, device=dev)
        self.mesh_hi = wp.zeros(M, dtype=wp.vec3d, device=dev)
        self.mesh_force = wp.zeros(M, dtype=wp.vec3d, device=dev)
        self.mesh_torque = wp.zeros(M, dtype=wp.vec3d, device=dev)
        # per-wall sums of contacts.wall_contact_force, made on demand (_sum_wall_forces)
        self.wall_force = wp.zeros(model.wall_count, dtype=wp.vec3d, device=dev)
        self.wall_torque = wp.zeros(model.wall_count, dtype=wp.vec3d, device=dev)
        self.diag_ke = wp.zeros(1, dtype=wp.float64, device=dev)
        self.diag_l = wp.zeros(1, dtype=wp.vec3d, device=dev)
        self.diag_contacts = wp.zeros(3, dtype=wp.int32, device=dev)
        self._rec_off = self._contact_record(1, enabled=False)
        self._rec_on = None
        self._setup_grid()
        self._setup_sort_buffers()
        self._record_launches()
        self._graph = None
        self.set_mesh_stream(cfg.mesh_stream is None or cfg.mesh_stream)
        self._pair_slots = False
        self.set_pair_two_pass(dev.is_cuda if cfg.pair_two_pass is None else cfg.pair_two_pass)
        self.set_pair_slots(bool(cfg.pair_slots))
        self._pair_once = False
        self.set_pair_once(once)
        # t = 0: mesh pose, first list, and forces without advancing the springs
        self._launch("vertices")
        self._rebuild()
        self._initial_forces()
        if check_initial:
            self.check()

    # ------------------------------------------------------------------ setup
    def _setup_grid(self):
        m = self.model
        cell = 2.0 * float(m.particle_radius_host.max()) + self.skin
        if self.config.domain is not None:
            lo, hi = (np.asarray(c, dtype=np.float64) for c in self.config.domain)
        else:
            pts = [m.initial_x]
            if m.mesh_vertex_count:
                pts.append(m.vertex_local.numpy())  # reference pose = pose at t = 0
            allp = np.vstack(pts)
            lo, hi = allp.min(axis=0) - cell, allp.max(axis=0) + cell
        extent = np.maximum(hi - lo, cell)
        max_cells = 1 << 23
        while np.prod(np.ceil(extent / cell)) > max_cells:
            cell *= 1.25
        dims = np.maximum(np.ceil(extent / cell).astype(int), 1)
        self.grid = dem.CellGrid()
        self.grid.lo = wp.vec3d(*lo)
        self.grid.inv_cell = wp.float64(1.0 / cell)
        self.grid.dims = wp.vec3i(*[int(d) for d in dims])
        self.cell_size = cell
        ncell = int(np.prod(dims))
        self.cell_start = wp.zeros(ncell, dtype=wp.int32, device=self.device)
        self.cell_end = wp.zeros(ncell, dtype=wp.int32, device=self.device)
        if self.config.domain is not None:
            self._domain = (wp.vec3d(*lo), wp.vec3d(*hi), 1)
        else:
            self._domain = (wp.vec3d(0.0, 0.0, 0.0), wp.vec3d(0.0, 0.0, 0.0), 0)

    def _contact_record(self, capacity, enabled):
        dev = self.device
        r = dem.ContactRecord()
        r.enabled = int(enabled)
        r.count = wp.zeros(1, dtype=wp.int32, device=dev)
        r.kind = wp.zeros(capacity, dtype=wp.int32, device=dev)
        r.id_i = wp.zeros(capacity, dtype=wp.int32, device=dev)
        r.id_j = wp.zeros(capacity, dtype=wp.int32, device=dev)
        r.force = wp.zeros(capacity, dtype=wp.vec3, device=dev)
        r.branch = wp.zeros(capacity, dtype=wp.vec3d, device=dev)
        return r

    def _setup_sort_buffers(self):
        n = self.model.particle_count
        dev = self.device
        self.sort_keys = wp.zeros(2 * n, dtype=wp.int32, device=dev)
        self.sort_values = wp.zeros(2 * n, dtype=wp.int32, device=dev)
        self.perm = self.sort_values[:n]
        st, c, m = self.state, self.contacts, self.model
        # arrays that follow their particle when the storage order changes
        self._permuted_1d = [st.particle_x, st.particle_v, st.particle_w, st.particle_f, st.particle_t, st.particle_f_ext,
                             m.particle_radius, m.particle_inv_mass, m.particle_inv_inertia, m.particle_material, m.particle_id]
        self._permuted_2d = [c.wall_spring, c.mesh_contact_key, c.mesh_contact_spring]
        self._stash_arrays = [c.stash_count, c.stash_partner, c.stash_spring]
        self._scratch = {a.ptr: wp.empty_like(a) for a in self._permuted_1d + self._permuted_2d + self._stash_arrays}

    # ------------------------------------------------------------------ launches
    def _record(self, launches, name, kernel, dim, inputs):
        """Record one launch into `launches` (none for an empty dimension), keeping its kernel,
        dimension and inputs for record_step's twins."""
        if (dim if isinstance(dim, int) else min(dim)) > 0:
            launches[name] = wp.launch(kernel, dim=dim, inputs=inputs, device=self.device, record_cmd=True)
            self._launch_inputs[name], self._launch_kernels[name], self._launch_dims[name] = inputs, kernel, dim

    def _record_launches(self):
        m, st, c, cfg, dev = self.model, self.state, self.contacts, self.config, self.device
        n = m.particle_count
        half_skin_sq = wp.float64((0.5 * self.skin) ** 2)
        L = {}

        self._launch_inputs, self._launch_kernels, self._launch_dims = {}, {}, {}

        def rec(name, kernel, dim, inputs):
            self._record(L, name, kernel, dim, inputs)

        rec("clock", dem.advance_clock, 1, [self.dt, st.time, st.step, int(cfg.force_rebuild_every), m.mesh_omega, m.mesh_velocity,
                                            st.mesh_angle, st.mesh_offset, self.mesh_force, self.mesh_torque, self.flags])
        rec("vertices", dem.update_mesh_vertices, m.mesh_vertex_count, [m.vertex_local, m.vertex_mesh, m.mesh_pivot, m.mesh_axis, st.mesh_angle,
                                                                      st.mesh_offset, self.vertex_at_build, half_skin_sq, self.vertex_world, self.flags])
        lo, hi, check = self._domain
        integ = dem.Integrator()
        integ.inv_mass, integ.inv_inertia, integ.gravity = m.particle_inv_mass, m.particle_inv_inertia, m.gravity
        integ.damping, integ.dt, integ.x_at_build, integ.half_skin_sq = float(cfg.damping), self.dt, self.x_at_build, half_skin_sq
        integ.check_domain, integ.domain_lo, integ.domain_hi = check, lo, hi
        rec("begin", dem.integrate_begin, n, [integ, st.particle_f, st.particle_t, st.particle_f_ext, st.particle_x, st.particle_v,
                                              st.particle_w, self.flags])
        mesh_f = [c.near_flag, c.scratch_mesh_f, c.scratch_mesh_t]
        rec("end_begin", dem.integrate_end_begin, n, [integ, st.particle_f, st.particle_t, st.particle_f_ext, *mesh_f, st.particle_x,
                                                      st.particle_v, st.particle_w, self.flags])
        rec("end", dem.integrate_end, n, [integ, st.particle_f, st.particle_t, st.particle_f_ext, *mesh_f, st.particle_v, st.particle_w])
        rec("pforces", dem.particle_forces, n, [m.particle_radius, m.particle_inv_mass, m.particle_material, m.particle_id, m.pairs, m.wall_kind,
                                                m.wall_point, m.wall_axis, m.wall_radius, m.wall_material, float(cfg.max_overlap_fraction),
                                                0, 0, self.dt,  # two_pass, once: set_pair_two_pass, set_pair_once
                                                st.particle_x, st.particle_v, st.particle_w, c.nbr_count, c.nbr_index, c.pair_side,
                                                c.pair_mirror, c.pair_spring, c.wall_spring, c.pair_recv, c.pair_out,
                                                st.particle_f, st.particle_t, c.wall_contact_force, self.flags, self._rec_off])
        # on the host's demand (wall_forces), never in a step
        rec("wall_sums", dem.sum_wall_forces, n, [m.wall_kind, m.wall_point, m.wall_axis, m.wall_radius, st.particle_x, c.wall_contact_force,
                                                  self.wall_force, self.wall_torque])
        if c.pair_once_capable:
            rec("pmirror", dem.add_mirrored_pair_forces, n, [m.particle_radius, c.pair_recv, c.pair_out, st.particle_f, st.particle_t])
            rec("pair_mirror", dem.build_pair_mirror, n, [m.particle_id, c.nbr_count, c.nbr_index, c.pair_side, c.pair_mirror])
            rec("sync_springs", dem.copy_springs_to_partners, n, [c.nbr_count, c.nbr_index, c.pair_side, c.pair_mirror, c.pair_spring])
        if m.mesh_count:
            rec("mforces", dem.mesh_forces, c.near_capacity, [
                m.particle_radius, m.particle_inv_mass, m.particle_material, m.pairs, m.tri_indices, m.tri_edges, m.tri_group, m.tri_mesh,
                m.edge_tris, m.edge_group, m.vertex_group, m.vertex_tri_start, m.vertex_tris, int(m.mesh_group_count), m.mesh_material,
                m.mesh_pivot, m.mesh_axis, m.mesh_omega, m.mesh_velocity, st.mesh_offset, self.vertex_world, float(cfg.max_overlap_fraction),
                self.dt, st.particle_x, st.particle_v, st.particle_w, c.near_count, c.near_particle, c.near_ntris, c.near_tris,
                c.scratch_key, c.scratch_point, c.scratch_tri, c.scratch_spring, c.mesh_contact_key, c.mesh_contact_spring,
                c.scratch_mesh_f, c.scratch_mesh_t, self.mesh_force, self.mesh_torque, self.flags, m.particle_id, self._rec_off])
            rec("apply_mesh", dem.apply_mesh_forces, n, [m.particle_inv_mass, st.particle_f, st.particle_t, c.near_flag, c.scratch_mesh_f,
                                                      c.scratch_mesh_t])
            rec("bounds", dem.mesh_bounds, m.mesh_count, [m.mesh_vertex_start, self.vertex_world, self.mesh_lo, self.mesh_hi])
            rec("candidates", dem.build_mesh_candidates, n, [st.particle_x, m.particle_radius, wp.float64(self.skin), m.mesh_tri_start, self.mesh_lo,
                                                             self.mesh_hi, m.tri_indices, self.vertex_world, c.near_count, c.near_particle,
                                                             c.near_ntris, c.near_tris, self.flags])
            rec("mark_near", dem.mark_near, c.near_capacity, [c.near_count, c.near_particle, c.near_flag])
            rec("clear_far", dem.clear_mesh_history_if_far, (cfg.max_mesh_contacts, n), [c.near_flag, c.mesh_contact_key, c.mesh_contact_spring])
        rec("keys", dem.compute_cell_keys, n, [self.grid, st.particle_x, self.sort_reverse, self.sort_keys, self.sort_values])
        rec("stash", dem.stash_pair_history, n, [self.perm, m.particle_id, c.nbr_count, c.nbr_index, c.pair_spring, c.stash_count,
                                                 c.stash_partner, c.stash_spring])
        rec("ranges", dem.cell_ranges, n, [self.sort_keys, n, self.cell_start, self.cell_end])
        rec("neighbors", dem.build_neighbors, n, [self.grid, st.particle_x, m.particle_radius, wp.float64(self.skin), self.sort_reverse,
                                                  self.cell_start, self.cell_end, c.nbr_count, c.nbr_index, self.flags])
        rec("remap", dem.remap_pair_history, n, [m.particle_id, c.nbr_count, c.nbr_index, c.stash_count, c.stash_partner, c.stash_spring,
                                                 c.pair_spring])
        rec("diagnostics", dem.diagnostics, n, [m.particle_radius, m.particle_inv_mass, m.particle_id, m.wall_kind, m.wall_point, m.wall_axis,
                                                m.wall_radius, st.particle_x, st.particle_v, st.particle_w, c.nbr_count, c.nbr_index,
                                                c.mesh_contact_key, self.diag_ke, self.diag_l, self.diag_contacts])
        rec("at_build", dem.finish_rebuild, n, [st.particle_x, self.x_at_build])
        rec("rebuild_flags", dem.finish_rebuild_flags, 1, [self.flags, self.rebuild_count, int(cfg.alternate_sort), self.sort_reverse])
        def gathers(arrays):
            out = []
            for a in arrays:
                kernel = dem.gather_1d if a.ndim == 1 else dem.gather_cols
                out.append((wp.launch(kernel, dim=a.shape, inputs=[a, self.perm, self._scratch[a.ptr]], device=dev, record_cmd=True), a))
            return out

        self._gathers = gathers(self._permuted_1d + self._permuted_2d)
        self._stash_gathers = gathers(self._stash_arrays)
        self._launches = L

    def _launch(self, name):
        launch = self._launches.get(name)
        if launch is not None:  # launches of zero threads are not recorded
            launch.launch()

    # ------------------------------------------------------------------ step
    def _rebuild(self, from_stash=False):
        """Re-sort particles along the grid, rebuild the lists, carry the history over.

        from_stash: the pair history was loaded into the stash (in the current storage
        order) by `load_state`, instead of being read from the current lists."""
        m = self.model
        n = m.particle_count
        self._launch("keys")
        wp.utils.radix_sort_pairs(self.sort_keys, self.sort_values, n)
        if from_stash:
            self._permute(self._stash_gathers)
        else:
            self._launch("stash")
        self._permute(self._gathers)
        self.cell_start.zero_()
        self.cell_end.zero_()
        self._launch("ranges")
        self._launch("neighbors")
        self._launch("remap")
        if self._pair_once:
            self._launch("pair_mirror")
        if m.mesh_count:
            self._launch("bounds")
            self.contacts.near_count.zero_()
            self._launch("candidates")
            self.contacts.near_flag.zero_()
            self._launch("mark_near")
            self._launch("clear_far")
            wp.copy(self.vertex_at_build, self.vertex_world)
        self._launch("at_build")
        self._launch("rebuild_flags")

    def _permute(self, gathers):
        """Gather arrays through self.perm into scratch and copy back (pointers stay fixed)."""
        for launch, a in gathers:
            launch.launch()
            wp.copy(a, self._scratch[a.ptr])

    def _forces(self):
        """Particle and mesh contact forces; on CUDA (config.mesh_stream) the mesh kernel runs
        on a second stream beside the particle kernel (a fork and join inside the graph): it
        works on the few beads near the stirrer, each walking its candidate triangles, so on
        its own it leaves the GPU mostly idle. It is launched first, so that its long threads
        start before the particle kernel fills the multiprocessors."""
        side = self._mesh_stream
        if side is None:
            self._pair_forces()
            self._launch("mforces")
            return
        main = wp.get_stream(self.device)
        side.wait_stream(main)
        self._launches["mforces"].launch(stream=side)
        self._pair_forces()
        main.wait_stream(side)

    def _pair_forces(self, launch=None):
        """particle_forces (or its recording twin `launch`; with pair_slots and no twin,
        pair_slot_forces and particle_forces_slots), then with pair_once the partners' share of
        each pair."""
        if launch is None and self._pair_slots and not self._pair_once:
            self._launch("pslots")
            self._launch("pslotsum")
        else:
            (launch or self._launches["pforces"]).launch()
        if self._pair_once:
            self._launch("pmirror")

    def _initial_forces(self):
        self.dt.fill_(0.0)  # springs do not advance during the set-up evaluation
        self._forces()
        self._launch("apply_mesh")  # in a step integrate_end adds them
        self.dt.fill_(self._dt_host)

    def _step(self, force_launches=None):
        """One velocity-Verlet step; `force_launches` replaces the force kernels (recorded step)."""
        self._launch("clock")
        self._launch("vertices")
        self._launch("begin")
        wp.capture_if(self._rebuild_flag, on_true=self._rebuild)
        if force_launches is None:
            self._forces()
        else:
            self._pair_forces(force_launches["pforces"])
            if "mforces" in force_launches:
                force_launches["mforces"].launch()
        self._launch("end")

    def _block(self, steps):
        """`steps` steps, bitwise the same as `_step` repeated: inside the block, the second
        half kick of one step and the first of the next run as one kernel (`end_begin`, after
        the next step's clock and mesh pose, which it does not read), one pass over the
        particles fewer per step."""
        self._launch("clock")
        self._launch("vertices")
        self._launch("begin")
        for k in range(steps):
            wp.capture_if(self._rebuild_flag, on_true=self._rebuild)
            self._forces()
            if k < steps - 1:
                self._launch("clock")
                self._launch("vertices")
                self._launch("end_begin")
        self._launch("end")

    def run(self, steps: int):
        """Advance `steps` time steps, checking the device error flags every `check_every`."""
        steps = int(steps)
        block = self.config.check_every
        graph_ok = self.device.is_cuda and self.config.use_graph
        done = 0
        while done < steps:
            k = min(block, steps - done)
            if graph_ok and k == block:
                if self._graph is None:
                    self._warm_sort()
                    with wp.ScopedCapture(device=self.device) as cap:
                        self._block(block)
                    self._graph = cap.graph
                wp.capture_launch(self._graph)
            else:
                self._block(k)
            done += k
            self.check()

    def _warm_sort(self):
        # the radix sort reserves its temporary memory on first use: do it outside capture
        wp.copy(self.sort_keys, self.sort_keys)
        n = self.model.particle_count
        tmp_k = wp.clone(self.sort_keys)
        tmp_v = wp.clone(self.sort_values)
        wp.utils.radix_sort_pairs(tmp_k, tmp_v, n)

    def record_step(self) -> dict:
        """Advance one step (eagerly) and return its contact list, in persistent ids:
        kind (0 particle, 1 wall, 2 mesh), id_i, id_j (particle id, wall or mesh index),
        force on id_i from id_j [N], branch vector towards the centre of id_i [m]. The step
        is bitwise the same as an unrecorded one."""
        if self._rec_on is None:
            cap = self.config.max_recorded_contacts or 8 * self.model.particle_count + 1024
            self._rec_on = self._contact_record(cap, enabled=True)
            self._rec_launches = {}
            for name in ("pforces", "mforces"):
                if name in self._launches:
                    inputs = list(self._launch_inputs[name])
                    inputs[-1] = self._rec_on
                    self._rec_launches[name] = wp.launch(self._launch_kernels[name], dim=self._launch_dims[name], inputs=inputs,
                                                         device=self.device, record_cmd=True)
            self.set_pair_two_pass(self._pair_two_pass)  # the recorded launch too
            self.set_pair_once(self._pair_once)
        self._rec_on.count.zero_()
        self._step(force_launches=self._rec_launches)
        self.check()
        k = min(int(self._rec_on.count.numpy()[0]), self._rec_on.kind.shape[0])
        r = self._rec_on
        return {"kind": r.kind.numpy()[:k].copy(), "id_i": r.id_i.numpy()[:k].copy(), "id_j": r.id_j.numpy()[:k].copy(),
                "force": r.force.numpy()[:k].astype(np.float64), "branch": r.branch.numpy()[:k].copy()}

    def diagnostics(self) -> dict:
        """Kinetic energy [J], angular momentum about the origin [kg m^2/s] and the numbers of
        particle-particle, wall and mesh contacts, reduced on the device (one small read)."""
        self.diag_ke.zero_()
        self.diag_l.zero_()
        self.diag_contacts.zero_()
        self._launch("diagnostics")
        c = self.diag_contacts.numpy()
        return {"kinetic_energy": float(self.diag_ke.numpy()[0]), "angular_momentum": self.diag_l.numpy()[0].copy(),
                "contacts_particle": int(c[0]), "contacts_wall": int(c[1]), "contacts_mesh": int(c[2])}

    def check(self):
        """Raise SimulationError if any device error flag is set (one small device read)."""
        flags = self.flags.numpy()
        bad = [k for k in range(1, dem.NUM_FLAGS) if flags[k]]
        if bad:
            cfg = {f.name: getattr(self.config, f.name) for f in fields(self.config)}
            cfg["max_near_mesh_particles"] = self.contacts.near_capacity
            cfg["max_recorded_contacts"] = self._rec_on.kind.shape[0] if self._rec_on is not None else None
            raise SimulationError([ERROR_TEXT[k].format(**cfg) for k in bad], step=self.step_count)

    # ------------------------------------------------------------------ runtime parameters
    def set_mesh_stream(self, on: bool):
        """Mesh contacts on a second CUDA stream beside the particle contacts, or after them
        (SimulationConfig.mesh_stream; no effect on the CPU or without a mesh). Re-captures."""
        self._mesh_stream = wp.Stream(self.device) if (on and self.device.is_cuda and "mforces" in self._launches) else None
        self._graph = None

    def set_pair_two_pass(self, on: bool):
        """particle_forces walking the neighbour slots twice or once (SimulationConfig.pair_two_pass;
        the same forces bitwise). Re-captures."""
        self._pair_two_pass = int(bool(on))
        for launches in (self._launches, getattr(self, "_rec_launches", {})):
            if "pforces" in launches:
                launches["pforces"].set_param_by_name("two_pass", self._pair_two_pass)
        self._graph = None

    def set_pair_slots(self, on: bool):
        """One thread per neighbour slot (pair_slot_forces, then particle_forces_slots) or one
        per particle (particle_forces) for the particle contacts (SimulationConfig.pair_slots;
        the same forces; pair_once, when on, has its own walk). The first switch on allocates
        the slot buffers (25 B per particle and slot) and records their launches. Re-captures."""
        c = self.contacts
        if on and c.slot_force is None:
            shape = (self.config.max_neighbors, self.model.particle_count)
            c.slot_force = wp.zeros(shape, dtype=wp.vec3, device=self.device)
            c.slot_torque = wp.zeros(shape, dtype=wp.vec3, device=self.device)
            c.slot_touch = wp.zeros(shape, dtype=wp.int8, device=self.device)
            self._record_slot_launches()
        self._pair_slots = bool(on)
        self._graph = None

    def _record_slot_launches(self):
        """pair_slots' two launches, recorded as _record_launches records the others (called
        once, when set_pair_slots first allocates the slot buffers)."""
        m, st, c, cfg, n = self.model, self.state, self.contacts, self.config, self.model.particle_count
        launches = {"pslots": (dem.pair_slot_forces, (cfg.max_neighbors, n), [
            m.particle_radius, m.particle_inv_mass, m.particle_material, m.particle_id, m.pairs, float(cfg.max_overlap_fraction), self.dt,
            st.particle_x, st.particle_v, st.particle_w, c.nbr_count, c.nbr_index, c.pair_mirror, c.pair_spring, c.pair_recv, c.pair_out,
            c.slot_force, c.slot_torque, c.slot_touch, self.flags, self._rec_off]),
            "pslotsum": (dem.particle_forces_slots, n, [
                m.particle_radius, m.particle_inv_mass, m.particle_material, m.particle_id, m.pairs, m.wall_kind, m.wall_point, m.wall_axis,
                m.wall_radius, m.wall_material, float(cfg.max_overlap_fraction), self.dt, st.particle_x, st.particle_v, st.particle_w,
                c.nbr_count, c.slot_force, c.slot_torque, c.slot_touch, c.wall_spring, st.particle_f, st.particle_t, c.wall_contact_force,
                self.flags, self._rec_off])}
        for name, (kernel, dim, inputs) in launches.items():
            self._record(self._launches, name, kernel, dim, inputs)

    def set_pair_once(self, on: bool):
        """Each particle pair evaluated once, by its lower-id particle, or by both partners
        (SimulationConfig.pair_once; the same physics, sums in another order). Rebuilds the
        pair-mirror slots from the current lists (switching off: first copies the springs to the
        partners' slots) and re-captures."""
        if self._pair_once and not on:
            self._launch("sync_springs")  # the partners' copies of the springs, stale while on
        if on and "pmirror" not in self._launches:
            raise ConfigError(["pair_once: the simulation was built without its buffers: construct it with SimulationConfig(pair_once=True)"
                               f" (and max_neighbors <= 64, now {self.config.max_neighbors})"])
        self._pair_once = bool(on)
        for launches in (self._launches, getattr(self, "_rec_launches", {})):
            if "pforces" in launches:
                launches["pforces"].set_param_by_name("once", int(self._pair_once))
        if self._pair_once:
            self._reset_pair_once()
        self._graph = None

    def _reset_pair_once(self):
        """pair_once's derived arrays from the current lists: the slots and mirror slots, and no
        record received (they are not part of the exact state)."""
        self._launch("pair_mirror")
        self.contacts.pair_recv.zero_()

    def set_dt(self, dt: float):
        """Change the time step [s]; takes effect at the next step (also inside a captured graph)."""
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigError([f"dt = {dt!r}: must be a positive number of seconds"])
        self._dt_host = float(dt)
        self.dt.fill_(float(dt))

    def set_pair(self, a, b, e: float | None = None, mu: float | None = None):
        """Change the restitution and/or friction of a material pair during a run (validated
        like MaterialTable.set_pair); the device tables are rewritten, graphs see the change."""
        mats = self.model.materials
        e0, mu0 = mats.pair(a, b)
        mats.set_pair(a, b, e=e0 if e is None else e, mu=mu0 if mu is None else mu)
        t = mats.tables()
        for k in ("y_eff", "g_eff", "beta", "mu"):
            getattr(self.model.pairs, k).assign(t[k])

    def set_material(self, index, E: float | None = None, nu: float | None = None):
        """Change a material's Young's modulus E [Pa] and/or Poisson ratio nu [-] during a run
        (contact history is kept: springs are displacements [m]). The time step is not changed:
        stiffening beads may need a smaller dt (`set_dt`, see materials.rayleigh_time)."""
        mats = self.model.materials
        k = mats.index(index)
        old = mats.materials[k]
        if old.density is not None and E == math.inf:
            raise ConfigError([f"material '{old.name}' E = inf: only walls and meshes can be rigid"])
        mats.replace(k, dataclasses.replace(old, E=old.E if E is None else float(E), nu=old.nu if nu is None else float(nu)))
        t = mats.tables()
        for key in ("y_eff", "g_eff", "beta", "mu"):
            getattr(self.model.pairs, key).assign(t[key])

    def set_gravity(self, g):
        """Set the gravitational acceleration vector [m/s2]; takes effect at the next step."""
        g = np.asarray(g, dtype=np.float64).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ConfigError([f"gravity = {g.tolist()!r}: must be 3 finite numbers [m/s2]"])
        self.model.gravity.assign(np.asarray([g], dtype=np.float32))

    @property
    def gravity(self) -> np.ndarray:
        """The gravitational acceleration vector [m/s2]."""
        return self.model.gravity.numpy()[0].astype(np.float64)

    def set_mesh_motion(self, mesh: int, omega: float | None = None, velocity=None):
        """Set a mesh's angular velocity [rad/s] about its axis and/or its velocity [m/s]."""
        if not 0 <= mesh < self.model.mesh_count:
            raise ConfigError([f"mesh = {mesh}: allowed range is [0, {self.model.mesh_count - 1}]"])
        if omega is not None:
            om = self.model.mesh_omega.numpy()
            om[mesh] = float(omega)
            self.model.mesh_omega.assign(om)
        if velocity is not None:
            vel = self.model.mesh_velocity.numpy()
            vel[mesh] = np.asarray(velocity, dtype=np.float64)
            self.model.mesh_velocity.assign(vel)

    # ------------------------------------------------------------------ device-independent state
    def get_state(self) -> dict:
        """The complete dynamic state as numpy arrays in persistent-id order, contact history
        included (pair springs keyed by both partners' ids, wall springs by wall index, mesh
        springs by feature key), and the walls' forces on the beads at the last evaluation (by
        wall index, like particle_f: `wall_forces` sums them). `load_state` restores it, on this
        or another device."""
        order = self._order()
        st, c = self.state, self.contacts
        pid = self.model.particle_id.numpy()
        out = {
            "time": self.time, "step": self.step_count, "dt": self._dt_host,
            "particle_x": st.particle_x.numpy()[order], "particle_v": st.particle_v.numpy()[order],
            "particle_w": st.particle_w.numpy()[order], "particle_f": st.particle_f.numpy()[order],
            "particle_t": st.particle_t.numpy()[order], "particle_f_ext": st.particle_f_ext.numpy()[order],
            "mesh_angle": st.mesh_angle.numpy(), "mesh_offset": st.mesh_offset.numpy(),
            "mesh_omega": self.model.mesh_omega.numpy(), "mesh_velocity": self.model.mesh_velocity.numpy(),
        }
        cnt, idx, spr = c.nbr_count.numpy(), c.nbr_index.numpy(), c.pair_spring.numpy()
        slot = np.arange(idx.shape[0])[:, None]
        # each pair once, from its lower-id particle (with pair_once the other side's copy is stale)
        live = (slot < cnt[None, :]) & np.any(spr != 0, axis=2) & (pid[np.where(slot < cnt[None, :], idx, 0)] > pid[None, :])
        s_i, i_i = np.nonzero(live)
        out["pair_ids"] = np.stack([pid[i_i], pid[idx[s_i, i_i]]], axis=1).astype(np.int64)
        out["pair_spring"] = spr[s_i, i_i]
        ws = c.wall_spring.numpy()[: self.model.wall_count]
        w_w, w_i = np.nonzero(np.any(ws != 0, axis=2))
        out["wall_ids"] = np.stack([pid[w_i], w_w], axis=1).astype(np.int64)
        out["wall_spring"] = ws[w_w, w_i]
        # the walls' forces on the beads at the last evaluation, like particle_f (wall_forces sums them)
        wf = c.wall_contact_force.numpy()[: self.model.wall_count]
        f_w, f_i = np.nonzero(np.any(wf != 0, axis=2))
        out["wall_contact_ids"] = np.stack([pid[f_i], f_w], axis=1).astype(np.int64)
        out["wall_contact_force"] = wf[f_w, f_i]
        mk, ms = c.mesh_contact_key.numpy(), c.mesh_contact_spring.numpy()
        m_s, m_i = np.nonzero(mk >= 0)
        out["mesh_ids"] = np.stack([pid[m_i], mk[m_s, m_i]], axis=1).astype(np.int64)
        out["mesh_spring"] = ms[m_s, m_i]
        return out

    def _exact_arrays(self) -> dict:
        """Every device array whose value carries into the next step, or that a host view reads
        (contacts.wall_contact_force, for wall_forces), by name."""
        st, c, m = self.state, self.contacts, self.model
        arrays = {f"state.{k}": v for k, v in vars(st).items() if isinstance(v, wp.array)}
        derived = ("pair_side", "pair_mirror", "pair_recv", "pair_out", "slot_force", "slot_torque", "slot_touch")  # from the list, or rewritten each step
        arrays.update({f"contacts.{k}": v for k, v in vars(c).items()
                       if isinstance(v, wp.array) and not k.startswith(("stash", "scratch")) and k not in derived})
        for k in ("particle_radius", "particle_inv_mass", "particle_inv_inertia", "particle_material", "particle_id", "mesh_omega", "mesh_velocity",
                  "gravity"):
            arrays[f"model.{k}"] = getattr(m, k)
        for k in ("dt", "flags", "rebuild_count", "sort_reverse", "x_at_build", "vertex_world", "vertex_at_build"):
            arrays[f"sim.{k}"] = getattr(self, k)
        return arrays

    def exact_state(self) -> dict:
        """A bit-exact copy of the simulation in its storage order (numpy arrays by name): restoring
        it with `restore_exact_state` on the same device continues bitwise as if never stopped.
        `get_state` is the portable, device-independent form."""
        out = {k: a.numpy().copy() for k, a in self._exact_arrays().items()}
        out["sim.dt_host"] = np.array(self._dt_host)
        return out

    def restore_exact_state(self, d: dict):
        arrays = self._exact_arrays()
        if "contacts.wall_contact_force" not in d:
            # a checkpoint written before the per-bead wall forces existed: they do not carry
            # into the next step, so it still continues exactly; wall_forces() reads zero until then
            d = dict(d, **{"contacts.wall_contact_force": np.zeros(arrays["contacts.wall_contact_force"].shape + (3,), dtype=np.float32)})
        missing = sorted(set(arrays) - set(d))
        if missing:
            raise ConfigError([f"exact state lacks {missing[:5]}: it was written by another model or version"])
        for k, a in arrays.items():
            if tuple(d[k].shape[: a.ndim]) != tuple(a.shape):
                raise ConfigError([f"exact state: {k} has shape {d[k].shape}, the simulation {a.shape} (another model?)"])
            a.assign(d[k])
        self._dt_host = float(d["sim.dt_host"])
        if self.model.mesh_count:
            # near_flag holds the near slot + 1 (since 2026-12-12; before, 1): rebuild it
            self.contacts.near_flag.zero_()
            self._launch("mark_near")
        if self.contacts.pair_once_capable:
            self._reset_pair_once()
            if not self._pair_once:  # a state written with pair_once: its partners' springs are stale (a no-op otherwise)
                self._launch("sync_springs")
        self.check()

    def load_state(self, d: dict):
        """Restore a state from `get_state` (same model: same particles, walls and meshes)."""
        n = self.model.particle_count
        n_state = len(d["particle_x"])
        if n_state > n:
            raise ConfigError([f"state has {n_state} particles, the model only {n}"])
        st, c, m = self.state, self.contacts, self.model
        if n_state < n or len(d["mesh_angle"]) != m.mesh_count:
            d = _extend_state(d, m)
        # back to persistent-id storage order, so the rows below are indexed by id
        self.perm.assign(self._order().astype(np.int32))
        self._permute(self._gathers)
        for name in ("particle_x", "particle_v", "particle_w", "particle_f", "particle_t", "particle_f_ext"):
            getattr(st, name).assign(np.asarray(d[name]))
        st.mesh_angle.assign(np.asarray(d["mesh_angle"], dtype=np.float64))
        st.mesh_offset.assign(np.asarray(d["mesh_offset"], dtype=np.float64).reshape(-1, 3))
        m.mesh_omega.assign(np.asarray(d["mesh_omega"], dtype=np.float64))
        m.mesh_velocity.assign(np.asarray(d["mesh_velocity"], dtype=np.float64).reshape(-1, 3))
        st.time.assign(np.array([d["time"]], dtype=np.float64))
        st.step.assign(np.array([d["step"]], dtype=np.int64))
        self.set_dt(float(d["dt"]))
        M, K = self.config.max_neighbors, self.config.max_mesh_contacts
        pairs = np.asarray(d["pair_ids"], dtype=np.int64).reshape(-1, 2)
        cnt, partner, spring = _rows_by_id(pairs[:, 0], pairs[:, 1], d["pair_spring"], M, n, 0, ERROR_TEXT[1].format(max_neighbors=M))
        c.stash_count.assign(cnt)
        c.stash_partner.assign(partner)
        c.stash_spring.assign(spring)
        ws = np.zeros(c.wall_spring.shape + (3,), dtype=np.float32)
        wids = np.asarray(d["wall_ids"], dtype=np.int64).reshape(-1, 2)
        ws[wids[:, 1], wids[:, 0]] = np.asarray(d["wall_spring"]).reshape(-1, 3)
        c.wall_spring.assign(ws)
        mids = np.asarray(d["mesh_ids"], dtype=np.int64).reshape(-1, 2)
        _, mk, ms = _rows_by_id(mids[:, 0], mids[:, 1], d["mesh_spring"], K, n, -1, ERROR_TEXT[4].format(max_mesh_contacts=K))
        c.mesh_contact_key.assign(mk)
        c.mesh_contact_spring.assign(ms)
        self.flags.zero_()
        self._launch("vertices")
        self._rebuild(from_stash=True)
        # written after the rebuild, in the storage order it chose (the array is not permuted);
        # a state saved before it existed has none: zero until the next step
        wf = np.zeros(c.wall_contact_force.shape + (3,), dtype=np.float32)
        fids = np.asarray(d.get("wall_contact_ids", np.zeros((0, 2))), dtype=np.int64).reshape(-1, 2)
        wf[fids[:, 1], fids[:, 0]] = np.asarray(d.get("wall_contact_force", np.zeros((0, 3)))).reshape(-1, 3)
        c.wall_contact_force.assign(np.ascontiguousarray(wf[:, m.particle_id.numpy()]))
        self.check()

    # ------------------------------------------------------------------ host views (persistent-id order)
    @property
    def step_count(self) -> int:
        return int(self.state.step.numpy()[0])

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.state.time.numpy()[0])

    @property
    def rebuilds(self) -> int:
        """Neighbour-list builds so far (including the initial one)."""
        return int(self.rebuild_count.numpy()[0])

    def _order(self):
        return np.argsort(self.model.particle_id.numpy())

    def _by_id(self, arr):
        return np.asarray(arr.numpy())[self._order()]

    def positions(self) -> np.ndarray:
        """(N, 3) positions [m], float64, row k = particle with persistent id k."""
        return self._by_id(self.state.particle_x)

    def velocities(self) -> np.ndarray:
        return self._by_id(self.state.particle_v).astype(np.float64)

    def angular_velocities(self) -> np.ndarray:
        return self._by_id(self.state.particle_w).astype(np.float64)

    def forces(self) -> np.ndarray:
        """(N, 3) contact forces [N] at the last step (gravity and external forces excluded)."""
        return self._by_id(self.state.particle_f).astype(np.float64)

    def torques(self) -> np.ndarray:
        return self._by_id(self.state.particle_t).astype(np.float64)

    def set_external_forces(self, f):
        """Constant external forces [N], (N, 3) in persistent-id order (or (3,) for all)."""
        n = self.model.particle_count
        f = np.broadcast_to(np.asarray(f, dtype=np.float64), (n, 3))
        self.state.particle_f_ext.assign(f[self.model.particle_id.numpy()].astype(np.float32))

    def mesh_force_torque(self, mesh: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Force [N] on the mesh and torque [N m] about its axis point (pivot + offset), last step."""
        return self.mesh_force.numpy()[mesh].copy(), self.mesh_torque.numpy()[mesh].copy()

    def wall_forces(self) -> np.ndarray:
        """(W, 3) force [N] on each analytic wall, last step."""
        return self._sum_wall_forces()[0]

    def wall_torques(self) -> np.ndarray:
        """(W, 3) torque [N m] about the world origin on each analytic wall, last step."""
        return self._sum_wall_forces()[1]

    def wall_forces_and_torques(self) -> tuple[np.ndarray, np.ndarray]:
        """`wall_forces()` and `wall_torques()` from one summation."""
        return self._sum_wall_forces()

    def _sum_wall_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """The walls' forces [N] and torques [N m] of the last evaluation, summed now from the
        per-bead wall forces (kept out of the step: its atomics cost ~6 % of a step on the H100)."""
        self.wall_force.zero_()
        self.wall_torque.zero_()
        if self.model.wall_count:
            self._launch("wall_sums")
        return self.wall_force.numpy().copy(), self.wall_torque.numpy().copy()

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy [J] (float64 sum on the host)."""
        m = self.model.particle_mass_host
        r = self.model.particle_radius_host
        v = self.velocities()
        w = self.angular_velocities()
        return float(0.5 * np.sum(m * np.sum(v * v, axis=1)) + 0.5 * np.sum(0.4 * m * r * r * np.sum(w * w, axis=1)))

    def mesh_vertices(self, mesh: int = 0) -> np.ndarray:
        """Current world positions [m] of a mesh's vertices."""
        s = self.model.mesh_vertex_start.numpy()
        return self.vertex_world.numpy()[s[mesh] : s[mesh + 1]].copy()

    def neighbor_pairs(self) -> np.ndarray:
        """(P, 2) persistent-id pairs (i < j) in the current Verlet list (diagnostics)."""
        cnt = self.contacts.nbr_count.numpy()
        idx = self.contacts.nbr_index.numpy()
        pid = self.model.particle_id.numpy()
        out = []
        for i in range(len(cnt)):
            for s in range(cnt[i]):
                a, b = pid[i], pid[idx[s, i]]
                if a < b:
                    out.append((a, b))
        return np.array(sorted(out), dtype=np.int64).reshape(-1, 2)


def _rows_by_id(ids, keys, springs, capacity, n, empty, overflow_message):
    """History entries (particle id, key, spring) as per-particle rows: counts (n,), keys
    (capacity, n) filled with `empty`, springs (capacity, n, 3); raises if a row overflows."""
    ids = np.asarray(ids, dtype=np.int64)
    springs = np.asarray(springs, dtype=np.float32).reshape(-1, 3)
    order = np.argsort(ids, kind="stable")
    ids, keys, springs = ids[order], np.asarray(keys)[order], springs[order]
    counts = np.bincount(ids, minlength=n).astype(np.int32)
    if counts.max(initial=0) > capacity:
        raise SimulationError([overflow_message])
    slot = np.arange(len(ids)) - (np.cumsum(counts) - counts)[ids]
    out_keys = np.full((capacity, n), empty, dtype=np.int32)
    out_springs = np.zeros((capacity, n, 3), dtype=np.float32)
    out_keys[slot, ids] = keys
    out_springs[slot, ids] = springs
    return counts, out_keys, out_springs


def _extend_state(d: dict, m: Model) -> dict:
    """A state of the first particles (and meshes) of `m`, padded with the model's initial
    values for the particles and meshes added since (ids are appended, never renumbered)."""
    d = dict(d)
    n_state, n = len(d["particle_x"]), m.particle_count
    init = {"particle_x": m.initial_x, "particle_v": m.initial_v, "particle_w": m.initial_w}
    for name in ("particle_x", "particle_v", "particle_w", "particle_f", "particle_t", "particle_f_ext"):
        full = np.zeros((n, 3), dtype=np.asarray(d[name]).dtype)
        if name in init:
            full[:] = init[name]
        full[:n_state] = d[name]
        d[name] = full
    k = len(d["mesh_angle"])
    if k != m.mesh_count:
        if k > m.mesh_count:
            raise ConfigError([f"state has {k} meshes, the model only {m.mesh_count}"])
        d["mesh_angle"] = np.concatenate([d["mesh_angle"], np.zeros(m.mesh_count - k)])
        d["mesh_offset"] = np.concatenate([np.asarray(d["mesh_offset"]).reshape(-1, 3), np.zeros((m.mesh_count - k, 3))])
        d["mesh_omega"] = np.concatenate([d["mesh_omega"], m.mesh_omega.numpy()[k:]])
        d["mesh_velocity"] = np.concatenate([np.asarray(d["mesh_velocity"]).reshape(-1, 3), m.mesh_velocity.numpy()[k:]])
    return d


def subset_state(d: dict, keep) -> dict:
    """The state restricted to particles `keep` (ids, ascending), renumbered 0..len(keep)-1,
    with the contact history of the removed particles dropped."""
    keep = np.asarray(keep, dtype=np.int64)
    new_id = -np.ones(len(d["particle_x"]), dtype=np.int64)
    new_id[keep] = np.arange(len(keep))
    out = dict(d)
    for name in ("particle_x", "particle_v", "particle_w", "particle_f", "particle_t", "particle_f_ext"):
        out[name] = np.asarray(d[name])[keep]
    pairs = np.asarray(d["pair_ids"]).reshape(-1, 2)
    ok = (new_id[pairs[:, 0]] >= 0) & (new_id[pairs[:, 1]] >= 0)
    out["pair_ids"], out["pair_spring"] = new_id[pairs[ok]], np.asarray(d["pair_spring"])[ok]
    for key, value in (("wall", "wall_spring"), ("mesh", "mesh_spring"), ("wall_contact", "wall_contact_force")):
        if f"{key}_ids" not in d:  # wall_contact_*: absent from states saved before it existed
            continue
        ids = np.asarray(d[f"{key}_ids"]).reshape(-1, 2)
        ok = new_id[ids[:, 0]] >= 0
        out[f"{key}_ids"] = np.column_stack([new_id[ids[ok, 0]], ids[ok, 1]])
        out[value] = np.asarray(d[value])[ok]
    return out
