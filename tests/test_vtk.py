"""VTK XML PolyData writers: read the files back with ElementTree + numpy (no vtk package)."""

import base64
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from warpdem.viz.vtk import write_mesh_vtp, write_particles_vtp

_DTYPES = {"Float64": "<f8", "Float32": "<f4", "Int32": "<i4", "Int64": "<i8",
           "UInt8": "u1", "UInt32": "<u4", "UInt64": "<u8"}


def _decode(array_el, header_type):
    assert array_el.get("format") == "binary"
    raw = base64.b64decode("".join(array_el.text.split()))
    head = np.dtype("<u4" if header_type == "UInt32" else "<u8")
    nbytes = int(np.frombuffer(raw[:head.itemsize], dtype=head)[0])
    body = raw[head.itemsize:]
    assert len(body) == nbytes  # the header must give the exact payload size
    data = np.frombuffer(body, dtype=_DTYPES[array_el.get("type")])
    comps = int(array_el.get("NumberOfComponents", "1"))
    return data.reshape(-1, comps) if comps != 1 else data


def _read(path):
    root = ET.parse(path).getroot()
    assert root.get("type") == "PolyData"
    assert root.get("byte_order") == "LittleEndian"
    header_type = root.get("header_type")
    assert header_type == "UInt32"
    piece = root.find("PolyData/Piece")
    out = {"piece": piece.attrib}
    for section in ("PointData", "CellData", "Points", "Verts", "Polys"):
        el = piece.find(section)
        if el is None:
            continue
        out[section] = {a.get("Name", "_"): _decode(a, header_type) for a in el.findall("DataArray")}
        out[section + "_types"] = {a.get("Name", "_"): a.get("type") for a in el.findall("DataArray")}
    return out


def _particles(n=37, seed=0):
    rng = np.random.default_rng(seed)
    return dict(
        positions=rng.normal(size=(n, 3)) * 1e-3 + 12345.678,  # large offset: Float64 must be kept
        radius=rng.uniform(1e-4, 2e-3, n),
        velocity=rng.normal(size=(n, 3)),
        angular_velocity=rng.normal(size=(n, 3)) * 100.0,
        ids=np.arange(n, dtype=np.int64) * 1_000_003 + 2**40,
    )


def test_particles_round_trip(tmp_path):
    p = _particles()
    n = len(p["radius"])
    temp = np.linspace(290.0, 300.0, n)
    kind = (np.arange(n) % 3).astype(np.int32)
    path = tmp_path / "particles.vtp"
    write_particles_vtp(path, **p, point_data={"temperature": temp, "kind": kind, "force": p["velocity"] * 2})
    assert not os.path.exists(str(path) + ".tmp")

    d = _read(path)
    piece = d["piece"]
    assert piece["NumberOfPoints"] == str(n)
    assert piece["NumberOfVerts"] == str(n)
    assert piece["NumberOfPolys"] == "0"

    assert d["Points_types"]["_"] == "Float64"
    assert np.array_equal(d["Points"]["_"], p["positions"])  # bitwise
    assert d["Points"]["_"].tobytes() == p["positions"].astype("<f8").tobytes()

    pd, types = d["PointData"], d["PointData_types"]
    assert types["radius"] == "Float32" and types["velocity"] == "Float32"
    assert np.array_equal(pd["radius"], p["radius"].astype(np.float32))
    assert np.array_equal(pd["velocity"], p["velocity"].astype(np.float32))
    assert np.array_equal(pd["angular_velocity"], p["angular_velocity"].astype(np.float32))
    assert types["id"] == "Int64"
    assert np.array_equal(pd["id"], p["ids"])
    assert np.array_equal(pd["temperature"], temp.astype(np.float32))
    assert types["kind"] == "Int32" and np.array_equal(pd["kind"], kind)
    assert pd["force"].shape == (n, 3)

    assert np.array_equal(d["Verts"]["connectivity"], np.arange(n))
    assert np.array_equal(d["Verts"]["offsets"], np.arange(1, n + 1))


def test_particles_minimal_and_empty(tmp_path):
    path = tmp_path / "one.vtp"
    write_particles_vtp(str(path), np.zeros((1, 3)), np.array([0.5]))
    d = _read(path)
    assert set(d["PointData"]) == {"radius"}
    assert d["piece"]["NumberOfVerts"] == "1"

    write_particles_vtp(path, np.zeros((0, 3)), np.zeros(0))  # overwrite in place
    d = _read(path)
    assert d["piece"]["NumberOfPoints"] == "0"
    assert d["Points"]["_"].size == 0


def test_mesh_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    verts = rng.normal(size=(20, 3))
    tris = rng.integers(0, 20, size=(11, 3)).astype(np.int32)
    pressure = rng.uniform(0, 1e5, 11)
    path = tmp_path / "mesh.vtp"
    write_mesh_vtp(path, verts, tris, cell_data={"pressure": pressure, "force": rng.normal(size=(11, 3))})

    d = _read(path)
    assert d["piece"]["NumberOfPoints"] == "20"
    assert d["piece"]["NumberOfPolys"] == "11"
    assert d["piece"]["NumberOfVerts"] == "0"
    assert d["Points_types"]["_"] == "Float64"
    assert d["Points"]["_"].tobytes() == verts.tobytes()
    assert np.array_equal(d["Polys"]["connectivity"].reshape(-1, 3), tris)
    assert np.array_equal(d["Polys"]["offsets"], 3 * np.arange(1, 12))
    assert np.array_equal(d["CellData"]["pressure"], pressure.astype(np.float32))
    assert d["CellData"]["force"].shape == (11, 3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(radius=np.ones(4)), r"radius: expected shape \(5,\), got \(4,\)"),
    (dict(velocity=np.ones((5, 2))), r"velocity: expected shape \(5, 3\).*got \(5, 2\)"),
    (dict(angular_velocity=np.ones(5)), r"angular_velocity: .*got \(5,\)"),
    (dict(ids=np.arange(6)), r"ids: expected shape \(5,\), got \(6,\)"),
    (dict(ids=np.zeros(5)), r"ids: expected an integer array"),
    (dict(point_data={"t": np.ones(3)}), r"point_data\['t'\]: .*got \(3,\)"),
    (dict(point_data={"radius": np.ones(5)}), r"reserved"),
    (dict(positions=np.ones((5, 2))), r"positions: expected shape \(N, 3\), got \(5, 2\)"),
])
def test_particles_shape_errors(tmp_path, kwargs, match):
    args = dict(positions=np.zeros((5, 3)), radius=np.ones(5))
    args.update(kwargs)
    path = tmp_path / "bad.vtp"
    with pytest.raises(ValueError, match=match):
        write_particles_vtp(path, **args)
    assert not path.exists() and not os.path.exists(str(path) + ".tmp")


@pytest.mark.parametrize("vertices, triangles, cell_data, match", [
    (np.zeros((4, 2)), np.zeros((1, 3), int), None, r"vertices: expected shape \(V, 3\), got \(4, 2\)"),
    (np.zeros((4, 3)), np.zeros((2, 4), int), None, r"triangles: expected shape \(T, 3\), got \(2, 4\)"),
    (np.zeros((4, 3)), np.array([[0, 1, 4]]), None, r"triangles: vertex indices must lie in \[0, 4\)"),
    (np.zeros((4, 3)), np.zeros((2, 3)), None, r"triangles: expected an integer array"),
    (np.zeros((4, 3)), np.zeros((2, 3), int), {"p": np.ones(3)}, r"cell_data\['p'\]: expected shape \(2,\) or \(2, 3\), got \(3,\)"),
])
def test_mesh_shape_errors(tmp_path, vertices, triangles, cell_data, match):
    with pytest.raises(ValueError, match=match):
        write_mesh_vtp(tmp_path / "bad.vtp", vertices, triangles, cell_data=cell_data)


def test_pyvista_reads_files(tmp_path):
    pv = pytest.importorskip("pyvista")
    p = _particles(n=9)
    write_particles_vtp(tmp_path / "p.vtp", **p)
    cloud = pv.read(tmp_path / "p.vtp")
    assert cloud.n_points == 9 and cloud.n_cells == 9
    assert np.array_equal(np.asarray(cloud.points, dtype=np.float64), p["positions"])
    assert np.array_equal(cloud.point_data["radius"], p["radius"].astype(np.float32))
    assert np.array_equal(cloud.point_data["velocity"], p["velocity"].astype(np.float32))
    assert np.array_equal(cloud.point_data["id"], p["ids"])

    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], dtype=float)
    tris = np.array([[0, 1, 2], [1, 3, 2]])
    write_mesh_vtp(tmp_path / "m.vtp", verts, tris, cell_data={"area": np.array([0.5, 0.5])})
    mesh = pv.read(tmp_path / "m.vtp")
    assert mesh.n_points == 4 and mesh.n_cells == 2
    assert np.array_equal(np.asarray(mesh.faces).reshape(-1, 4)[:, 1:], tris)
    assert np.array_equal(mesh.cell_data["area"], [0.5, 0.5])


def test_image_vti_orders_points_x_fastest(tmp_path):
    import base64
    import xml.etree.ElementTree as ET

    from warpdem.viz.vtk import write_image_vti

    ix, iy, iz = np.meshgrid(np.arange(3), np.arange(4), np.arange(5), indexing="ij")
    field = ix + 10.0 * iy + 100.0 * iz
    tensor = np.broadcast_to(np.arange(9.0).reshape(3, 3), (3, 4, 5, 3, 3))
    path = tmp_path / "f.vti"
    write_image_vti(path, (0.0, 0.0, 0.0), (1e-3, 1e-3, 2e-3), (3, 4, 5), {"f": field, "t": tensor})
    img = ET.parse(path).getroot().find("ImageData")
    assert img.attrib["WholeExtent"] == "0 2 0 3 0 4"
    arrays = {a.attrib["Name"]: a for a in img.iter("DataArray")}
    raw = base64.b64decode(arrays["f"].text.strip())
    vals = np.frombuffer(raw[4:], "<f8")
    # VTK point order: index = ix + nx (iy + ny iz)
    np.testing.assert_array_equal(vals, np.array([x + 10 * y + 100 * z for z in range(5) for y in range(4) for x in range(3)], dtype=float))
    assert arrays["t"].attrib["NumberOfComponents"] == "9"
    with pytest.raises(ValueError, match="expected shape"):
        write_image_vti(path, (0, 0, 0), (1, 1, 1), (3, 4, 6), {"f": field})
