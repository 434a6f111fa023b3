"""Mesh stirrers (stirrer.stl): no bead is placed inside the solid or closer than its radius to
the surface, the coarse-graining mask knows the inside of a mesh, and a mesh that is open, does
not fit the container or is in the wrong unit is refused before anything runs, naming the key,
the file and the sizes. A sweep runs a mesh that lies beside the sweep file.

The meshes are boxes made with trimesh (exact inside/outside and distance to compare with); no
simulation runs."""

import copy
import os

import numpy as np
import pytest
import yaml

from warpdem.errors import ConfigError
from warpdem.stirring.apparatus import Apparatus
from warpdem.stirring.config import Scenario
from warpdem.stirring.guards import check_memory
from warpdem.stirring.keys_doc import schema_markdown

trimesh = pytest.importorskip("trimesh")

BASE = {
    "beads": {"d": 2e-3, "E": 5e6},
    "container": {"diameter": 0.04, "height": 0.04},
    "stirrer": {"length": 0.016, "diameter": 0.0027, "depth": 0.02, "stl": "stirrer.stl"},
}
AXIS = 0.04 - 0.02  # container.height - stirrer.depth [m]


def _box_file(path, extents, drop_faces=0, flip_faces=0):
    """A box of `extents` [file units] centred on the origin written to `path` (STL); with
    `drop_faces`, that many of its triangles left out (a mesh with a hole); with `flip_faces`,
    that many turned the other way (inconsistently oriented)."""
    box = trimesh.creation.box(extents=extents)
    faces = box.faces[drop_faces:].copy()
    faces[:flip_faces] = faces[:flip_faces, ::-1]
    trimesh.Trimesh(box.vertices, faces, process=False).export(path)
    return str(path)


def _scenario(tmp_path, extents, drop_faces=0, flip_faces=0, **stirrer):
    _box_file(tmp_path / "stirrer.stl", extents, drop_faces, flip_faces)
    data = copy.deepcopy(BASE)
    data["stirrer"].update(stirrer)
    return Scenario(data, name="t", base_dir=str(tmp_path))


def _problems(tmp_path, extents, drop_faces=0, flip_faces=0, **stirrer) -> str:
    with pytest.raises(ConfigError) as err:
        _scenario(tmp_path, extents, drop_faces, flip_faces, **stirrer)
    return "\n".join(err.value.problems)


def _box_inside(x, half, center):
    return np.all(np.abs(x - center) < half, axis=1)


def _box_distance(x, half, center):
    """Distance [m] from outside points to the box's surface (0 inside)."""
    return np.linalg.norm(np.maximum(np.abs(x - center) - half, 0.0), axis=1)


# ---------------------------------------------------------------- placement
def test_stirrer_clear_refuses_centres_inside_the_solid(tmp_path):
    ext = np.array([0.016, 0.004, 0.004])
    app = Apparatus(_scenario(tmp_path, ext), "cpu", 100)
    center = np.array([0.0, 0.0, AXIS])
    g = np.linspace(-0.012, 0.012, 25)
    x = np.stack(np.meshgrid(g, g / 3, g / 3 + AXIS, indexing="ij"), -1).reshape(-1, 3)
    gap = 1.1e-3  # no grid point at exactly this distance
    clear = app.stirrer_clear(x, gap)
    inside = _box_inside(x, ext / 2, center)
    assert inside.sum() > 50  # the grid does reach into the box, far from its surface too
    assert not np.any(clear & inside)
    # outside, exactly the centres farther than gap from the surface are clear
    np.testing.assert_array_equal(clear[~inside], _box_distance(x[~inside], ext / 2, center) > gap)


def test_lattice_keeps_beads_out_of_a_tall_mesh(tmp_path):
    # an upright paddle, taller than the nominal length and diameter: the lattice layers above
    # and below the reach of a cylinder of those sizes still have to be tested against it
    ext = np.array([0.016, 0.002, 0.028])
    scn = _scenario(tmp_path, ext, diameter=0.002)
    app = Apparatus(scn, "cpu", 100)
    x = app.lattice(np.random.default_rng(0), 3000, app.radius + 0.05 * scn.config.beads.d, with_mesh=True)
    assert x[:, 2].max() > AXIS + ext[2] / 2  # the lattice covers the paddle's height
    center = np.array([0.0, 0.0, AXIS])
    assert not np.any(_box_inside(x, ext / 2, center))
    assert _box_distance(x, ext / 2, center).min() > app.radius


# ---------------------------------------------------------------- the coarse-graining mask
def test_coarse_mask_knows_the_inside_of_an_open_mesh():
    from warpdem.analysis.coarse import validity_mask  # noqa: PLC0415

    box = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    open_box = dict(vertices=box.vertices, triangles=box.faces[1:])  # one triangle missing
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 2.0], [0.0, 0.0, 1.1]])
    np.testing.assert_array_equal(validity_mask(pts, 0.5, stirrer=open_box), [False, True, False])


# ---------------------------------------------------------------- refusals
def test_a_watertight_mesh_that_fits_is_accepted(tmp_path):
    scn = _scenario(tmp_path, (0.016, 0.0027, 0.0027))
    assert scn.config.stirrer.stl == "stirrer.stl"
    scn = _scenario(tmp_path, (16.0, 2.7, 2.7), stl_scale=0.001)  # millimetres with their scale
    assert scn.config.stirrer.stl_scale == 0.001


def test_an_open_mesh_is_refused(tmp_path):
    msg = _problems(tmp_path, (0.016, 0.0027, 0.0027), drop_faces=2)
    assert len(msg.splitlines()) == 1
    assert msg.startswith("stirrer.stl = 'stirrer.stl': ")
    assert os.path.join(str(tmp_path), "stirrer.stl") in msg
    assert "not watertight" in msg and "inside" in msg and "leak" in msg
    msg = _problems(tmp_path, (0.016, 0.0027, 0.0027), flip_faces=1)
    assert "not consistently oriented (3 edges" in msg and "inside" in msg


def test_a_mesh_in_millimetres_without_its_scale_is_refused(tmp_path):
    msg = _problems(tmp_path, (16.0, 2.7, 2.7))
    assert len(msg.splitlines()) == 1
    assert "stirrer.stl_scale = 1.0" in msg and "stirrer.stl_scale: 0.001" in msg and "16 m" in msg
    msg = _problems(tmp_path, (0.016, 0.0027, 0.0027), stl_scale=0.001)  # metres scaled as millimetres
    assert "stirrer.stl_scale = 0.001" in msg and "1.6e-05 m" in msg


def test_a_mesh_that_does_not_fit_the_container_is_refused(tmp_path):
    # as long as the container is wide: it would cut the side wall as it turns
    msg = _problems(tmp_path, (0.04, 0.0027, 0.0027))
    assert "stirrer.stl = 'stirrer.stl'" in msg and "turns within a radius of 0.02" in msg and "0.018 m" in msg
    # taller than the bed: it would reach the floor and stick out of the bed
    msg = _problems(tmp_path, (0.016, 0.004, 0.05))
    assert "reaches down to z = -0.005 m" in msg and "0.004 m" in msg
    assert "reaches up to z = 0.045 m" in msg and "0.038 m" in msg


def test_a_file_that_is_not_a_mesh_is_refused(tmp_path):
    (tmp_path / "stirrer.stl").write_text("not a mesh\n")
    data = copy.deepcopy(BASE)
    with pytest.raises(ConfigError) as err:
        Scenario(data, base_dir=str(tmp_path))
    assert err.value.problems[0].startswith("stirrer.stl = 'stirrer.stl': ")


# ---------------------------------------------------------------- timeseries_every and check_every
def test_timeseries_every_must_be_a_multiple_of_check_every():
    data = {k: dict(v) for k, v in BASE.items()}
    del data["stirrer"]["stl"]
    data["output"] = {"timeseries_every": 150}
    data["engine"] = {"check_every": 100}
    with pytest.raises(ConfigError) as err:
        Scenario(data)
    msg = "output.timeseries_every = 150: must be a multiple of engine.check_every = 100, or less than it"
    assert err.value.problems == [msg]
    for every in (50, 200):  # less than check_every (the checks follow it), or a multiple
        data["output"]["timeseries_every"] = every
        Scenario(data)
    row = next(line for line in schema_markdown().splitlines() if line.startswith("| `output.timeseries_every`"))
    assert "multiple of engine.check_every" in row


# ---------------------------------------------------------------- sweeps
def test_a_sweep_runs_a_mesh_beside_the_sweep_file(tmp_path):
    from warpdem.sweep.run import prepare  # noqa: PLC0415
    from warpdem.sweep.spec import load_sweep  # noqa: PLC0415

    _box_file(tmp_path / "stirrer.stl", (0.016, 0.0027, 0.0027))
    spec = {"base": copy.deepcopy(BASE), "name": "m", "grid": {"seed": [1, 2]}}
    (tmp_path / "m.sweep.yaml").write_text(yaml.safe_dump(spec))
    sweep = load_sweep(str(tmp_path / "m.sweep.yaml"))
    out = tmp_path / "out"
    rows = prepare(sweep, str(out))
    assert (out / "stirrer.stl").read_bytes() == (tmp_path / "stirrer.stl").read_bytes()
    for r in rows:
        scn = Scenario.from_yaml(r["paths"]["yaml"])  # what `warpdem run` reads: the mesh in its folder
        assert scn.config.stirrer.stl == "stirrer.stl" and scn.base_dir == str(out)
        assert not r["changed"]
    # a mesh edited after the points were written is copied again, and says so
    _box_file(tmp_path / "stirrer.stl", (0.015, 0.0027, 0.0027))
    assert sweep.points[0].copy_files(str(out)) and not sweep.points[1].copy_files(str(out))
    assert (out / "stirrer.stl").read_bytes() == (tmp_path / "stirrer.stl").read_bytes()
    # a base scenario in another folder: its mesh is the one beside it
    (tmp_path / "base").mkdir()
    _box_file(tmp_path / "base" / "stirrer.stl", (0.014, 0.0027, 0.0027))
    (tmp_path / "base" / "b.yaml").write_text(yaml.safe_dump(BASE))
    spec = {"base": "base/b.yaml", "name": "m", "grid": {"seed": [1, 2]}}
    (tmp_path / "m.sweep.yaml").write_text(yaml.safe_dump(spec))
    prepare(load_sweep(str(tmp_path / "m.sweep.yaml")), str(tmp_path / "out2"))
    assert (tmp_path / "out2" / "stirrer.stl").read_bytes() == (tmp_path / "base" / "stirrer.stl").read_bytes()


# ---------------------------------------------------------------- a run
def test_no_bead_ends_inside_a_mesh_stirrer(tmp_path):
    # 400 beads poured below and around a box stirrer, settled briefly, a twentieth of a turn
    # (~2 s); with the distance alone as the test, 16 of them started and stayed inside it
    import h5py  # noqa: PLC0415

    from warpdem.stirring.mesh_checks import mesh_winding_number  # noqa: PLC0415
    from warpdem.stirring.runner import run_scenario  # noqa: PLC0415

    _box_file(tmp_path / "box.stl", (0.012, 0.006, 0.006))
    data = {
        "seed": 1,
        "beads": {"d": 2e-3, "E": 5e6},
        "container": {"diameter": 0.024, "height": 0.016},
        "stirrer": {"length": 0.012, "diameter": 0.006, "depth": 0.008, "rate": 2.0, "turns": 0.05, "stl": "box.stl"},
        "fill": {"count": 400},
        "settle": {"max_time": 0.02},
        "output": {"snapshot_every_turns": 0.05, "progress_every_seconds": 100},
    }
    (tmp_path / "box.yaml").write_text(yaml.safe_dump(data))
    run_scenario(Scenario.from_yaml(str(tmp_path / "box.yaml")), str(tmp_path / "box.h5"), device="cpu")
    with h5py.File(tmp_path / "box.h5") as h:
        assert h.attrs["status"] == "complete" and len(h["snapshots"]) == 2
        for s in h["snapshots"].values():  # the start and the end of the rotation
            x = s["positions"][:]
            assert x[:, 2].max() > 0.016 - 0.008 + 0.003  # the bed covers the stirrer
            w = mesh_winding_number(x, s["stirrer_vertices"][:], s["stirrer_triangles"][:])
            assert np.all(np.abs(w) < 0.5)


def test_memory_check_counts_the_mesh_triangles(tmp_path):
    # the device-memory guard counts an STL stirrer's triangles (a 12-triangle box here) and
    # names stirrer.stl when they do not fit; with room to spare the same scenario passes
    scn = _scenario(tmp_path, (0.004, 0.016, 0.004))
    with pytest.raises(ConfigError) as err:
        check_memory(scn, "cpu", memory=1)
    text = "\n".join(err.value.problems)
    assert "stirrer.stl = 'stirrer.stl': 12 triangles" in text, text
    check_memory(scn, "cpu", memory=1 << 30)
