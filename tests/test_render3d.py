"""3D figures (warpdem.viz.render3d, pyvista off-screen) from a small synthetic analysed run file
with the layout `warpdem analyze` writes (no simulation: a hydrostatic-like field on a
12 x 12 x 24 grid, masked with the real validity test around a real capped cylinder)."""

import json
import math
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from warpdem import capped_cylinder
from warpdem.analysis.coarse import Grid, principal_stresses, rotation_z, validity_mask
from warpdem.cli import main
from warpdem.errors import ConfigError
from warpdem.viz.plots import parse_size, plot
from warpdem.viz.render3d import _stirrer_vertices

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
L, D, RC, ZS, ZA, RHO, D_BEAD = 0.016, 0.00533, 0.014, 0.040, 0.016, 2500.0, 0.002
ANGLE = 1.0  # [rad] mesh angle of the stored snapshot: the rotating frame must undo it
SIZE = (640, 480)


def _write_run(path, analysed=True, tilt=0.0, masked_value=None):
    """A run file: scenario attribute, one snapshot with the stirrer (lab frame, turned by
    ANGLE) and, if analysed, analysis/stationary_rotating. tilt [-] adds P * tilt * x / RC to
    the pressure; masked_value overwrites the pressure at invalid points [Pa]."""
    scn = {
        "name": "synthetic",
        "beads": {"d": D_BEAD, "density": RHO},
        "stirrer": {"length": L, "diameter": D, "turns": 1.0},
        "container": {"diameter": 2 * RC, "height": ZS},
        "derived": {"axis_height": ZA, "container_radius": RC, "stationary_turns": 0.5},
    }
    stir = capped_cylinder(0.5 * D, L, center=(0, 0, ZA), axis=(1, 0, 0))
    grid = Grid((-RC, -RC, 0.0), (RC, RC, ZS), (12, 12, 24))
    x = grid.points
    R = 2 * D_BEAD
    valid = validity_mask(
        x, R, container=dict(radius=RC, floor=0.0, top=ZS), stirrer=dict(vertices=stir.vertices, triangles=stir.triangles)
    )
    # P ~ rho phi g (zs - z), raised near the stirrer; the deviatoric part turns with position
    r_axis = np.hypot(x[:, 1], x[:, 2] - ZA)
    P = RHO * 0.6 * 9.81 * (ZS - x[:, 2]) * (1.0 + 0.8 * np.exp(-((r_axis / (1.5 * D)) ** 2)) * (np.abs(x[:, 0]) < 0.6 * L))
    P = P * (1.0 + tilt * x[:, 0] / RC)
    theta = np.arctan2(x[:, 2] - ZA, x[:, 1])
    n = np.stack([np.zeros_like(theta), np.cos(theta), np.sin(theta)], 1)
    S = P[:, None, None] * (0.8 * np.eye(3) + 0.6 * n[:, :, None] * n[:, None, :])  # trace 3 P
    if masked_value is not None:
        P = np.where(valid, P, masked_value)
        S[~valid] = masked_value * np.eye(3)
    with h5py.File(path, "w") as h:
        h.attrs["scenario"] = json.dumps(scn)
        h.attrs["free_surface_height"] = ZS
        s = h.create_group("snapshots/0")
        s.attrs["turns"], s.attrs["mesh_angle"] = ANGLE / (2 * math.pi), ANGLE
        s.create_dataset("stirrer_vertices", data=stir.vertices @ rotation_z(ANGLE).T)  # lab frame
        s.create_dataset("stirrer_triangles", data=stir.triangles)
        if not analysed:
            return path
        g = h.create_group("analysis/stationary_rotating")
        g.attrs.update(window="stationary", frame="rotating", snapshots=1, turns_from=0.0, turns_to=1.0, radius=R)
        g.attrs["grid_shape"] = np.array(grid.shape)
        lam, vec = principal_stresses(S)
        for k, v in (
            ("points", x),
            ("stress", S),
            ("pressure", P),
            ("volume_fraction", np.full(len(x), 0.6)),
            ("valid", valid),
            ("principal_stresses", lam),
            ("principal_directions", vec),
        ):
            g.create_dataset(k, data=v)
    return path


def _img(path):
    import matplotlib.image as mpimg  # noqa: PLC0415  optional: the tests that draw skip without it

    return (mpimg.imread(path)[..., :3] * 255).round().astype(np.uint8)


def _assert_drawn(path, size=SIZE):
    img = _img(path)
    assert img.shape[:2] == (size[1], size[0])
    colours = len(np.unique(img.reshape(-1, 3), axis=0))
    drawn = np.any(img != 255, axis=-1).mean()  # white background
    assert colours > 200 and drawn > 0.05, (colours, drawn)
    return img


def _changed(a, b):
    return np.any(np.abs(a.astype(int) - b.astype(int)) > 8, axis=-1).mean()


def test_import_never_loads_pyvista():
    # pyvista and VTK blocked: `import warpdem`, the runner (its VTK writers) and the 2D plot module must not need them
    code = (
        "import sys\nfor m in ('pyvista', 'vtk', 'vtkmodules'): sys.modules[m] = None\n"
        "import warpdem, warpdem.viz.plots, warpdem.cli, warpdem.analysis.fields, warpdem.viz.render3d\n"
        "import warpdem.io.vtk, warpdem.stirring.runner, warpdem.analysis.tables, warpdem.analysis.notebook_data\n"
        "assert 'isosurfaces' in warpdem.viz.plots.FIGURES and 'ellipsoids' in warpdem.viz.plots.FIGURES\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]


def test_missing_pyvista_is_a_config_error(tmp_path, monkeypatch, capsys):
    f = _write_run(str(tmp_path / "a.h5"))
    monkeypatch.setitem(sys.modules, "pyvista", None)  # `import pyvista` now raises ImportError
    with pytest.raises(ConfigError, match="pyvista"):
        plot(f, "ellipsoids")
    assert main(["plot", f, "--figure", "isosurfaces"]) == 2
    err = capsys.readouterr().err
    assert "pyvista" in err and 'pip install -e ".[viz]"' in err
    assert not os.path.exists(str(tmp_path / "a_isosurfaces.png"))


def test_bad_size_is_a_config_error(tmp_path):
    assert parse_size("800x600") == (800, 600) and parse_size(None) is None
    for bad in ("800", "10x10", "axb"):
        with pytest.raises(ConfigError, match="--size"):
            parse_size(bad)


def test_file_without_analysis_names_warpdem_analyze(tmp_path, capsys):
    pytest.importorskip("pyvista")
    f = _write_run(str(tmp_path / "raw.h5"), analysed=False)
    for fig in ("isosurfaces", "ellipsoids"):
        with pytest.raises(ConfigError, match="has no analysis: run `warpdem analyze"):
            plot(f, fig)
    assert main(["plot", f, "--figure", "isosurfaces"]) == 2
    assert "warpdem analyze" in capsys.readouterr().err


def test_stirrer_is_drawn_in_the_frame_of_the_analysis(tmp_path):
    # the snapshot holds the stirrer turned by ANGLE; the rotating frame turns it back onto x
    f = _write_run(str(tmp_path / "a.h5"))
    with h5py.File(f) as h:
        v, t = _stirrer_vertices(h, h["analysis/stationary_rotating"])
    assert t.shape == (832, 3)
    np.testing.assert_allclose(v[:, 0].max(), 0.5 * L, atol=1e-12)
    np.testing.assert_allclose(np.abs(v[:, 1]).max(), 0.5 * D, atol=1e-12)


def test_isosurfaces_and_ellipsoids_are_drawn(tmp_path):
    pytest.importorskip("pyvista")
    base = _write_run(str(tmp_path / "base.h5"))
    pngs = {}
    for fig in ("isosurfaces", "ellipsoids"):
        pngs[fig] = str(tmp_path / f"{fig}.png")
        assert main(["plot", base, "--figure", fig, "-o", pngs[fig], "--size", f"{SIZE[0]}x{SIZE[1]}"]) == 0
        _assert_drawn(pngs[fig])
    iso = _img(pngs["isosurfaces"])
    # rendering is repeatable, so a difference below comes from the field
    assert _changed(iso, _img(plot(base, "isosurfaces", output=str(tmp_path / "again.png"), size=SIZE))) < 0.002
    # masked points are never contoured: garbage there (1e6 Pa) leaves the picture unchanged
    garbage = _write_run(str(tmp_path / "garbage.h5"), masked_value=1e6)
    assert _changed(iso, _img(plot(garbage, "isosurfaces", output=str(tmp_path / "garbage.png"), size=SIZE))) < 0.002
    # a different pressure field (tilted along x) moves the isosurfaces
    tilted = _write_run(str(tmp_path / "tilted.h5"), tilt=0.5)
    assert _changed(iso, _img(plot(tilted, "isosurfaces", output=str(tmp_path / "tilted.png"), size=SIZE))) > 0.01
    # default output name and size
    out = plot(base, "ellipsoids")
    assert out == str(tmp_path / "base_ellipsoids.png")
    _assert_drawn(out, (1200, 900))
