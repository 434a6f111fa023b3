"""Coarse graining of DEM snapshots (docs/physics.md, section 5): contact stress, volume fraction, pressure
and kinetic stress on a grid, with a top-hat averaging sphere of radius R.

    from warpdem.analysis.coarse import Grid, coarse_grain, from_snapshot
    with h5py.File("run.h5") as h:
        x, r, contacts, meta = from_snapshot(h["snapshots/3"])
    grid = Grid((-0.02, -0.02, 0.0), (0.02, 0.02, 0.04), (10, 10, 40))
    cg = coarse_grain(x, r, contacts, grid, R=2 * 2e-3, container=dict(radius=0.02),
                      stirrer=dict(vertices=meta["stirrer_vertices"], triangles=meta["stirrer_triangles"]))
    cg["stress"]            # (P, 3, 3) [Pa], compressive positive
    cg["valid"]             # False where the averaging sphere leaves the container or meets the stirrer

Conventions (docs/scenarios.md): contacts["force"] is the force on id_i from its partner [N],
contacts["branch"] runs from the partner's centre (kind 0) or the contact point (kinds 1, 2)
to the centre of id_i [m]. Each contact's segment runs from x_i - b to x_i.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from warpdem.kernels import coarse as _k
from warpdem.stirring.mesh_checks import clear_of_mesh, mesh_winding_number

__all__ = [
    "Grid",
    "coarse_grain",
    "contact_stress",
    "volume_fraction",
    "kinetic_stress",
    "principal_stresses",
    "rotate_to_frame",
    "rotation_z",
    "from_snapshot",
    "validity_mask",
    "mesh_winding_number",
]


class Grid:
    """Cell-centred points of an nx x ny x nz lattice over the box (lo, hi) [m].

    `points` is (P, 3) float64 in C order of (ix, iy, iz), so `values.reshape(grid.shape + ...)`
    gives arrays indexed [ix, iy, iz]. `axes` are the three 1D coordinate arrays, `cell` the
    spacing [m] and `cell_volume` [m^3]."""

    def __init__(self, lo, hi, shape):
        self.lo = np.asarray(lo, dtype=np.float64).reshape(3)
        self.hi = np.asarray(hi, dtype=np.float64).reshape(3)
        self.shape = tuple(int(n) for n in shape)
        if len(self.shape) != 3 or min(self.shape) < 1:
            raise ValueError(f"shape {shape!r}: three positive counts")
        if np.any(self.hi < self.lo):
            raise ValueError(f"box lo={lo!r}, hi={hi!r}: hi must be >= lo")
        self.cell = (self.hi - self.lo) / np.asarray(self.shape, dtype=np.float64)
        self.axes = tuple(self.lo[k] + (np.arange(self.shape[k]) + 0.5) * self.cell[k] for k in range(3))
        g = np.meshgrid(*self.axes, indexing="ij")
        self.points = np.stack([a.ravel() for a in g], axis=1)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def cell_volume(self) -> float:
        return float(np.prod(self.cell))

    def reshape(self, values: np.ndarray) -> np.ndarray:
        """(P, ...) -> (nx, ny, nz, ...)."""
        values = np.asarray(values)
        return values.reshape(self.shape + values.shape[1:])

    def __repr__(self):
        return f"Grid(lo={self.lo.tolist()}, hi={self.hi.tolist()}, shape={self.shape})"


def _points(grid) -> np.ndarray:
    p = grid.points if isinstance(grid, Grid) else grid
    p = np.ascontiguousarray(np.asarray(p, dtype=np.float64).reshape(-1, 3))
    return p


def _vec(a, device):
    return wp.array(np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape(-1, 3)), dtype=wp.vec3d, device=device)


def _f64(a, device):
    return wp.array(np.ascontiguousarray(np.asarray(a, dtype=np.float64).ravel()), dtype=wp.float64, device=device)


# ---------------------------------------------------------------------------------- fields


def contact_stress(positions, contacts, grid, R, device="cpu") -> np.ndarray:
    """Contact stress (P, 3, 3) [Pa] at the grid points (Grid or (P, 3) array), compressive
    positive: sigma = (1/V_R) sum_c f_c (outer) b_c W_c, W_c the fraction of the segment
    x_i - b -> x_i inside the sphere of radius R [m]. sigma[p, a, b] = sum f_a b_b W / V_R."""
    pts = _points(grid)
    x = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    ids = np.asarray(contacts["id_i"], dtype=np.int64).ravel()
    force = np.asarray(contacts["force"], dtype=np.float64).reshape(-1, 3)
    branch = np.asarray(contacts["branch"], dtype=np.float64).reshape(-1, 3)
    if not (len(ids) == len(force) == len(branch)):
        raise ValueError("contacts: id_i, force and branch must have the same length")
    out = wp.zeros(len(pts), dtype=wp.mat33d, device=device)
    if len(pts) and len(ids):
        wp.launch(
            _k.contact_stress_grid,
            dim=len(pts),
            inputs=[_vec(pts, device), _vec(x[ids], device), _vec(branch, device), _vec(force, device), float(R), out],
            device=device,
        )
    return out.numpy().reshape(-1, 3, 3)


def volume_fraction(positions, radius, grid, R, device="cpu") -> np.ndarray:
    """phi (P,) = sum_i V_lens(r_i, R, |x_i - x|) / V_R."""
    pts = _points(grid)
    x = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(x),))
    out = wp.zeros(len(pts), dtype=wp.float64, device=device)
    if len(pts) and len(x):
        wp.launch(
            _k.volume_fraction_grid,
            dim=len(pts),
            inputs=[_vec(pts, device), _vec(x, device), _f64(r, device), float(R), out],
            device=device,
        )
    return out.numpy()


def kinetic_stress(positions, radius, velocities, mass, grid, R, device="cpu"):
    """Kinetic stress (P, 3, 3) [Pa] = (1/V_R) sum_i m_i w_i v'_i v'_i with v' = v - u(x),
    w_i the fraction of bead i's volume inside the sphere, and the local mean velocity u (P, 3)
    (mass-weighted with the same w). Returns (stress, u)."""
    pts = _points(grid)
    x = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(x),))
    m = np.broadcast_to(np.asarray(mass, dtype=np.float64), (len(x),))
    s = wp.zeros(len(pts), dtype=wp.mat33d, device=device)
    u = wp.zeros(len(pts), dtype=wp.vec3d, device=device)
    if len(pts) and len(x):
        wp.launch(
            _k.kinetic_stress_grid,
            dim=len(pts),
            inputs=[
                _vec(pts, device),
                _vec(x, device),
                _f64(r, device),
                _vec(velocities, device),
                _f64(m, device),
                float(R),
                u,
                s,
            ],
            device=device,
        )
    return s.numpy().reshape(-1, 3, 3), u.numpy().reshape(-1, 3)


def coarse_grain(
    positions, radius, contacts, grid, R, device="cpu", container=None, stirrer=None, velocities=None, mass=None
) -> dict:
    """Coarse-grained fields at the points of `grid` (a Grid or a (P, 3) array) with an
    averaging sphere of radius R [m].

    contacts: dict with id_i, force (on id_i, N) and branch (to the centre of id_i, m), as in a
    snapshot (kind and id_j are not needed: every kind's segment runs from x_i - b to x_i).
    container: dict(radius=..., floor=0.0, top=None): vertical cylinder about the z axis.
    stirrer: dict(vertices=(V, 3), triangles=(T, 3)) in world coordinates.
    velocities and mass (per bead, or one number): also return the kinetic stress.

    Returns "stress" (P, 3, 3) [Pa], "volume_fraction" (P,), "pressure" = tr(sigma)/3 (P,) [Pa],
    "valid" (P,) bool (False where the sphere leaves the container or comes within R of the
    stirrer's surface or its centre lies inside the stirrer: those values are computed all the
    same, but are biased low), and with velocities and mass "kinetic_stress" (P, 3, 3) [Pa] and
    "mean_velocity" (P, 3) [m/s]."""
    R = float(R)
    if not (R > 0 and math.isfinite(R)):
        raise ValueError(f"R = {R!r}: a positive length in metres")
    pts = _points(grid)
    sigma = contact_stress(positions, contacts, pts, R, device)
    out = {
        "stress": sigma,
        "volume_fraction": volume_fraction(positions, radius, pts, R, device),
        "pressure": np.trace(sigma, axis1=1, axis2=2) / 3.0,
        "valid": validity_mask(pts, R, container=container, stirrer=stirrer),
    }
    if velocities is not None:
        if mass is None:
            raise ValueError("the kinetic stress needs the bead masses")
        out["kinetic_stress"], out["mean_velocity"] = kinetic_stress(positions, radius, velocities, mass, pts, R, device)
    return out


# ---------------------------------------------------------------------------------- validity


def validity_mask(points, R, container=None, stirrer=None) -> np.ndarray:
    """True where the averaging sphere of radius R [m] around each point lies inside the container
    (vertical cylinder about z: radius, floor, optional top) and keeps at least R from the
    stirrer's surface, its centre outside the stirrer (generalised winding number: a closed
    mesh's inside, and what a mesh with holes encloses)."""
    pts = _points(points)
    ok = np.ones(len(pts), dtype=bool)
    if container is not None:
        rc = float(container["radius"])
        floor = float(container.get("floor", 0.0) or 0.0)
        top = container.get("top", None)
        ok &= np.hypot(pts[:, 0], pts[:, 1]) + R <= rc
        ok &= pts[:, 2] - R >= floor
        if top is not None:
            ok &= pts[:, 2] + R <= float(top)
    if stirrer is not None:
        v = np.asarray(stirrer["vertices"], dtype=np.float64).reshape(-1, 3)
        t = np.asarray(stirrer["triangles"], dtype=np.int64).reshape(-1, 3)
        ok &= clear_of_mesh(pts, v, t, R)
    return ok


# ---------------------------------------------------------------------------------- tensors


def principal_stresses(stress):
    """Eigenvalues (P, 3), descending, and eigenvectors (P, 3, 3) as columns, of the symmetric
    part of each stress tensor (P, 3, 3) (or a single (3, 3))."""
    s = np.asarray(stress, dtype=np.float64)
    single = s.ndim == 2
    s = s.reshape(-1, 3, 3)
    w, v = np.linalg.eigh(0.5 * (s + np.swapaxes(s, 1, 2)))
    w, v = w[:, ::-1], v[:, :, ::-1]
    if single:
        return w[0], v[0]
    return w, v


def rotation_z(angle) -> np.ndarray:
    """Rotation matrix by `angle` [rad] about z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_to_frame(points, tensors, angle, axis_point=(0.0, 0.0, 0.0)):
    """Points and tensors in the frame rotating with the stirrer (docs/physics.md, section 5):
    x' = Q^T (x - x_axis), sigma' = Q^T sigma Q, Q the rotation by `angle` [rad] about the
    vertical axis through axis_point. tensors may be None. Returns (points', tensors')."""
    Q = rotation_z(float(angle))
    x = np.asarray(points, dtype=np.float64)
    xp = (x.reshape(-1, 3) - np.asarray(axis_point, dtype=np.float64).reshape(1, 3)) @ Q  # rows: (Q^T y)^T = y^T Q
    xp = xp.reshape(x.shape)
    if tensors is None:
        return xp, None
    s = np.asarray(tensors, dtype=np.float64)
    sp = np.einsum("ji,...jk,kl->...il", Q, s, Q)
    return xp, sp


# ---------------------------------------------------------------------------------- snapshots


def from_snapshot(h5_group):
    """Read one snapshot group (`h5["snapshots/<n>"]`, docs/scenarios.md). Returns
    (positions (N, 3) float64, radius (N,) float64, contacts dict(kind, id_i, id_j, force,
    branch) with float64 force and branch, meta dict: the group's attributes (time, step,
    turns, mesh_angle) and, when present, velocities, angular_velocities, stirrer_vertices,
    stirrer_triangles)."""
    import h5py  # noqa: F401, PLC0415  (optional dependency: only needed here)

    g = h5_group
    positions = np.asarray(g["positions"][()], dtype=np.float64)
    radius = np.asarray(g["radius"][()], dtype=np.float64)
    c = g["contacts"]
    contacts = {
        "kind": np.asarray(c["kind"][()], dtype=np.int32),
        "id_i": np.asarray(c["id_i"][()], dtype=np.int64),
        "id_j": np.asarray(c["id_j"][()], dtype=np.int64),
        "force": np.asarray(c["force"][()], dtype=np.float64).reshape(-1, 3),
        "branch": np.asarray(c["branch"][()], dtype=np.float64).reshape(-1, 3),
    }
    meta = {k: (v.item() if hasattr(v, "item") else v) for k, v in g.attrs.items()}
    for k in ("velocities", "angular_velocities", "stirrer_vertices", "stirrer_triangles"):
        if k in g:
            meta[k] = g[k][()]
    return positions, radius, contacts, meta
