"""The reduced copies (warpdem.io.reduce), run tables (warpdem.analysis.tables), field profiles
(warpdem.analysis.profiles) and notebook files (warpdem.analysis.notebook_data) on a synthetic
run file in the runner's own layout: the header and time series written by warpdem.io.output
from made-up rows, the drag summaries by warpdem.stirring.measure, the snapshots as
docs/scenarios.md describes them, and the analysis by warpdem.analysis.fields.analyze."""

import json
import math
import os
import shutil

import h5py
import numpy as np
import pytest
import yaml

from warpdem.analysis import notebook_data, profiles, runfile, tables
from warpdem.analysis.fields import analyze, level_pressure, local_minimum_above
from warpdem.cli import main
from warpdem.engine import STANDARD_GRAVITY
from warpdem.engine.mesh import capped_cylinder
from warpdem.errors import ConfigError
from warpdem.io.output import TIMESERIES, Output, info, open_output
from warpdem.io.reduce import reduce
from warpdem.stirring.config import Scenario
from warpdem.stirring.measure import binned, drag_summary
from warpdem.stirring.protocol import ROW_STAGE
from warpdem.viz.plots import plot

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = os.path.join(ROOT, "scenarios", "small", "tiny.yaml")  # 1.5 turns, stationary_turns 0.75


def _drag(t):
    # higher in the first half turn, a half-turn oscillation, and noise: something to average
    rng = np.random.default_rng(7)
    return 0.2 + 0.1 * (t <= 0.5) + 0.02 * np.sin(4 * math.pi * t) + 0.01 * rng.standard_normal(len(t))


def _snapshot(g, turns, x, r, stirrer, axis_height):
    angle = 2 * math.pi * turns
    g.attrs.update(time=0.6 + turns, step=int(1000 * turns), turns=turns, mesh_angle=angle)
    g.create_dataset("positions", data=x)
    g.create_dataset("velocities", data=np.zeros_like(x, dtype=np.float32))
    g.create_dataset("angular_velocities", data=np.zeros_like(x, dtype=np.float32))
    g.create_dataset("radius", data=np.full(len(x), r, dtype=np.float32))
    c, s = math.cos(angle), math.sin(angle)
    za = axis_height
    v = (stirrer.vertices - [0, 0, za]) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [0, 0, za]
    g.create_dataset("stirrer_vertices", data=v)
    g.create_dataset("stirrer_triangles", data=stirrer.triangles)
    # vertical neighbours of a column lattice press on each other with the weight above
    # (compressive: the force on i from j points along x_i - x_j); the bottom row on the floor
    order = np.lexsort((x[:, 2], x[:, 1], x[:, 0]))
    ii, jj = [], []
    for a, b in zip(order[:-1], order[1:]):
        if np.allclose(x[a, :2], x[b, :2]):
            ii.append(b)
            jj.append(a)
    ii, jj = np.array(ii), np.array(jj)
    branch = x[ii] - x[jj]
    top = x[:, 2].max()
    force = np.column_stack([np.zeros((len(ii), 2)), 1e-4 * (top - x[jj, 2]) / (2 * r) + 1e-5])
    bottom = np.nonzero(x[:, 2] == x[:, 2].min())[0]
    cg = g.create_group("contacts")
    cg.create_dataset("kind", data=np.r_[np.zeros(len(ii)), np.ones(len(bottom))].astype(np.int32))
    cg.create_dataset("id_i", data=np.r_[ii, bottom].astype(np.int64))
    cg.create_dataset("id_j", data=np.r_[jj, np.zeros(len(bottom))].astype(np.int64))
    cg.create_dataset("force", data=np.vstack([force, np.tile([0, 0, 1e-3], (len(bottom), 1))]).astype(np.float32))
    cg.create_dataset("branch", data=np.vstack([branch, np.tile([0, 0, r], (len(bottom), 1))]).astype(np.float32))


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("results")
    out = str(tmp / "synthetic.h5")
    scn = Scenario.from_yaml(TINY)
    res = scn.resolved
    der, st = res["derived"], res["stirrer"]
    L = st["length"]
    # time series: pre-rotation rows (stages 0-3, turns 0), then the rotation, as the runner writes them
    pre = 40
    t = np.r_[np.zeros(pre), np.arange(300) * 0.005 + 0.0025]  # rows off the bin edges
    stage = np.r_[np.repeat([0, 2, 3], [20, 10, 10]), np.full(300, ROW_STAGE["rotate"])]
    drag = np.where(stage == ROW_STAGE["rotate"], _drag(t), 0.0)
    cols = {
        "step": np.arange(len(t)) * 100,
        "stage": stage,
        "time": np.arange(len(t)) * 1e-3,
        "turns": t,
        "torque_z": drag * L / 4,
        "drag_force": drag,
        "contacts": np.arange(len(t)),
    }
    rows = {k: list(cols.get(k, np.linspace(0.0, 1.0, len(t)))) for k in TIMESERIES}
    summary = dict(
        bead_count=200,
        packing_fraction=float("nan"),
        packing_fraction_global=0.58,
        free_surface_height=0.021,
        depth=0.011,
        depth_over_L=0.011 / L,
        settled=True,
    )
    rot = stage == ROW_STAGE["rotate"]
    summary.update(drag_summary(t[rot], drag[rot], st["turns"], der["stationary_turns"], der["drag_scale_grain"], 0.58))
    o = Output(out)
    o.create({"scenario": scn.to_text(), "warpdem_version": "test", "warp_version": "test", "device": "cpu", "dt": der["dt"]})
    o.write(rows, dict(summary, stage="rotate"), status="complete")
    # four snapshots at turns 0, 0.5, 1.0, 1.5 with a lattice of beads and their contacts
    za = der["axis_height"]
    stirrer = capped_cylinder(0.5 * st["diameter"], L, st["facets"], st["segments"], center=(0, 0, za), axis=(1, 0, 0))
    d = res["beads"]["d"]
    g = np.stack(np.meshgrid(np.arange(-5, 6), np.arange(-5, 6), np.arange(9), indexing="ij"), -1).reshape(-1, 3) * d + [
        0,
        0,
        0.5 * d,
    ]
    g = g[np.hypot(g[:, 0], g[:, 1]) < 0.012]
    with h5py.File(out, "a") as h:
        for k, turns in enumerate((0.0, 0.5006, 1.0004, 1.4998)):
            _snapshot(h["snapshots"].create_group(str(k)), turns, g.astype(np.float64), 0.5 * d, stirrer, za)
    for w in ("first-half-turn", "stationary"):
        analyze(out, window=w, grid_shape=(6, 6, 10), log=lambda *a: None, vti=False)
    return {"path": out, "tmp": tmp, "scn": res}


def _with_known_stress(src, dst):
    """A copy of `src` with analysis/known_rotating: a stress field known in closed form."""
    shutil.copy(src, dst)
    with h5py.File(dst, "a") as h:
        a = h["analysis/stationary_rotating"]
        s = h.create_group("analysis/known_rotating")
        for k, v in a.attrs.items():
            s.attrs[k] = v
        pts = a["points"][:]
        n = len(pts)
        stress = np.zeros((n, 3, 3))
        stress[:, 0, 0] = 1.0 + pts[:, 1] * 100  # varies with y: the interpolation between planes shows
        stress[:, 2, 2] = 3.0
        stress[:, 0, 2] = stress[:, 2, 0] = 1.0
        s.create_dataset("points", data=pts)
        s.create_dataset("stress", data=stress)
        s.create_dataset("pressure", data=np.trace(stress, axis1=1, axis2=2) / 3)
        s.create_dataset("volume_fraction", data=np.full(n, 0.6))
        s.create_dataset("valid", data=np.ones(n, dtype=bool))
    return dst


def test_rotation_stage_matches_the_runner():
    assert runfile.ROTATE_ROW_STAGE == ROW_STAGE["rotate"]


def test_reduce_keeps_attributes_timeseries_analysis_bitwise_and_drops_snapshots(run_file):
    src = run_file["path"]
    red = str(run_file["tmp"] / "reduced.h5")
    rep = reduce(src, red, fields="float64")
    assert rep["snapshots_dropped"] == 4 and rep["bytes_out"] < rep["bytes_in"] / 2
    with h5py.File(src) as a, h5py.File(red) as b:
        for k, v in a.attrs.items():
            assert k in b.attrs, k
            if isinstance(v, (float, np.floating)) and math.isnan(v):
                assert math.isnan(b.attrs[k]), k
            else:
                assert b.attrs[k] == v, k
        assert b.attrs["reduced_from"] == "synthetic.h5"
        assert dict(a["timeseries"].attrs) == dict(b["timeseries"].attrs)
        assert sorted(a["timeseries"]) == sorted(b["timeseries"]) == sorted(TIMESERIES)
        for k in TIMESERIES:
            x, y = a["timeseries"][k][()], b["timeseries"][k][()]
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), k

        def walk(g, prefix=""):
            for k, v in g.items():
                if isinstance(v, h5py.Group):
                    yield from walk(v, f"{prefix}{k}/")
                else:
                    yield f"{prefix}{k}", v

        ga, gb = dict(walk(a["analysis"])), dict(walk(b["analysis"]))
        assert sorted(ga) == sorted(gb) and "stationary_rotating/axis_profile/pressure" in ga
        for k in ga:
            assert ga[k].dtype == gb[k].dtype and ga[k][()].tobytes() == gb[k][()].tobytes(), k
        for name in a["analysis"]:
            assert dict(a["analysis"][name].attrs).keys() == dict(b["analysis"][name].attrs).keys()
        assert len(b["snapshots"]) == 0 and b["snapshots"].attrs["dropped"] == 4
        np.testing.assert_allclose(b["snapshots"].attrs["dropped_turns"], [0.0, 0.5006, 1.0004, 1.4998])
    # still a warpdem output for open_output, info and the rest of this module
    with open_output(red) as h:
        assert h.attrs["status"] == "complete"
    text = info(red)
    assert "snapshots: 0" in text and "drag_stationary" in text
    assert tables.drag_table([red]).loc[0, "drag_stationary"] == tables.drag_table([src]).loc[0, "drag_stationary"]
    np.testing.assert_array_equal(profiles.axis_profile(red)["pressure"], profiles.axis_profile(src)["pressure"])
    with pytest.raises(ConfigError, match="has no snapshots"):
        analyze(red, vti=False, log=lambda *a: None)
    with pytest.raises(ConfigError, match="run file itself"):
        reduce(red, red)


def test_reduce_float32_fields(run_file, tmp_path):
    # the default for results/: analysis fields rounded to float32, |x - f32(x)| <= 2^-24 |x|
    # (round to nearest), the principal axes left out and recomputed from the stress; the time
    # series and attributes bitwise; reducing the reduced file again keeps its record
    src = run_file["path"]
    red, again = str(tmp_path / "r32.h5"), str(tmp_path / "r32_again.h5")
    reduce(src, red)
    with h5py.File(src) as a, h5py.File(red) as b:
        assert b.attrs["reduced_fields"] == "float32"
        for g in a["analysis"]:
            ga, gb = a["analysis"][g], b["analysis"][g]
            for k in ("stress", "pressure", "volume_fraction", "points"):
                x, y = ga[k][()], gb[k][()]
                assert y.dtype == np.float32
                np.testing.assert_allclose(y, x, rtol=2.0**-24, atol=0)
            assert "principal_stresses" in ga and "principal_stresses" not in gb
            lam_a, _ = profiles.principal_fields(ga)
            lam_b, vec_b = profiles.principal_fields(gb)
            # eigenvalues of the float32-rounded tensor: within float32 rounding of the largest
            np.testing.assert_allclose(lam_b, lam_a, rtol=0, atol=1e-6 * np.abs(lam_a).max())
            S = gb["stress"][()].astype(np.float64)
            np.testing.assert_allclose(
                np.einsum("nij,nj->ni", S, vec_b[:, :, 0]), lam_b[:, :1] * vec_b[:, :, 0], rtol=0, atol=1e-9 * np.abs(lam_b).max()
            )
        for k in TIMESERIES:
            assert a["timeseries"][k][()].tobytes() == b["timeseries"][k][()].tobytes(), k
    reduce(red, again, fields="float64")
    with h5py.File(red) as b, h5py.File(again) as c:
        assert c.attrs["reduced_fields"] == "float32"  # the values were rounded once
        assert c.attrs["reduced_from"] == "synthetic.h5"
        assert c["snapshots"].attrs["dropped"] == 4
        np.testing.assert_array_equal(c["snapshots"].attrs["dropped_turns"], b["snapshots"].attrs["dropped_turns"])
        assert c["analysis/stationary_rotating/stress"][()].tobytes() == b["analysis/stationary_rotating/stress"][()].tobytes()
    assert tables.drag_table([again]).loc[0, "drag_stationary"] == tables.drag_table([src]).loc[0, "drag_stationary"]
    with pytest.raises(ConfigError, match="fields = 'float16': allowed: float32, float64"):
        reduce(src, str(tmp_path / "x.h5"), fields="float16")


def test_reduced_file_feeds_the_plots(run_file, tmp_path):
    pytest.importorskip("matplotlib")

    red = str(tmp_path / "r.h5")
    reduce(run_file["path"], red)
    for fig in ("drag", "profiles", "pressure-map", "ellipses"):
        png = tmp_path / f"{fig}.png"
        plot(red, fig, analysis="stationary_rotating", output=str(png))
        assert png.stat().st_size > 1000


def test_drag_table_against_the_time_series(run_file):
    path = run_file["path"]
    table = tables.drag_table([path])
    assert len(table) == 1
    row = table.iloc[0]
    r = run_file["scn"]
    with h5py.File(path) as h:
        ts = h["timeseries"]
        rot = ts["stage"][:] == 4
        t, f = ts["turns"][:][rot], ts["drag_force"][:][rot]
    L, D, rho, d = r["stirrer"]["length"], r["stirrer"]["diameter"], r["beads"]["density"], r["beads"]["d"]
    scale = rho * 9.81 * L**2 * D
    first = f[(t > 0) & (t <= 0.5)]
    stat_sel = t > 1.5 - 0.75
    assert row["drag_first_half_turn"] == pytest.approx(first.mean(), rel=1e-12)
    assert row["drag_stationary"] == pytest.approx(f[stat_sel].mean(), rel=1e-12)
    assert row["drag_first_half_turn_dimensionless"] == pytest.approx(first.mean() / scale, rel=1e-12)
    assert row["drag_stationary_dimensionless"] == pytest.approx(f[stat_sel].mean() / scale, rel=1e-12)
    assert row["drag_stationary_dimensionless_bulk"] == pytest.approx(f[stat_sel].mean() / (scale * 0.58), rel=1e-12)
    assert row["E_star"] == pytest.approx(r["beads"]["E"] / (rho * 9.81 * d), rel=1e-12)
    assert row["h_over_L"] == pytest.approx(0.011 / L) and row["depth_requested_over_L"] == pytest.approx(0.010 / L)
    # a stationary window shorter than a turn (0.75): standard deviation over its six eighth turns,
    # and the runner's spread is its standard error
    eighths = [f[(t > lo) & (t <= lo + 0.125)].mean() for lo in 0.75 + np.arange(6) * 0.125]
    assert row["drag_stationary_spread"] == pytest.approx(np.std(eighths) / math.sqrt(6), rel=1e-12)
    assert row["drag_stationary_std_bin"] == 0.125
    assert row["drag_stationary_std"] == pytest.approx(np.std(eighths), rel=1e-12)
    eighths = [f[(t > lo) & (t <= lo + 0.125)].mean() for lo in np.arange(4) * 0.125]
    assert row["drag_first_half_turn_std_bin"] == 0.125
    assert row["drag_first_half_turn_std"] == pytest.approx(np.std(eighths), rel=1e-12)
    assert row["drag_first_half_turn_std_dimensionless"] == pytest.approx(np.std(eighths) / scale, rel=1e-12)
    assert row["name"] == "tiny" and row["status"] == "complete" and row["bead_count"] == 200
    lines = tables.format_table(table).splitlines()
    assert lines[0].split("|")[1].strip() == "name" and set(lines[1]) <= {"|", "-", ":"} and "tiny" in lines[2]
    assert len(lines) == 3 and len({len(line) for line in lines}) == 1  # aligned columns


def test_stationary_std_over_half_turns_for_a_window_of_a_turn(run_file, tmp_path):
    # the same rows with stationary_turns = 1: half turns (0.5, 1.0] and (1.0, 1.5]
    path = str(tmp_path / "one_turn.h5")
    shutil.copy(run_file["path"], path)
    with h5py.File(path, "a") as h:
        scn = json.loads(h.attrs["scenario"])
        scn["derived"]["stationary_turns"] = 1.0
        h.attrs["scenario"] = json.dumps(scn)
        ts = h["timeseries"]
        rot = ts["stage"][:] == 4
        t, f = ts["turns"][:][rot], ts["drag_force"][:][rot]
    row = tables.drag_table([path]).iloc[0]
    halves = [f[(t > lo) & (t <= lo + 0.5)].mean() for lo in (0.5, 1.0)]
    assert row["drag_stationary_std_bin"] == 0.5
    assert row["drag_stationary_std"] == pytest.approx(np.std(halves), rel=1e-12)


def test_drag_vs_turns(run_file):
    c = tables.drag_vs_turns(run_file["path"])
    assert len(c["turns"]) == 300 and c["turns"][0] > 0 and c["turns"][-1] == pytest.approx(1.4975)
    np.testing.assert_allclose(c["drag_dimensionless"] * c["scale"], c["drag"], rtol=1e-15)
    centres, means = binned(c["turns"], c["drag"], 0.5)
    np.testing.assert_allclose(centres, [0.25, 0.75, 1.25])
    assert means[0] > means[1]  # the synthetic first half turn is higher


def test_half_turns_and_the_info_lines(run_file, capsys):
    # per half turn ((0, 0.5], (0.5, 1], (1, 1.5], the last row at 1.4975): the drag's bin means, the first of them the
    # runner's first-half-turn drag; the side wall's load (here the made-up ramp of the
    # synthetic file) over the weight of all beads, W = N m g; `warpdem info` prints both
    path = run_file["path"]
    r = run_file["scn"]
    ht = tables.half_turns(path)
    with h5py.File(path) as h:
        ts = h["timeseries"]
        rot = ts["stage"][:] == 4
        t, f, load = ts["turns"][:][rot], ts["drag_force"][:][rot], ts["wall_load"][:][rot]
        first = h.attrs["drag_first_half_turn"]
    np.testing.assert_allclose(ht["turns"], [0.5, 1.0, t.max()])  # the last bin ends at the last row, 1.4975
    bins = [(t > lo) & (t <= lo + 0.5) for lo in (0.0, 0.5, 1.0)]
    np.testing.assert_allclose(ht["drag"], [f[b].mean() for b in bins], rtol=1e-12)
    assert ht["drag"][0] == pytest.approx(first, rel=1e-12)
    np.testing.assert_allclose(ht["drag_dimensionless"], ht["drag"] / r["derived"]["drag_scale_grain"], rtol=1e-12)
    weight = 200 * r["derived"]["bead_mass"] * STANDARD_GRAVITY
    np.testing.assert_allclose(ht["side_wall_load_fraction"], [load[b].mean() / weight for b in bins], rtol=1e-12)
    assert main(["info", path]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-3] == "  per half turn, to turn 0.5 1 1.5"
    assert out[-2].split()[-3:] == [f"{v:.2f}" for v in ht["drag_dimensionless"]]
    assert out[-1].split()[-3:] == [f"{v:+.3f}" for v in ht["side_wall_load_fraction"]]


def test_series_selection():
    def row(E, h, hm=None):
        return {"E": E, "depth_requested_over_L": h, "h_over_L": hm if hm is not None else h + 0.05}

    rows = [row(5e6, 1.0), row(5e6, 3.0), row(1.5e9, 2.0), row(1.5e9, 1.0, 1.1), row(5e7, 3.7), row(1.5e9, 3.7), row(5e6, 3.7)]
    s = tables.depth_series(rows)
    assert sorted(s) == [5e6, 1.5e9]
    assert list(s[1.5e9]["depth_requested_over_L"]) == [1.0, 2.0, 3.7]
    h, rs = tables.stiffness_series(rows)
    assert h == 3.7 and list(rs["E"]) == [5e6, 5e7, 1.5e9]
    h, rs = tables.stiffness_series(rows[:2])
    assert math.isnan(h) and rs.empty
    assert tables.depth_series([]) == {} and tables.stiffness_series([])[1].empty


def test_one_run_per_configuration_and_the_field_reference():
    """A three-turn run of a configuration that also has a one-turn run replaces it in the
    series (its stationary window is longer); the fields are drawn from the stiff (E* > 1e6)
    modulus and pour analysed at the most depths, not merely the stiffest."""

    def row(E, h, turns=1, pour="frictional", name=None):
        return {
            "name": name or f"{E:g}_{h:g}_{turns}",
            "E": E,
            "E_star": E / 36.8,
            "depth_requested_over_L": h,
            "h_over_L": h + 0.1,
            "turns": turns,
            "pour": pour,
        }

    rows = [
        row(5e7, 1.0),
        row(5e7, 3.9),
        row(5e7, 2.0),
        row(5e7, 3.9, turns=3),
        row(1.5e8, 3.9),
        row(5e6, 1.0),
        row(5e6, 2.0),
        row(5e6, 3.9),
        row(5e6, 4.5),
    ]
    assert list(tables.distinct_runs(rows)["name"]) == [r["name"] for i, r in enumerate(rows) if i != 1]
    (s,) = [v for k, v in tables.depth_series(rows).items() if k == 5e7]
    assert list(s["turns"]) == [1, 1, 3]
    h, rs = tables.stiffness_series(rows)
    assert h == 3.9 and list(zip(rs["E"], rs["turns"])) == [(5e6, 1), (5e7, 3), (1.5e8, 1)]
    # 5 MPa has the most depths (4) but E* = 1.4e5; of the stiff ones 50 MPa has 3, 150 MPa 1
    assert tables.field_reference(rows)["name"] == "5e+07_3.9_3"
    # without a stiff row, every row competes
    assert tables.field_reference([row(5e6, 1.0), row(5e6, 2.0), row(1e7, 3.9)])["name"] == "5e+06_2_1"
    # the paper's preparation, once there is a stiff rained run, before a pour with more depths;
    # a soft rained run does not count
    rained = rows + [row(1.5e8, 1.0, pour="rain"), row(1.5e8, 3.9, pour="rain", turns=6), row(5e6, 3.9, pour="rain")]
    assert tables.field_reference(rained)["name"] == "1.5e+08_3.9_6"


def test_axis_profile_cut_and_ellipses(run_file, tmp_path):
    path = _with_known_stress(run_file["path"], str(tmp_path / "known.h5"))
    r = run_file["scn"]
    L = r["stirrer"]["length"]
    p = profiles.axis_profile(path, profiles.STATIONARY)
    assert p["valid"].any() and np.all(p["pressure"][p["valid"]] >= 0)
    np.testing.assert_allclose(p["pressure_dimensionless"], p["pressure"] / (r["beads"]["density"] * 9.81 * L))
    assert p["axis_over_L"] == pytest.approx(r["derived"]["axis_height"] / L)
    with pytest.raises(ConfigError, match="no analysis/nothing"):
        profiles.axis_profile(path, "nothing")
    # a 6 x 6 x 10 grid: y = 0 lies halfway between the planes j = 2 and 3
    with h5py.File(path) as h:
        g = h["analysis/known_rotating"]
        pts = g["points"][:].reshape(6, 6, 10, 3)
        S = g["stress"][:].reshape(6, 6, 10, 3, 3)
    cut = profiles.vertical_cut(path, "known_rotating", normal="y", offset=0.0)
    assert cut["u"].shape == (6, 10)
    np.testing.assert_allclose(cut["stress"], 0.5 * (S[:, 2] + S[:, 3]), rtol=1e-12)
    np.testing.assert_allclose(cut["u"], pts[:, 2, :, 0])
    on_plane = profiles.vertical_cut(path, "known_rotating", normal="y", offset=float(pts[0, 3, 0, 1]))
    np.testing.assert_allclose(on_plane["stress"], S[:, 3], rtol=1e-12)
    across = profiles.vertical_cut(path, "known_rotating", normal="x", offset=0.0)
    np.testing.assert_allclose(across["u"], pts[2, :, :, 1])
    np.testing.assert_allclose(across["stress_plane"][..., 1, 1], 3.0)
    # in-plane stress [[sxx, 1], [1, 3]] at y = 0: sxx = 1, eigenvalues 2 -+ sqrt(2), major
    # direction at 67.5 degrees from x, tilted 22.5 degrees from the vertical
    e = profiles.stress_ellipses(cut)
    P = 4.0 / 3.0
    np.testing.assert_allclose(e["major"], (2 + math.sqrt(2)) / P, rtol=1e-9)
    np.testing.assert_allclose(e["minor"], (2 - math.sqrt(2)) / P, rtol=1e-9)
    np.testing.assert_allclose(np.abs(e["tilt"]), 22.5, atol=1e-9)
    np.testing.assert_allclose(np.mod(e["angle"], 180.0), 67.5, atol=1e-9)
    bubbles = tables.bubble_table([path])
    assert list(bubbles["name"]) == ["tiny"] and 0 <= bubbles.loc[0, "snapshots"] <= 4


def test_find_results_and_small_run_cache(run_file, tmp_path, monkeypatch):
    folder = tmp_path / "res"
    folder.mkdir()
    reduce(run_file["path"], str(folder / "a.h5"))
    (folder / "junk.h5").write_bytes(b"not hdf5")
    with h5py.File(folder / "running.h5", "w") as h:
        h.attrs["scenario"] = json.dumps({"name": "x"})
        h.attrs["status"] = "running"
    assert notebook_data.find_results(folder) == [str(folder / "a.h5")]
    # a cached small run is found without running anything: the key is the scenario's content
    monkeypatch.setenv("WARPDEM_NOTEBOOK_CACHE", str(tmp_path / "cache"))
    assert notebook_data.cache_dir() == tmp_path / "cache"
    cached = notebook_data.cached_path(TINY)
    assert cached.parent == tmp_path / "cache" and cached.name.startswith("tiny-")
    shutil.copy(folder / "a.h5", cached)
    assert notebook_data.small_run(TINY, log=lambda *a: None) == str(cached)  # found, not run
    assert notebook_data.cached_path("tiny") == cached
    # a changed scenario gets another key
    data = yaml.safe_load(open(TINY))
    data["stirrer"]["turns"] = 2.0
    changed = tmp_path / "tiny.yaml"
    changed.write_text(yaml.safe_dump(data))
    assert notebook_data.cached_path(str(changed)) != cached
    for fig, names in notebook_data.SMALL.items():
        for n in names:
            assert os.path.exists(os.path.join(ROOT, "scenarios", "small", n + ".yaml")), (fig, n)


def test_pressure_minimum_needs_prominence():
    # z_drop (Fig. 6): a pressure minimum above the stirrer counts only if it lies below the
    # lower of the highest values on either side by >= 10 % of the profile's maximum. A
    # hydrostatic fall p = 1 - z with +-2 % wiggles has none; the same with a dip of depth 0.3
    # at z = 0.4 (a bubble) has it there.
    z = np.linspace(0.0, 1.0, 101)
    wiggle = 0.02 * np.sin(40 * z)
    valid = np.ones_like(z, dtype=bool)
    assert math.isnan(local_minimum_above(z, 1.0 - z + wiggle, valid, 0.0, 1.0))
    bubble = 1.0 - z + wiggle - 0.3 * np.exp(-(((z - 0.4) / 0.05) ** 2))
    assert local_minimum_above(z, bubble, valid, 0.0, 1.0) == pytest.approx(0.4, abs=0.03)
    # masked points (the averaging sphere off the bed) are ignored
    valid[35:46] = False
    assert math.isnan(local_minimum_above(z, 1.0 - z + wiggle, valid, 0.0, 1.0))


def test_a_hydrostatic_axis_is_one_of_hydrostatic(run_file, tmp_path):
    # P(z) = phi rho_g g (z_surface - z) on the axis, a column that no wall or arch holds up:
    # the pressure just above the stirrer is 1.0 of hydrostatic (bubble_table), wherever the
    # first valid point above the stirrer lies
    path = str(tmp_path / "hydrostatic.h5")
    shutil.copy(run_file["path"], path)
    r = run_file["scn"]
    za, L, D = r["derived"]["axis_height"], r["stirrer"]["length"], r["stirrer"]["diameter"]
    phi = 0.61
    with h5py.File(path, "a") as h:
        h.attrs["packing_fraction"] = phi
        zs = float(h.attrs["free_surface_height"])
        g = h["analysis/stationary_rotating"]
        a = g["axis_profile"]
        z = a["z"][:]
        valid = z > za + 0.5 * D + 0.3 * L  # the first points above the stirrer invalid
        p = phi * g.attrs["pressure_scale_rho_g_L"] * (zs - z) / L
        a["pressure"][...] = p
        a["valid"][...] = valid
        first = np.nonzero(valid)[0][0]
        g.attrs["pressure_above_stirrer"] = p[first]
    (b,) = tables.bubble_table([path]).to_dict("records")
    assert b["pressure_above_stirrer_of_hydrostatic"] == pytest.approx(1.0, rel=1e-12)
    assert b["z_above_stirrer_over_L"] == pytest.approx((z[first] - za) / L, rel=1e-12)
    assert b["z_above_stirrer_over_L"] > 0.5 * D / L + 0.3


def test_level_pressure_is_the_mean_of_the_valid_points_at_the_stirrers_level(run_file, tmp_path):
    # level_pressure: the mean over the valid grid points within R of the disc the stirrer
    # sweeps (r <= L/2 + R, |z - z_axis| <= D/2 + R). With P0 there, 100 P0 everywhere else and
    # 1e4 P0 at the points of that disc marked invalid, the mean is P0; bubble_table gives it in
    # rho_g g L and as a fraction of phi rho_g g (z_surface - z_axis), and
    # drag_over_level_pressure = the stationary drag / it
    src = run_file["path"]
    r = run_file["scn"]
    za, L, D = r["derived"]["axis_height"], r["stirrer"]["length"], r["stirrer"]["diameter"]
    with h5py.File(src) as h:
        g = h["analysis/stationary_rotating"]
        pts, radius = g["points"][:], float(g.attrs["radius"])
        stored = (g["pressure"][:], g["valid"][:].astype(bool))
        assert g.attrs["pressure_at_stirrer_level"] == level_pressure(pts, *stored, za, L, D, radius)
    near = (np.hypot(pts[:, 0], pts[:, 1]) <= 0.5 * L + radius) & (np.abs(pts[:, 2] - za) <= 0.5 * D + radius)
    assert near.sum() >= 3
    p0 = 1234.5
    valid = np.ones(len(pts), dtype=bool)
    valid[np.nonzero(near)[0][0]] = False
    p = np.where(near, p0, 100.0 * p0)
    p[~valid] = 1e4 * p0
    assert level_pressure(pts, p, valid, za, L, D, radius) == pytest.approx(p0, rel=1e-12)
    assert math.isnan(level_pressure(pts, p, valid & ~near, za, L, D, radius))
    path = str(tmp_path / "level.h5")
    shutil.copy(src, path)
    with h5py.File(path, "a") as h:
        g = h["analysis/stationary_rotating"]
        g["pressure"][...] = p
        g["valid"][...] = valid
        scale, drag = g.attrs["pressure_scale_rho_g_L"], h.attrs["drag_stationary_dimensionless"]
        h.attrs["packing_fraction"] = phi = 0.6
        zs = float(h.attrs["free_surface_height"])
    (b,) = tables.bubble_table([path]).to_dict("records")
    assert b["pressure_at_stirrer_level_dimensionless"] == pytest.approx(p0 / scale, rel=1e-12)
    assert b["pressure_at_stirrer_level_of_hydrostatic"] == pytest.approx(p0 / (phi * scale * (zs - za) / L), rel=1e-12)
    assert b["drag_dimensionless"] == drag
    assert b["drag_over_level_pressure"] == pytest.approx(drag * scale / p0, rel=1e-12)
