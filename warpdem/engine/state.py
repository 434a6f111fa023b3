"""What changes in time, apart from the immutable `Model`: the `State` (particles and mesh
pose, in storage order), the `Control` (time step, gravity, mesh motion, pair tables: device
arrays, so a captured CUDA graph replays their current values) and the `Contacts` (neighbour
list and contact history, fixed capacity)."""

from __future__ import annotations

import copy
import math

import numpy as np
import warp as wp

from warpdem.engine.model import Model
from warpdem.errors import ConfigError
from warpdem.kernels import mesh_contacts
from warpdem.kernels.mesh_contacts import MESH_LANES
from warpdem.kernels.pairs import ALL_LIVE_64, vec8f
from warpdem.kernels.types import FLAG_COUNT, PairMaterial, radius_t, vec_v
from warpdem.kernels.walls import ALL_WALLS_LIVE

# the numpy dtypes of the device storage of velocities and spins (per component) and radii
VELOCITY_DTYPE = np.dtype(wp.dtype_to_numpy(vec_v._wp_scalar_type_))
RADIUS_DTYPE = np.dtype(wp.dtype_to_numpy(radius_t))


class State:
    """Time-varying arrays, in storage order (the rebuild re-sorts them along the cell grid;
    particle_id[i] is the persistent id of slot i): positions [m] (float64), velocities [m/s] and
    angular velocities [rad/s] (`kernels.types.vec_v`), contact forces [N] and torques [N m], external forces [N], and
    the storage-order copies of the model's radius [m], inverse mass [1/kg], inverse inertia
    [1/(kg m^2)] and material, and whether each particle is parked (`kernels.insert`); mesh
    rotation angles [rad], translation offsets [m], world vertex positions [m] and the force
    [N] and torque [N m] on each mesh at the last step; time [s], step count, and the flags of
    the step (`kernels.types.Flag`)."""

    def __init__(self, model: Model):
        dev = self.device = model.device
        n = self.particle_count = model.particle_count
        self.particle_x = wp.array(model.initial_x, dtype=wp.vec3d, device=dev)
        self.particle_v = wp.array(model.initial_v.astype(VELOCITY_DTYPE), dtype=vec_v, device=dev)
        self.particle_w = wp.array(model.initial_w.astype(VELOCITY_DTYPE), dtype=vec_v, device=dev)
        self.particle_f = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.particle_t = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.particle_f_ext = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.particle_radius = wp.clone(model.particle_radius)
        self.particle_inv_mass = wp.clone(model.particle_inv_mass)
        self.particle_inv_inertia = wp.clone(model.particle_inv_inertia)
        self.particle_material = wp.clone(model.particle_material)
        self.particle_id = wp.array(np.arange(n, dtype=np.int32), dtype=wp.int32, device=dev)
        # 1: allocated but not yet inserted (kernels.insert): fixed, outside the grid, no contacts
        self.particle_parked = wp.zeros(n, dtype=wp.int32, device=dev)
        self.mesh_angle = wp.zeros(model.mesh_count, dtype=wp.float64, device=dev)
        self.mesh_offset = wp.zeros(model.mesh_count, dtype=wp.vec3d, device=dev)
        self.vertex_world = wp.zeros(model.mesh_vertex_count, dtype=wp.vec3d, device=dev)
        self.mesh_force = wp.zeros(model.mesh_count, dtype=wp.vec3d, device=dev)
        self.mesh_torque = wp.zeros(model.mesh_count, dtype=wp.vec3d, device=dev)
        self.time = wp.zeros(1, dtype=wp.float64, device=dev)
        self.step = wp.zeros(1, dtype=wp.int64, device=dev)
        self.flags = wp.zeros(FLAG_COUNT, dtype=wp.int32, device=dev)

    def per_particle(self) -> list[wp.array]:
        """The arrays that follow their particle when the storage order changes."""
        return [
            self.particle_x,
            self.particle_v,
            self.particle_w,
            self.particle_f,
            self.particle_t,
            self.particle_f_ext,
            self.particle_radius,
            self.particle_inv_mass,
            self.particle_inv_inertia,
            self.particle_material,
            self.particle_id,
            self.particle_parked,
        ]


def pair_tables(materials, device) -> PairMaterial:
    """The device tables of every material pair of a MaterialTable."""
    tables = materials.tables()
    s = PairMaterial()
    s.n_materials = len(materials.materials)
    for k in ("y_eff", "g_eff", "beta", "mu"):
        setattr(s, k, wp.array(np.ascontiguousarray(tables[k]), dtype=float, device=device))
    return s


class Control:
    """The inputs a run may change between steps: the time step dt [s], gravity [m/s2], each
    mesh's angular velocity [rad/s] and velocity [m/s], and the materials with their device
    pair tables (`materials`, a copy of the model's MaterialTable that set_material / set_pair
    change); damping [1/s] and max_overlap_fraction are fixed at construction."""

    def __init__(self, model: Model, dt: float, damping: float, max_overlap_fraction: float):
        dev = model.device
        self.dt = wp.array([float(dt)], dtype=wp.float64, device=dev)
        self.dt_host = float(dt)
        self.gravity = wp.array([wp.vec3d(*model.initial_gravity)], dtype=wp.vec3d, device=dev)
        self.mesh_omega = wp.array(model.initial_mesh_omega, dtype=wp.float64, device=dev)
        self.mesh_velocity = wp.array(model.initial_mesh_velocity.reshape(-1, 3), dtype=wp.vec3d, device=dev)
        self.materials = copy.deepcopy(model.materials)
        self.pairs = pair_tables(self.materials, dev)
        self.damping = float(damping)
        self.max_overlap_fraction = float(max_overlap_fraction)

    def set_dt(self, dt: float):
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigError([f"dt = {dt!r}: must be a positive number of seconds"])
        self.dt_host = float(dt)
        self.dt.fill_(float(dt))

    def set_gravity(self, g):
        g = np.asarray(g, dtype=np.float64).reshape(-1)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ConfigError([f"gravity = {g.tolist()!r}: must be 3 finite numbers [m/s2]"])
        self.gravity.assign(np.asarray([g], dtype=np.float64))

    def set_mesh_motion(self, mesh: int, omega: float | None = None, velocity=None):
        n = self.mesh_omega.shape[0]
        if not 0 <= mesh < n:
            raise ConfigError([f"mesh = {mesh}: allowed range is [0, {n - 1}]"])
        if omega is not None:
            om = self.mesh_omega.numpy()
            om[mesh] = float(omega)
            self.mesh_omega.assign(om)
        if velocity is not None:
            vel = self.mesh_velocity.numpy()
            vel[mesh] = np.asarray(velocity, dtype=np.float64)
            self.mesh_velocity.assign(vel)

    def update_pairs(self):
        """Rewrite the device pair tables from `materials` (after a change of it)."""
        t = self.materials.tables()
        for k in ("y_eff", "g_eff", "beta", "mu"):
            getattr(self.pairs, k).assign(t[k])


class Contacts:
    """Neighbour list and contact history (fixed capacity, allocated once), and what the
    rebuild checks against.

    pair_spring[s, i] is the tangential spring of particle i with its neighbour in slot s,
    in the orientation of the lower persistent id; at a rebuild springs are carried to the
    new slots by the partner's persistent id. With the lower-id walk (`lower_side`, the CPU's)
    only the lower-id side's spring is current, pair_side / pair_mirror say which slots a
    particle evaluates and where its partner keeps it, and pair_recv / pair_out carry the
    records a pair's lower-id particle leaves its partner within a step (force on the lower-id
    particle [N], n x ft [N], overlap [m]). mesh_contact_key/spring[s, i] hold the springs of
    particle i against mesh features (flat face, sharp edge or corner), keyed by feature id;
    wall_spring[w, i] against analytic wall w. wall_contact_force[w, i] is the force [N] of
    wall w on particle i at the last force evaluation (zero where they do not touch).
    pair_live[i] has the bits of particle i's slots whose spring may be non-zero, wall_live[i]
    those of the walls whose spring or force may be: the balanced walk clears only those that
    stopped touching; a rebuild, or a state written from outside, sets every bit.
    x_at_build and vertex_at_build are the positions [m] of the last rebuild."""

    def __init__(self, model: Model, config, lower_side: bool):
        dev = model.device
        n = model.particle_count
        M = config.max_neighbors
        K = config.max_mesh_contacts
        C = config.max_mesh_candidates
        self.lower_side = bool(lower_side)
        self.nbr_count = wp.zeros(n, dtype=wp.int32, device=dev)
        self.nbr_index = wp.zeros((M, n), dtype=wp.int32, device=dev)
        self.pair_spring = wp.zeros((M, n), dtype=wp.vec3, device=dev)
        self.pair_live = wp.full(n, ALL_LIVE_64, dtype=wp.uint64, device=dev)
        self.wall_live = wp.full(n, ALL_WALLS_LIVE, dtype=wp.int32, device=dev)
        Mo, no = (M, n) if self.lower_side else (1, 1)
        self.pair_side = wp.zeros(no, dtype=wp.uint64, device=dev)
        self.pair_mirror = wp.zeros((Mo, no), dtype=wp.int32, device=dev)
        self.pair_recv = wp.zeros(no, dtype=wp.uint64, device=dev)
        self.pair_out = wp.zeros((Mo, no), dtype=vec8f, device=dev)
        self.stash_count = wp.zeros(n, dtype=wp.int32, device=dev)
        self.stash_partner = wp.zeros((M, n), dtype=wp.int32, device=dev)
        self.stash_spring = wp.zeros((M, n), dtype=wp.vec3, device=dev)
        self.wall_spring = wp.zeros((max(model.wall_count, 1), n), dtype=wp.vec3, device=dev)
        # written by every evaluation, so (unlike wall_spring) not permuted at rebuilds: a
        # rebuild inside a step is followed by the evaluation, and load_state writes it after its own
        self.wall_contact_force = wp.zeros((max(model.wall_count, 1), n), dtype=wp.vec3, device=dev)
        self.mesh_contact_key = wp.full((K, n), -1, dtype=wp.int32, device=dev)
        self.mesh_contact_spring = wp.zeros((K, n), dtype=wp.vec3, device=dev)
        cap = (config.max_near_mesh_particles or n) if model.mesh_count > 0 else 1
        self.near_capacity = cap
        self.near_count = wp.zeros(1, dtype=wp.int32, device=dev)
        self.near_particle = wp.zeros(cap, dtype=wp.int32, device=dev)
        self.near_ntris = wp.zeros(cap, dtype=wp.int32, device=dev)
        self.near_tris = wp.zeros((C, cap), dtype=wp.int32, device=dev)
        # bit j of row l: candidate l + j MESH_LANES touches and owns its contact (mesh_touching;
        # a placeholder where the candidates are tested by mesh_forces itself)
        lanes = (MESH_LANES, cap) if mesh_contacts.candidates_flagged(dev.is_cuda) else (1, 1)
        self.scratch_touching = wp.zeros(lanes, dtype=wp.int32, device=dev)
        self.near_flag = wp.zeros(n, dtype=wp.int32, device=dev)  # the near slot + 1; 0: not near a mesh
        self.scratch_key = wp.zeros((K, cap), dtype=wp.int32, device=dev)
        self.scratch_point = wp.zeros((K, cap), dtype=wp.vec3d, device=dev)
        self.scratch_tri = wp.zeros((K, cap), dtype=wp.int32, device=dev)
        self.scratch_spring = wp.zeros((K, cap), dtype=wp.vec3, device=dev)
        # mesh force [N] and torque [N m] of each near slot, added to f by integrate_end
        self.scratch_mesh_f = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.scratch_mesh_t = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self.x_at_build = wp.zeros(n, dtype=wp.vec3d, device=dev)
        self.vertex_at_build = wp.zeros(model.mesh_vertex_count, dtype=wp.vec3d, device=dev)
        self.rebuild_count = wp.zeros(1, dtype=wp.int32, device=dev)
        self.sort_reverse = wp.zeros(1, dtype=wp.int32, device=dev)

    def per_particle(self) -> list[wp.array]:
        """The (slot, particle) tables that follow their particle when the storage order changes."""
        return [self.wall_spring, self.mesh_contact_key, self.mesh_contact_spring]

    def stash(self) -> list[wp.array]:
        return [self.stash_count, self.stash_partner, self.stash_spring]
