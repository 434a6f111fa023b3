"""VTK XML files for ParaView, written with pyvista: particles and triangle meshes as PolyData
(.vtp), fields on a regular grid as ImageData (.vti).

Units are SI throughout: positions, vertices and radii in metres, velocities in m/s, angular
velocities in rad/s. Coordinates are stored as Float64 (large domains keep their precision),
other floats as Float32 (fields on a grid: Float64), integers as Int32/Int64 by input width,
booleans as UInt8. pyvista is optional: it is imported by the writers only, so the runner
imports this module without it.
"""

from __future__ import annotations

import os

import numpy as np

__all__ = ["available", "write_particles_vtp", "write_mesh_vtp", "write_image_vti"]

_RESERVED_PARTICLE_NAMES = ("radius", "velocity", "angular_velocity", "id")


def available() -> bool:
    """Whether the writers can run here (pyvista imports)."""
    try:
        _pyvista()
    except ModuleNotFoundError:
        return False
    return True


def _pyvista():
    try:
        import pyvista  # noqa: PLC0415  optional dependency: only the VTK writers need it
    except ImportError as e:
        raise ModuleNotFoundError("writing VTK files needs pyvista: pip install pyvista (or warpdem[viz])") from e
    return pyvista


def _stored(values, what, floats="f32"):
    """values as the array stored in the file: floats as Float32 (floats="f32") or Float64,
    booleans as UInt8, integers kept at 32 or 64 bits."""
    arr = np.asarray(values)
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"{what}: expected a numeric array, got dtype {arr.dtype}")
    if arr.dtype.kind == "f":
        return np.ascontiguousarray(arr, dtype=np.float32 if floats == "f32" else np.float64)
    if arr.dtype.kind == "b":
        return np.ascontiguousarray(arr, dtype=np.uint8)
    wide = arr.dtype.itemsize > 4
    if arr.dtype.kind == "i":
        return np.ascontiguousarray(arr, dtype=np.int64 if wide else np.int32)
    return np.ascontiguousarray(arr, dtype=np.uint64 if wide else np.uint32)


def _check_shape(arr, what, n, vector_ok=True):
    """Accept (n,) or (n, 3); anything else is a ValueError naming the argument and shapes."""
    shape = np.shape(arr)
    if shape == (n,) or (vector_ok and shape == (n, 3)):
        return
    expected = f"({n},) or ({n}, 3)" if vector_ok else f"({n},)"
    raise ValueError(f"{what}: expected shape {expected}, got {shape}")


def _check_name(name, what):
    if not isinstance(name, str) or not name:
        raise ValueError(f"{what}: array names must be non-empty strings, got {name!r}")


def _save_atomic(data, path):
    """Save through a temporary file beside `path` and rename it, so that a reader (ParaView
    watching a series, a crashed run) never sees a half-written file."""
    path = os.fspath(path)
    head, ext = os.path.splitext(path)
    tmp = f"{head}.tmp{ext}"
    try:
        data.save(tmp, binary=True)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise


def write_particles_vtp(path, positions, radius, velocity=None, angular_velocity=None, ids=None, point_data=None):
    """Write spheres as a point cloud (one VTK vertex cell per particle) to a .vtp file.

    positions: (N, 3) [m], stored as Float64. radius: (N,) [m]. velocity: (N, 3) [m/s].
    angular_velocity: (N, 3) [rad/s]. ids: (N,) integers. point_data: extra name -> (N,) or
    (N, 3) arrays. PointData arrays are named "radius", "velocity", "angular_velocity", "id"
    and the point_data keys; radius is the active scalar and velocity the active vector, the
    defaults of ParaView's Glyph filter.

    In ParaView, points show as pixels by default; to see spheres, use the "Point Gaussian"
    representation (Shader Preset "Sphere", "Scale By Array" = radius with "Use Scale
    Function" off so the value is the radius), or a Glyph filter (Sphere glyph, Scale Array =
    radius, Scale Factor 2 since the default sphere glyph has radius 0.5, Glyph Mode "All
    Points").

    Raises ValueError on a shape mismatch, naming the argument and the shapes.
    """
    pos = np.asarray(positions)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions: expected shape (N, 3), got {pos.shape}")
    n = pos.shape[0]
    _check_shape(radius, "radius", n, vector_ok=False)
    for what, values in (("velocity", velocity), ("angular_velocity", angular_velocity)):
        if values is not None and np.shape(values) != (n, 3):
            raise ValueError(f"{what}: expected shape ({n}, 3) to match positions {pos.shape}, got {np.shape(values)}")
    if ids is not None:
        _check_shape(ids, "ids", n, vector_ok=False)
        if np.asarray(ids).dtype.kind not in "iu":
            raise ValueError(f"ids: expected an integer array, got dtype {np.asarray(ids).dtype}")
    extras = dict(point_data or {})
    for name, values in extras.items():
        _check_name(name, "point_data")
        if name in _RESERVED_PARTICLE_NAMES:
            raise ValueError(f"point_data[{name!r}]: name is reserved for the {name} argument")
        _check_shape(values, f"point_data[{name!r}]", n)
    arrays = {"radius": _stored(radius, "radius")}
    if velocity is not None:
        arrays["velocity"] = _stored(velocity, "velocity")
    if angular_velocity is not None:
        arrays["angular_velocity"] = _stored(angular_velocity, "angular_velocity")
    if ids is not None:
        arrays["id"] = _stored(ids, "ids")
    for name, values in extras.items():
        arrays[name] = _stored(values, f"point_data[{name!r}]")

    pv = _pyvista()
    cloud = pv.PolyData(np.ascontiguousarray(pos, dtype=np.float64))  # one vertex cell per point
    for name, arr in arrays.items():
        cloud.point_data[name] = arr
    if n:
        cloud.set_active_scalars("radius")
        if velocity is not None:
            cloud.set_active_vectors("velocity")
    _save_atomic(cloud, path)


def write_mesh_vtp(path, vertices, triangles, cell_data=None):
    """Write a triangle mesh to a .vtp file.

    vertices: (V, 3) [m], stored as Float64. triangles: (T, 3) integer vertex indices in
    [0, V). cell_data: name -> (T,) or (T, 3) arrays (e.g. per-triangle force [N] or
    pressure [Pa]).

    Raises ValueError on a shape mismatch or an out-of-range vertex index.
    """
    verts = np.asarray(vertices)
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise ValueError(f"vertices: expected shape (V, 3), got {verts.shape}")
    tris = np.asarray(triangles)
    if tris.ndim != 2 or tris.shape[1] != 3:
        raise ValueError(f"triangles: expected shape (T, 3), got {tris.shape}")
    if tris.dtype.kind not in "iu":
        raise ValueError(f"triangles: expected an integer array, got dtype {tris.dtype}")
    nv, nt = verts.shape[0], tris.shape[0]
    # an out-of-range index makes VTK readers read past the point array (ParaView can crash)
    if nt and (tris.min() < 0 or tris.max() >= nv):
        raise ValueError(f"triangles: vertex indices must lie in [0, {nv}), got [{tris.min()}, {tris.max()}]")
    extras = dict(cell_data or {})
    for name, values in extras.items():
        _check_name(name, "cell_data")
        _check_shape(values, f"cell_data[{name!r}]", nt)
    arrays = {name: _stored(values, f"cell_data[{name!r}]") for name, values in extras.items()}

    pv = _pyvista()
    faces = np.column_stack([np.full(nt, 3, dtype=np.int64), tris.astype(np.int64)]).ravel()
    mesh = pv.PolyData(np.ascontiguousarray(verts, dtype=np.float64), faces=faces)
    for name, arr in arrays.items():
        mesh.cell_data[name] = arr
    _save_atomic(mesh, path)


def write_image_vti(path, origin, spacing, shape, point_data):
    """Write fields on a regular grid as VTK ImageData (.vti) for ParaView.

    origin: (3,) position of the first point [m]; spacing: (3,) point spacing [m];
    shape: (nx, ny, nz); point_data: name -> array of shape (nx, ny, nz) (scalar),
    (nx, ny, nz, 3) (vector) or (nx, ny, nz, 3, 3) (tensor, written with 9 components).
    Arrays are indexed [ix, iy, iz] as warpdem.analysis.coarse.Grid.reshape returns them;
    floats are stored as Float64."""
    shape = tuple(int(n) for n in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise ValueError(f"shape: expected three positive counts, got {shape!r}")
    arrays = {}
    for name, values in point_data.items():
        _check_name(name, "point_data")
        v = np.asarray(values)
        if v.shape[:3] != shape:
            raise ValueError(f"point_data[{name!r}]: expected shape {shape} + components, got {v.shape}")
        comps = int(np.prod(v.shape[3:])) if v.ndim > 3 else 1
        # VTK orders points with x fastest: (ix, iy, iz, ...) -> (iz, iy, ix, ...)
        flat = np.transpose(v, (2, 1, 0) + tuple(range(3, v.ndim))).reshape((-1, comps) if comps > 1 else (-1,))
        arrays[name] = _stored(flat, f"point_data[{name!r}]", floats="f64")

    pv = _pyvista()
    image = pv.ImageData(dimensions=shape, spacing=tuple(float(s) for s in spacing), origin=tuple(float(o) for o in origin))
    for name, arr in arrays.items():
        image.point_data[name] = arr
    _save_atomic(image, path)
