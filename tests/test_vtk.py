"""VTK writers (warpdem.io.vtk): the files read back with pyvista hold the arrays given, with
their stored types; bad shapes fail before anything is written."""

import os
import subprocess
import sys

import numpy as np
import pytest

from warpdem.io.vtk import write_image_vti, write_mesh_vtp, write_particles_vtp

pv = pytest.importorskip("pyvista")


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
    flag = np.arange(n) % 2 == 0
    path = tmp_path / "particles.vtp"
    write_particles_vtp(path, **p, point_data={"temperature": temp, "kind": kind, "force": p["velocity"] * 2, "flag": flag})
    assert sorted(os.listdir(tmp_path)) == ["particles.vtp"]  # no temporary file left

    cloud = pv.read(path)
    assert cloud.n_points == n and cloud.n_cells == n and cloud.n_verts == n and cloud.faces.size == 0
    pts = np.asarray(cloud.points)
    assert pts.dtype == np.float64 and pts.tobytes() == p["positions"].astype("<f8").tobytes()  # bitwise
    pd = cloud.point_data
    for name in ("radius", "velocity", "angular_velocity", "temperature"):
        assert pd[name].dtype == np.float32, name
    np.testing.assert_array_equal(pd["radius"], p["radius"].astype(np.float32))
    np.testing.assert_array_equal(pd["velocity"], p["velocity"].astype(np.float32))
    np.testing.assert_array_equal(pd["angular_velocity"], p["angular_velocity"].astype(np.float32))
    assert pd["id"].dtype == np.int64 and np.array_equal(pd["id"], p["ids"])
    np.testing.assert_array_equal(pd["temperature"], temp.astype(np.float32))
    assert pd["kind"].dtype == np.int32 and np.array_equal(pd["kind"], kind)
    assert pd["flag"].dtype == np.uint8 and np.array_equal(pd["flag"], flag)
    assert pd["force"].shape == (n, 3)
    assert cloud.active_scalars_name == "radius" and cloud.active_vectors_name == "velocity"
    assert np.array_equal(cloud.verts.reshape(-1, 2), np.column_stack([np.ones(n, int), np.arange(n)]))


def test_particles_minimal_and_empty(tmp_path):
    path = tmp_path / "one.vtp"
    write_particles_vtp(str(path), np.zeros((1, 3)), np.array([0.5]))
    cloud = pv.read(path)
    assert set(cloud.point_data) == {"radius"} and cloud.n_verts == 1

    write_particles_vtp(path, np.zeros((0, 3)), np.zeros(0))  # overwrite in place
    cloud = pv.read(path)
    assert cloud.n_points == 0 and cloud.n_cells == 0


def test_mesh_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    verts = rng.normal(size=(20, 3))
    tris = rng.integers(0, 20, size=(11, 3)).astype(np.int32)
    pressure = rng.uniform(0, 1e5, 11)
    path = tmp_path / "mesh.vtp"
    write_mesh_vtp(path, verts, tris, cell_data={"pressure": pressure, "force": rng.normal(size=(11, 3))})

    mesh = pv.read(path)
    assert mesh.n_points == 20 and mesh.n_cells == 11 and mesh.n_verts == 0
    pts = np.asarray(mesh.points)
    assert pts.dtype == np.float64 and pts.tobytes() == verts.tobytes()
    assert np.array_equal(np.asarray(mesh.faces).reshape(-1, 4), np.column_stack([np.full(11, 3), tris]))
    assert mesh.cell_data["pressure"].dtype == np.float32
    np.testing.assert_array_equal(mesh.cell_data["pressure"], pressure.astype(np.float32))
    assert mesh.cell_data["force"].shape == (11, 3)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(radius=np.ones(4)), r"radius: expected shape \(5,\), got \(4,\)"),
        (dict(velocity=np.ones((5, 2))), r"velocity: expected shape \(5, 3\).*got \(5, 2\)"),
        (dict(angular_velocity=np.ones(5)), r"angular_velocity: .*got \(5,\)"),
        (dict(ids=np.arange(6)), r"ids: expected shape \(5,\), got \(6,\)"),
        (dict(ids=np.zeros(5)), r"ids: expected an integer array"),
        (dict(point_data={"t": np.ones(3)}), r"point_data\['t'\]: .*got \(3,\)"),
        (dict(point_data={"radius": np.ones(5)}), r"reserved"),
        (dict(positions=np.ones((5, 2))), r"positions: expected shape \(N, 3\), got \(5, 2\)"),
    ],
)
def test_particles_shape_errors(tmp_path, kwargs, match):
    args = dict(positions=np.zeros((5, 3)), radius=np.ones(5))
    args.update(kwargs)
    path = tmp_path / "bad.vtp"
    with pytest.raises(ValueError, match=match):
        write_particles_vtp(path, **args)
    assert not os.listdir(tmp_path)


@pytest.mark.parametrize(
    "vertices, triangles, cell_data, match",
    [
        (np.zeros((4, 2)), np.zeros((1, 3), int), None, r"vertices: expected shape \(V, 3\), got \(4, 2\)"),
        (np.zeros((4, 3)), np.zeros((2, 4), int), None, r"triangles: expected shape \(T, 3\), got \(2, 4\)"),
        (np.zeros((4, 3)), np.array([[0, 1, 4]]), None, r"triangles: vertex indices must lie in \[0, 4\)"),
        (np.zeros((4, 3)), np.zeros((2, 3)), None, r"triangles: expected an integer array"),
        (
            np.zeros((4, 3)),
            np.zeros((2, 3), int),
            {"p": np.ones(3)},
            r"cell_data\['p'\]: expected shape \(2,\) or \(2, 3\), got \(3,\)",
        ),
    ],
)
def test_mesh_shape_errors(tmp_path, vertices, triangles, cell_data, match):
    with pytest.raises(ValueError, match=match):
        write_mesh_vtp(tmp_path / "bad.vtp", vertices, triangles, cell_data=cell_data)


def test_image_vti_orders_points_x_fastest(tmp_path):
    ix, iy, iz = np.meshgrid(np.arange(3), np.arange(4), np.arange(5), indexing="ij")
    field = ix + 10.0 * iy + 100.0 * iz
    tensor = np.broadcast_to(np.arange(9.0).reshape(3, 3), (3, 4, 5, 3, 3))
    valid = ix < 2
    path = tmp_path / "f.vti"
    write_image_vti(path, (0.0, 0.0, 0.0), (1e-3, 1e-3, 2e-3), (3, 4, 5), {"f": field, "t": tensor, "valid": valid})
    img = pv.read(path)
    assert tuple(img.dimensions) == (3, 4, 5)
    np.testing.assert_allclose(img.spacing, (1e-3, 1e-3, 2e-3))
    # VTK point order: index = ix + nx (iy + ny iz)
    expected = np.array([x + 10 * y + 100 * z for z in range(5) for y in range(4) for x in range(3)], dtype=float)
    assert img.point_data["f"].dtype == np.float64
    np.testing.assert_array_equal(img.point_data["f"], expected)
    np.testing.assert_array_equal(img.points[:, 0] * 1e3 + 10 * img.points[:, 1] * 1e3 + 100 * img.points[:, 2] / 2e-3, expected)
    assert img.point_data["t"].shape == (60, 9) and np.array_equal(img.point_data["t"][7], np.arange(9.0))
    assert img.point_data["valid"].dtype == np.uint8 and img.point_data["valid"].sum() == 40
    with pytest.raises(ValueError, match="expected shape"):
        write_image_vti(path, (0, 0, 0), (1, 1, 1), (3, 4, 6), {"f": field})


def test_runner_imports_without_pyvista():
    """warpdem.io.vtk and the runner import without pyvista; a writer says what is missing."""
    code = (
        "import sys; sys.modules['pyvista'] = None\n"
        "import warpdem.io.vtk as v, warpdem.stirring.runner\n"
        "import numpy as np\n"
        "try:\n    v.write_particles_vtp('x.vtp', np.zeros((1, 3)), np.ones(1))\n"
        "except ModuleNotFoundError as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "needs pyvista" in out.stdout
