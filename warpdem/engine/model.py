"""Model building: particles, analytic walls and triangle meshes, packed into device arrays.

    mats = MaterialTable(); glass = mats.add(Material("glass", 1.5e9, 0.45, 2500.0))
    mats.set_pair(glass, glass, e=0.6, mu=0.5)
    b = ModelBuilder(mats)
    b.add_particle((0, 0, 0.01), radius=0.75e-3, material=glass)
    b.add_plane((0, 0, 0), (0, 0, 1), material=glass)
    model = b.finalize("cpu")

The `Model` holds what does not change in time (radius, mass, material, mesh geometry in its
reference pose, wall geometry) and the initial values of what does (positions, velocities,
gravity, mesh motion); it is not changed after `finalize()`. Per-particle arrays are in
persistent-id order (the id `add_particle` returned); the simulation's `State` keeps the
storage-order copies it re-sorts along the cell grid.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import warp as wp

from warpdem.engine.materials import STANDARD_GRAVITY, MaterialTable
from warpdem.engine.mesh import TriMesh
from warpdem.errors import ConfigError
from warpdem.kernels.types import WallKind, radius_t


@dataclass
class _Wall:
    kind: int
    point: np.ndarray
    axis: np.ndarray
    radius: float
    material: int


@dataclass
class _Mesh:
    mesh: TriMesh
    material: int
    pivot: np.ndarray
    axis: np.ndarray
    omega: float
    velocity: np.ndarray


class ModelBuilder:
    """Collects particles, walls and meshes on the host, validates them, and builds a `Model`."""

    def __init__(self, materials: MaterialTable, gravity=(0.0, 0.0, -STANDARD_GRAVITY)):
        self.materials = materials
        self.gravity = tuple(float(g) for g in gravity)
        self._x: list[np.ndarray] = []
        self._v: list[np.ndarray] = []
        self._w: list[np.ndarray] = []
        self._r: list[np.ndarray] = []
        self._mat: list[np.ndarray] = []
        self._fixed: list[np.ndarray] = []
        self.walls: list[_Wall] = []
        self.meshes: list[_Mesh] = []

    @property
    def particle_count(self) -> int:
        return int(sum(len(a) for a in self._x))

    def add_particles(self, x, radius, material, v=None, w=None, fixed=False) -> np.ndarray:
        """Add spheres at positions x (N, 3) [m] with radius [m] (scalar or (N,)), velocity v
        [m/s] and angular velocity w [rad/s]. Returns their persistent ids."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        n = len(x)
        mid = self.materials.index(material)
        if self.materials.materials[mid].density is None:
            raise ConfigError([f"material '{self.materials.materials[mid].name}' has no density; particles need one [kg/m3]"])
        r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,)).copy()
        problems = []
        if np.any(~np.isfinite(x)):
            problems.append("particle positions must be finite [m]")
        if np.any(~(r > 0)) or np.any(~np.isfinite(r)):
            problems.append(f"particle radius = {r[~(r > 0)][:3].tolist()}: must be > 0 [m]")
        if problems:
            raise ConfigError(problems)
        first = self.particle_count
        self._x.append(x)
        self._r.append(r)
        self._v.append(np.zeros((n, 3)) if v is None else np.broadcast_to(np.asarray(v, dtype=np.float64), (n, 3)).copy())
        self._w.append(np.zeros((n, 3)) if w is None else np.broadcast_to(np.asarray(w, dtype=np.float64), (n, 3)).copy())
        self._mat.append(np.full(n, mid, dtype=np.int32))
        self._fixed.append(np.broadcast_to(np.asarray(fixed, dtype=bool), (n,)).copy())
        return np.arange(first, first + n)

    def add_particle(self, x, radius, material, v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), fixed=False) -> int:
        return int(self.add_particles([x], radius, material, [v], [w], fixed)[0])

    def add_plane(self, point, normal, material) -> int:
        """Infinite plane through `point` [m]; particles live on the side `normal` points to."""
        n = np.asarray(normal, dtype=np.float64)
        if not np.linalg.norm(n) > 0:
            raise ConfigError([f"plane normal = {list(normal)}: must be a non-zero vector"])
        self.walls.append(
            _Wall(WallKind.PLANE, np.asarray(point, dtype=np.float64), n / np.linalg.norm(n), 0.0, self.materials.index(material))
        )
        return len(self.walls) - 1

    def add_cylinder_wall(self, point, axis, radius, material, inside=True) -> int:
        """Infinite cylinder of `radius` [m] about `axis` through `point`; particles inside it
        (a container wall) or outside it (a post)."""
        a = np.asarray(axis, dtype=np.float64)
        if not np.linalg.norm(a) > 0 or not radius > 0:
            raise ConfigError([f"cylinder wall: axis = {list(axis)} must be non-zero and radius = {radius} > 0 [m]"])
        kind = WallKind.CYLINDER_INSIDE if inside else WallKind.CYLINDER_OUTSIDE
        self.walls.append(
            _Wall(kind, np.asarray(point, dtype=np.float64), a / np.linalg.norm(a), float(radius), self.materials.index(material))
        )
        return len(self.walls) - 1

    def add_mesh(
        self, mesh: TriMesh, material, pivot=None, axis=(0.0, 0.0, 1.0), omega: float = 0.0, velocity=(0.0, 0.0, 0.0)
    ) -> int:
        """Add a triangle mesh moving rigidly: rotation at `omega` [rad/s] about `axis` through
        `pivot` [m] (default: the vertex centroid), plus translation at `velocity` [m/s].
        omega and velocity can be changed during the run (`Simulation.set_mesh_motion`)."""
        a = np.asarray(axis, dtype=np.float64)
        if not np.linalg.norm(a) > 0:
            raise ConfigError([f"mesh '{mesh.name}' axis = {list(axis)}: must be a non-zero vector"])
        p = mesh.vertices.mean(axis=0) if pivot is None else np.asarray(pivot, dtype=np.float64)
        self.meshes.append(
            _Mesh(
                mesh,
                self.materials.index(material),
                p,
                a / np.linalg.norm(a),
                float(omega),
                np.asarray(velocity, dtype=np.float64),
            )
        )
        return len(self.meshes) - 1

    def finalize(self, device=None) -> "Model":
        if self.particle_count == 0:
            raise ConfigError(["the model has no particles"])
        used = set()
        mat = np.concatenate(self._mat)
        pmats = np.unique(mat)
        for a in pmats:
            for b in pmats:
                used.add((int(a), int(b)))
            for wl in self.walls:
                used.add((int(a), wl.material))
            for m in self.meshes:
                used.add((int(a), m.material))
        self.materials.check(sorted(used))
        return Model(self, device)


def _arr(a, dtype, device):
    return wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)


class Model:
    """Static device arrays (SI units), per particle in persistent-id order. Built by
    `ModelBuilder.finalize`; `materials` is a copy of the MaterialTable it was built with (a
    simulation's changes go to its Control's copy)."""

    def __init__(self, b: ModelBuilder, device=None):
        device = wp.get_device(device)
        self.device = device
        self.materials = copy.deepcopy(b.materials)
        self.initial_gravity = np.array(b.gravity, dtype=np.float64)  # [m/s2]; Control.gravity follows it
        x = np.concatenate(b._x)
        r = np.concatenate(b._r)
        mat = np.concatenate(b._mat)
        fixed = np.concatenate(b._fixed)
        n = len(x)
        self.particle_count = n
        dens = np.array([m.density for m in b.materials.materials], dtype=object)[mat].astype(np.float64)
        mass = dens * 4.0 / 3.0 * np.pi * r**3
        inertia = 0.4 * mass * r**2
        inv_mass = np.where(fixed, 0.0, 1.0 / mass)
        inv_inertia = np.where(fixed, 0.0, 1.0 / inertia)
        self.initial_x = x
        self.initial_v = np.concatenate(b._v)
        self.initial_w = np.concatenate(b._w)
        self.particle_mass_host = mass  # by persistent id [kg]
        self.particle_radius_host = r  # by persistent id [m]
        self.particle_radius = _arr(r.astype(wp.dtype_to_numpy(radius_t)), radius_t, device)
        self.particle_inv_mass = _arr(inv_mass.astype(np.float32), float, device)
        self.particle_inv_inertia = _arr(inv_inertia.astype(np.float32), float, device)
        self.particle_material = _arr(mat, wp.int32, device)

        walls = b.walls
        self.wall_count = len(walls)
        self.wall_kind = _arr(np.array([w.kind for w in walls], dtype=np.int32), wp.int32, device)
        self.wall_point = _arr(np.array([w.point for w in walls], dtype=np.float64).reshape(-1, 3), wp.vec3d, device)
        self.wall_axis = _arr(np.array([w.axis for w in walls], dtype=np.float64).reshape(-1, 3), wp.vec3d, device)
        self.wall_radius = _arr(np.array([w.radius for w in walls], dtype=np.float64), wp.float64, device)
        self.wall_material = _arr(np.array([w.material for w in walls], dtype=np.int32), wp.int32, device)
        self.walls_host = walls

        self._pack_meshes(b.meshes, device)
        for a in (
            self.initial_x,
            self.initial_v,
            self.initial_w,
            self.particle_mass_host,
            self.particle_radius_host,
            self.initial_gravity,
            self.initial_mesh_omega,
            self.initial_mesh_velocity,
        ):
            a.setflags(write=False)  # the host copies are as immutable as the device arrays

    def _pack_meshes(self, meshes: list[_Mesh], device):
        self.mesh_count = len(meshes)
        self.meshes_host = meshes
        verts, tris, tri_edges, edge_tris, edge_group, tri_group, vertex_group = [], [], [], [], [], [], []
        vstart, tstart, vt_start, vt_list, vmesh, tmesh = [0], [0], [0], [], [], []
        n_groups = 0
        n_edges = 0
        for m_id, m in enumerate(meshes):
            topo = m.mesh.topology()
            nv, nt = len(m.mesh.vertices), len(m.mesh.triangles)
            v0, t0 = vstart[-1], tstart[-1]
            verts.append(m.mesh.vertices)
            tris.append(m.mesh.triangles + v0)
            tri_edges.append(topo["tri_edges"] + n_edges)
            et = topo["edge_tris"].copy()
            et[et >= 0] += t0
            edge_tris.append(et)
            g = topo["edge_group"].copy()
            g[g >= 0] += n_groups
            edge_group.append(g)
            tri_group.append(topo["tri_group"] + n_groups)
            vg = topo["vertex_group"].copy()
            vg[vg >= 0] += n_groups
            vertex_group.append(vg)
            vt_start.extend((topo["vertex_tri_start"][1:] + vt_start[-1]).tolist())
            vt_list.append(topo["vertex_tris"] + t0)
            vmesh.append(np.full(nv, m_id, dtype=np.int32))
            tmesh.append(np.full(nt, m_id, dtype=np.int32))
            vstart.append(v0 + nv)
            tstart.append(t0 + nt)
            n_groups += topo["n_groups"]
            n_edges += len(topo["edge_tris"])

        def cat(parts, dtype, shape):
            return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype=dtype)

        self.mesh_vertex_count = vstart[-1]
        self.mesh_tri_count = tstart[-1]
        self.mesh_group_count = n_groups
        self.vertex_local = _arr(cat(verts, np.float64, (0, 3)), wp.vec3d, device)
        self.vertex_mesh = _arr(cat(vmesh, np.int32, (0,)), wp.int32, device)
        self.tri_indices = _arr(cat(tris, np.int32, (0, 3)), wp.vec3i, device)
        self.tri_mesh = _arr(cat(tmesh, np.int32, (0,)), wp.int32, device)
        self.tri_edges = _arr(cat(tri_edges, np.int32, (0, 3)), wp.vec3i, device)
        self.tri_group = _arr(cat(tri_group, np.int32, (0,)), wp.int32, device)
        self.edge_tris = _arr(cat(edge_tris, np.int32, (0, 2)), wp.vec2i, device)
        self.edge_group = _arr(cat(edge_group, np.int32, (0,)), wp.int32, device)
        self.vertex_group = _arr(cat(vertex_group, np.int32, (0,)), wp.int32, device)
        self.vertex_tri_start = _arr(np.array(vt_start, dtype=np.int32), wp.int32, device)
        self.vertex_tris = _arr(cat(vt_list, np.int32, (0,)), wp.int32, device)
        self.mesh_vertex_start = _arr(np.array(vstart, dtype=np.int32), wp.int32, device)
        self.mesh_tri_start = _arr(np.array(tstart, dtype=np.int32), wp.int32, device)
        self.mesh_material = _arr(np.array([m.material for m in meshes], dtype=np.int32), wp.int32, device)
        self.mesh_pivot = _arr(np.array([m.pivot for m in meshes], dtype=np.float64).reshape(-1, 3), wp.vec3d, device)
        self.mesh_axis = _arr(np.array([m.axis for m in meshes], dtype=np.float64).reshape(-1, 3), wp.vec3d, device)
        # the initial motion [rad/s], [m/s]; Control.mesh_omega / mesh_velocity follow it
        self.initial_mesh_omega = np.array([m.omega for m in meshes], dtype=np.float64)
        self.initial_mesh_velocity = np.array([m.velocity for m in meshes], dtype=np.float64).reshape(-1, 3)
