"""VTK XML PolyData (.vtp) writers for particles and triangle meshes, using numpy only.

Units are SI throughout: positions, vertices and radii in metres, velocities in m/s,
angular velocities in rad/s. Arrays are stored inline as base64 ("binary" format) with a
UInt32 byte-count header, little-endian, so the files stay plain XML (readable by any XML
parser) while ParaView and the ``vtk`` package read them natively.
"""

from __future__ import annotations

import base64
import os
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = ["write_particles_vtp", "write_mesh_vtp", "write_image_vti"]

# The header holds each array's byte count; UInt32 is what older readers expect, UInt64 is
# used only when an array would overflow it (VTK has read header_type since file version 1.0).
_UINT32_LIMIT = 2**32 - 1

_RESERVED_PARTICLE_NAMES = ("radius", "velocity", "angular_velocity", "id")


def _vtk_array(values, what, kind):
    """Return (little-endian contiguous array, VTK type name) for a numeric array.

    kind: "f64" forces Float64 (coordinates need full precision for large domains), "f32"
    stores floats as Float32 (halves file size; plenty for rendering and plotting), "int"
    requires integer input.
    """
    arr = np.asarray(values)
    if arr.dtype.kind not in "biuf":
        raise ValueError(f"{what}: expected a numeric array, got dtype {arr.dtype}")
    if kind == "f64":
        return np.ascontiguousarray(arr, dtype="<f8"), "Float64"
    if kind == "int" and arr.dtype.kind not in "iu":
        raise ValueError(f"{what}: expected an integer array, got dtype {arr.dtype}")
    if arr.dtype.kind == "f":
        return np.ascontiguousarray(arr, dtype="<f4"), "Float32"
    if arr.dtype.kind == "b":
        return np.ascontiguousarray(arr, dtype="u1"), "UInt8"
    if arr.dtype.kind == "i":
        if arr.dtype.itemsize <= 4:
            return np.ascontiguousarray(arr, dtype="<i4"), "Int32"
        return np.ascontiguousarray(arr, dtype="<i8"), "Int64"
    if arr.dtype.itemsize <= 4:
        return np.ascontiguousarray(arr, dtype="<u4"), "UInt32"
    return np.ascontiguousarray(arr, dtype="<u8"), "UInt64"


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


class _Arrays:
    """Collects DataArrays so the header width can be chosen once all sizes are known."""

    def __init__(self):
        self.items = []  # (arr, vtk_type, attrs)

    def add(self, arr, vtk_type, name=None, components=1):
        attrs = {"type": vtk_type}
        if name is not None:
            attrs["Name"] = name
        if components != 1:
            attrs["NumberOfComponents"] = str(components)
        attrs["format"] = "binary"
        self.items.append((arr, vtk_type, attrs))
        return len(self.items) - 1

    def header_type(self):
        big = any(arr.nbytes > _UINT32_LIMIT for arr, _, _ in self.items)
        return "UInt64" if big else "UInt32"

    def render(self, index, header_type, indent):
        arr, _, attrs = self.items[index]
        head = np.array([arr.nbytes], dtype="<u8" if header_type == "UInt64" else "<u4")
        # One base64 stream over header + data: VTK decodes uncompressed inline data as a single
        # continuous stream, so encoding the two separately would misplace the padding.
        payload = base64.b64encode(head.tobytes() + arr.tobytes()).decode("ascii")
        attr_text = " ".join(f"{k}={quoteattr(v)}" for k, v in attrs.items())
        return f"{indent}<DataArray {attr_text}>\n{indent}  {payload}\n{indent}</DataArray>\n"


def _add_named(arrays, name, values, what):
    arr, vtk_type = _vtk_array(values, what, "f32")
    comps = 3 if arr.ndim == 2 else 1
    return arrays.add(arr.reshape(-1), vtk_type, name=name, components=comps)


def _write_atomic(path, text):
    path = os.fspath(path)
    tmp = path + ".tmp"
    try:
        # A reader (ParaView watching a series, a crashed run) never sees a half-written file.
        with open(tmp, "w", encoding="ascii", newline="\n") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise


def _document(arrays, piece_attrs, sections):
    """sections: list of (tag, attrs dict, [array indices])."""
    header_type = arrays.header_type()
    out = [
        '<?xml version="1.0"?>\n',
        f'<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" header_type="{header_type}">\n',
        "  <PolyData>\n",
        "    <Piece " + " ".join(f'{k}="{v}"' for k, v in piece_attrs.items()) + ">\n",
    ]
    for tag, attrs, indices in sections:
        attr_text = "".join(f" {k}={quoteattr(v)}" for k, v in attrs.items())
        if not indices:
            out.append(f"      <{tag}{attr_text}/>\n")
            continue
        out.append(f"      <{tag}{attr_text}>\n")
        out.extend(arrays.render(i, header_type, "        ") for i in indices)
        out.append(f"      </{tag}>\n")
    out.append("    </Piece>\n  </PolyData>\n</VTKFile>\n")
    return "".join(out)


def write_particles_vtp(path, positions, radius, velocity=None, angular_velocity=None, ids=None, point_data=None):
    """Write spheres as a point cloud (one VTK vertex cell per particle) to a .vtp file.

    positions: (N, 3) [m], stored as Float64. radius: (N,) [m]. velocity: (N, 3) [m/s].
    angular_velocity: (N, 3) [rad/s]. ids: (N,) integers. point_data: extra name -> (N,) or
    (N, 3) arrays. Floats other than positions are stored as Float32, integers as Int32/Int64
    (by input width), booleans as UInt8. PointData arrays are named "radius", "velocity",
    "angular_velocity", "id" and the point_data keys.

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
    extras = dict(point_data or {})
    for name, values in extras.items():
        _check_name(name, "point_data")
        if name in _RESERVED_PARTICLE_NAMES:
            raise ValueError(f"point_data[{name!r}]: name is reserved for the {name} argument")
        _check_shape(values, f"point_data[{name!r}]", n)

    arrays = _Arrays()
    point_idx = [_add_named(arrays, "radius", radius, "radius")]
    if velocity is not None:
        point_idx.append(_add_named(arrays, "velocity", velocity, "velocity"))
    if angular_velocity is not None:
        point_idx.append(_add_named(arrays, "angular_velocity", angular_velocity, "angular_velocity"))
    if ids is not None:
        arr, vtk_type = _vtk_array(ids, "ids", "int")
        point_idx.append(arrays.add(arr, vtk_type, name="id"))
    for name, values in extras.items():
        point_idx.append(_add_named(arrays, name, values, f"point_data[{name!r}]"))

    pos_arr, pos_type = _vtk_array(pos, "positions", "f64")
    points_idx = [arrays.add(pos_arr.reshape(-1), pos_type, components=3)]
    cells = np.arange(n, dtype="<i8")
    verts_idx = [
        arrays.add(cells, "Int64", name="connectivity"),
        arrays.add(cells + 1, "Int64", name="offsets"),
    ]

    # Active scalars/vectors let ParaView's Glyph filter pick sensible defaults.
    pd_attrs = {"Scalars": "radius"}
    if velocity is not None:
        pd_attrs["Vectors"] = "velocity"
    piece = {"NumberOfPoints": n, "NumberOfVerts": n, "NumberOfLines": 0, "NumberOfStrips": 0, "NumberOfPolys": 0}
    text = _document(arrays, piece, [
        ("PointData", pd_attrs, point_idx),
        ("CellData", {}, []),
        ("Points", {}, points_idx),
        ("Verts", {}, verts_idx),
    ])
    _write_atomic(path, text)


def write_mesh_vtp(path, vertices, triangles, cell_data=None):
    """Write a triangle mesh to a .vtp file.

    vertices: (V, 3) [m], stored as Float64. triangles: (T, 3) integer vertex indices in
    [0, V), stored as Int64. cell_data: name -> (T,) or (T, 3) arrays (e.g. per-triangle
    force [N] or pressure [Pa]); floats stored as Float32, integers as Int32/Int64.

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
    # An out-of-range index makes VTK readers read past the point array (ParaView can crash).
    if nt and (tris.min() < 0 or tris.max() >= nv):
        raise ValueError(f"triangles: vertex indices must lie in [0, {nv}), got [{tris.min()}, {tris.max()}]")
    extras = dict(cell_data or {})
    for name, values in extras.items():
        _check_name(name, "cell_data")
        _check_shape(values, f"cell_data[{name!r}]", nt)

    arrays = _Arrays()
    cell_idx = [_add_named(arrays, name, values, f"cell_data[{name!r}]") for name, values in extras.items()]
    v_arr, v_type = _vtk_array(verts, "vertices", "f64")
    points_idx = [arrays.add(v_arr.reshape(-1), v_type, components=3)]
    polys_idx = [
        arrays.add(np.ascontiguousarray(tris, dtype="<i8").reshape(-1), "Int64", name="connectivity"),
        arrays.add(np.arange(1, nt + 1, dtype="<i8") * 3, "Int64", name="offsets"),
    ]
    piece = {"NumberOfPoints": nv, "NumberOfVerts": 0, "NumberOfLines": 0, "NumberOfStrips": 0, "NumberOfPolys": nt}
    text = _document(arrays, piece, [
        ("PointData", {}, []),
        ("CellData", {}, cell_idx),
        ("Points", {}, points_idx),
        ("Polys", {}, polys_idx),
    ])
    _write_atomic(path, text)


def write_image_vti(path, origin, spacing, shape, point_data):
    """Write fields on a regular grid as VTK ImageData (.vti) for ParaView.

    origin: (3,) position of the first point [m]; spacing: (3,) point spacing [m];
    shape: (nx, ny, nz); point_data: name -> array of shape (nx, ny, nz) (scalar),
    (nx, ny, nz, 3) (vector) or (nx, ny, nz, 3, 3) (tensor, written with 9 components).
    Arrays are indexed [ix, iy, iz] as warpdem.coarse.Grid.reshape returns them."""
    shape = tuple(int(n) for n in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise ValueError(f"shape: expected three positive counts, got {shape!r}")
    arrays = _Arrays()
    indices = []
    for name, values in point_data.items():
        _check_name(name, "point_data")
        v = np.asarray(values)
        if v.shape[:3] != shape:
            raise ValueError(f"point_data[{name!r}]: expected shape {shape} + components, got {v.shape}")
        comps = int(np.prod(v.shape[3:])) if v.ndim > 3 else 1
        # VTK orders points with x fastest: transpose (ix, iy, iz, ...) -> (iz, iy, ix, ...)
        flat = np.ascontiguousarray(np.transpose(v, (2, 1, 0) + tuple(range(3, v.ndim)))).reshape(-1)
        if flat.dtype == np.bool_:
            flat, vtk_type = flat.astype(np.uint8), "UInt8"
        elif np.issubdtype(flat.dtype, np.integer):
            flat, vtk_type = flat.astype("<i4"), "Int32"
        else:
            flat, vtk_type = flat.astype("<f8"), "Float64"
        indices.append(arrays.add(flat, vtk_type, name=name, components=comps))
    header_type = arrays.header_type()
    ext = f"0 {shape[0] - 1} 0 {shape[1] - 1} 0 {shape[2] - 1}"
    o = " ".join(repr(float(c)) for c in origin)
    s = " ".join(repr(float(c)) for c in spacing)
    out = ['<?xml version="1.0"?>\n',
           f'<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" header_type="{header_type}">\n',
           f'  <ImageData WholeExtent="{ext}" Origin="{o}" Spacing="{s}">\n',
           f'    <Piece Extent="{ext}">\n', "      <PointData>\n"]
    out.extend(arrays.render(i, header_type, "        ") for i in indices)
    out += ["      </PointData>\n", "      <CellData/>\n", "    </Piece>\n", "  </ImageData>\n", "</VTKFile>\n"]
    _write_atomic(path, "".join(out))
