"""The rain fill (fill.method: rain, warpdem.stirring.rain) and the engine's insertion of parked
beads (warpdem.engine.insertion, kernels/insert.py): the schedule (count, rate, spacing of the
batches, no overlap within a batch), parked beads that neither move nor touch anything, a
rained column (inserted count and mass flow against the setting, no overlap at any
activation, its packing fraction), and the stirring run end to end with a resume mid-rain."""

import logging
import math
import os
import re
import time
import types

import h5py
import numpy as np
import pytest
import yaml
from util import pausing_runner

import warpdem as wd
from warpdem.engine import InsertionSchedule
from warpdem.errors import ConfigError
from warpdem.io.output import TIMESERIES
from warpdem.stirring import measure, rain
from warpdem.stirring.config import Scenario
from warpdem.stirring.runner import Runner, run_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = os.path.join(ROOT, "scenarios", "small", "tiny.yaml")
D = 2.0e-3


def _fill(rate, v0=0.3, clearance=5.0, thickness=None):
    return types.SimpleNamespace(
        method="rain", rain_rate=rate, rain_velocity=v0, rain_clearance=clearance, rain_slab_thickness=thickness
    )


def _min_gap(a: np.ndarray, b: np.ndarray | None = None) -> float:
    """The smallest centre distance within `a` (or between a and b) [m], brute force."""
    if b is None:
        if len(a) < 2:
            return math.inf
        dd = np.linalg.norm(a[:, None] - a[None], axis=2)
        return float(dd[np.triu_indices(len(a), 1)].min())
    if not len(a) or not len(b):
        return math.inf
    return float(np.linalg.norm(a[:, None] - b[None], axis=2).min())


def test_schedule_batches_rate_and_spacing():
    # batch j at step 1 + j P brings the count to round(rate (j + 1) P dt): the count leads
    # rate t by one batch (at most, plus one bead of rounding), the slope is the rate; every
    # batch falls the slab's thickness + d before the next one, and no two centres of a
    # batch are closer than d
    dt, rate, count = 2e-5, 5000.0, 1500
    s = rain.slab(_fill(rate), D, 0.014, 0.03, dt)
    assert s.fraction <= rain.SLAB_FRACTION and s.z_top - s.z_bot >= D * (1 - 1e-9)
    assert s.fall >= (s.z_top - s.z_bot) + D
    x, sched = rain.schedule(np.random.default_rng(1), count, 0, dt, s, rate, 0.3, D)
    assert len(x) == count and sorted(sched.ids) == list(range(count))
    np.testing.assert_allclose(sched.velocities, np.tile([0, 0, -0.3], (count, 1)))
    assert np.all(np.hypot(x[:, 0], x[:, 1]) <= s.r_max) and np.all((x[:, 2] >= s.z_bot) & (x[:, 2] <= s.z_top))
    steps, per = np.unique(sched.steps, return_counts=True)
    assert np.all(np.diff(steps) == s.steps) and steps[0] == 1
    t = steps * dt
    cum = np.cumsum(per)
    lead = cum - rate * t
    assert np.all(lead >= -1) and np.all(lead <= s.batch + 1.5), (lead.min(), lead.max(), s.batch)
    slope = np.polyfit(t[:-1], cum[:-1], 1)[0]  # the last batch is cut to the count
    assert abs(slope / rate - 1) < 0.01, slope
    for st in steps:
        assert _min_gap(x[sched.steps == st]) >= D


def test_rain_keys_are_validated(tmp_path):
    with open(TINY) as fh:
        base = yaml.safe_load(fh)

    def problems(**fill):
        data = dict(base, fill=fill)
        try:
            Scenario(data)
        except ConfigError as exc:
            return " | ".join(exc.problems)
        return ""

    assert problems(method="rain", rain_rate=5000) == ""
    assert "fill.method = 'drizzle': allowed values are lattice, rain" in problems(method="drizzle")
    assert "fill.rain_rate: required with fill.method: rain" in problems(method="rain")
    assert "fill.rain_rate = -1" in problems(method="rain", rain_rate=-1)
    assert "fill.rain_velocity = -0.5" in problems(method="rain", rain_rate=5000, rain_velocity=-0.5)
    # a thin slab cannot take a heavy rain's batches without stalling: refused, naming the keys
    p = problems(method="rain", rain_rate=5e6, rain_slab_thickness=1.0)
    assert "fill.rain_slab_thickness = 1.0" in p and "above 0.3" in p


def _column_model(device, x_active, x_parked, radius_container=None, mu=0.5):
    mats = wd.MaterialTable()
    g = mats.add(wd.Material("glass", E=5e6, nu=0.45, density=2500.0))
    w = mats.add(wd.Material("wall", E=5e6, nu=0.45))
    mats.set_pair(g, g, e=0.6, mu=mu)
    mats.set_pair(g, w, e=0.6, mu=mu)
    b = wd.ModelBuilder(mats)
    b.add_plane((0, 0, 0), (0, 0, 1), w)
    if radius_container is not None:
        b.add_cylinder_wall((0, 0, 0), (0, 0, 1), radius_container, w, inside=True)
    b.add_particles(np.vstack([x_active, x_parked]), D / 2, g)
    return b.finalize(device)


def test_parked_beads_do_not_move_and_touch_nothing(device):
    # a parked bead overlapping an active one by 0.4 d exerts no force on it, gets none, has
    # no neighbours and does not move (nor fall) until its step; the sort puts parked beads
    # last; a due bead becomes active at its step with its velocity and enters the lists
    # (a rebuild in that step), and then falls under gravity
    active = np.array([[0.0, 0.0, D / 2], [3 * D, 0.0, D / 2]])
    parked = np.array([[0.6 * D, 0.0, D / 2 + 1e-9], [-3 * D, 0.0, 4 * D], [3 * D, 0.0, 1.1 * D + D / 2]])
    model = _column_model(device, active, parked)
    dt = 0.15 * wd.rayleigh_time(D / 2, 2500.0, 5e6, 0.45)
    sched = InsertionSchedule([2, 3, 4], [10**9, 40, 10**9], [[0, 0, 0], [0.1, 0.0, -0.2], [0, 0, 0]])
    sim = wd.Simulation(
        model, dt, wd.SimulationConfig(domain=((-0.02, -0.02, -0.002), (0.02, 0.02, 0.03)), check_every=10), insertion=sched
    )
    x0 = sim.positions()
    assert sim.parked_count() == 3 and sim.parked().tolist() == [False, False, True, True, True]
    assert np.all(sim.state.particle_parked.numpy()[-3:] == 1)  # sorted past the grid's last cell
    sim.run(30)
    assert sim.neighbor_pairs().size == 0
    diag = sim.diagnostics()
    assert diag["contacts_particle"] == 0
    x1, f = sim.positions(), sim.forces()
    np.testing.assert_array_equal(x1[2:], x0[2:])
    np.testing.assert_array_equal(sim.velocities()[2:], 0.0)
    np.testing.assert_array_equal(f[2:], 0.0)
    np.testing.assert_allclose(f[0], f[1], atol=1e-12)  # both rest on the floor alone
    nbr = sim.contacts.nbr_count.numpy()[sim.state.particle_parked.numpy() != 0]
    assert np.all(nbr == 0)
    builds = sim.rebuilds
    sim.run(10)  # step 40: bead 3 is due
    assert sim.parked().tolist() == [False, False, True, False, True]
    assert sim.rebuilds > builds
    v = sim.velocities()[3]
    assert abs(v[0] - 0.1) < 1e-12 and v[2] < -0.2  # set at step 40, then the second half kick's gravity
    sim.run(200)
    assert sim.positions()[3, 2] < x0[3, 2] - 0.2 * 200 * dt
    np.testing.assert_array_equal(sim.positions()[[2, 4]], x0[[2, 4]])
    with pytest.raises(ConfigError, match="still parked"):
        sim.end_insertion()


@pytest.fixture(scope="module")
def column():
    # 2000 beads rained into a 12 d wide container with friction, E = 5 MPa: at every batch
    # the active count and the newest batch's clearance are recorded
    dt = 0.15 * wd.rayleigh_time(D / 2, 2500.0, 5e6, 0.45)
    R, count, rate, v0 = 6 * D, 2000, 12000.0, 0.5
    height = count * math.pi * D**3 / 6 / (0.6 * math.pi * R**2)
    s = rain.slab(_fill(rate, v0), D, R, height, dt)
    x, sched = rain.schedule(np.random.default_rng(7), count, 0, dt, s, rate, v0, D)
    model = _column_model("cpu", np.zeros((0, 3)), x, radius_container=R)
    top = s.z_top + 5 * D
    cfg = wd.SimulationConfig(domain=((-R - D, -R - D, -D), (R + D, R + D, top)), check_every=s.steps)
    sim = wd.Simulation(model, dt, cfg, insertion=sched)
    steps = np.unique(sched.steps)
    t0 = time.perf_counter()
    rec = []
    for st in steps:
        sim.run(st - sim.step_count)
        xs, parked = sim.positions(), sim.parked()
        new = (sched.steps == st) & ~parked
        rec.append((sim.time, int((~parked).sum()), _min_gap(xs[new], xs[~parked & ~new]), _min_gap(xs[new])))
    fall = rain.fall_time(s.z_top, v0)
    sim.run(int(1.2 * fall / dt))
    for _ in range(60):  # settle: mean kinetic energy per bead below 1e-6 m g d, at most 0.6 s
        sim.run(500)
        m = 2500.0 * math.pi * D**3 / 6
        if sim.diagnostics()["kinetic_energy"] / count < 1e-6 * m * 9.81 * D:
            break
    sim.end_insertion()
    return dict(
        sim=sim, slab=s, sched=sched, rec=np.array(rec), rate=rate, R=R, count=count, dt=dt, secs=time.perf_counter() - t0
    )


def test_rained_column_count_and_mass_flow(column):
    # all 2000 inserted; the count leads rate x t by at most one batch (+ one bead of
    # rounding): the schedule inserts each period's beads at its start; the mass flow (slope
    # of the inserted mass against time) is the set rate x bead mass within 1 %, the
    # rounding of the cumulative counts being the only error
    rec, rate, s = column["rec"], column["rate"], column["slab"]
    t, n = rec[:, 0], rec[:, 1]
    assert n[-1] == column["count"] and column["sim"].parked_count() == 0
    lead = n - rate * t
    assert np.all(lead >= -1) and np.all(lead <= s.batch + 1.5), (lead.min(), lead.max(), s.batch)
    m = 2500.0 * math.pi * D**3 / 6
    flow = np.polyfit(t[:-1], n[:-1] * m, 1)[0]
    print(f"rained column: {len(t)} batches of {s.batch:.1f}, count - rate t in [{lead.min():.2f}, {lead.max():.2f}], ")
    print(f"mass flow {flow:.6g} kg/s (set {rate * m:.6g}, ratio {flow / (rate * m):.5f})")
    assert abs(flow / (rate * m) - 1) < 0.01, (flow, rate * m)


def test_rained_column_no_overlap_at_insertion(column):
    # at each activation, no new bead is closer than d to an active one nor to another new
    # one: zero overlap (the clearance condition of the batch period; the bed stays below)
    rec = column["rec"]
    print(f"rained column: closest new-to-active {rec[:, 2].min() / D:.4f} d, new-to-new {rec[:, 3].min() / D:.4f} d")
    assert np.nanmin(rec[:, 2]) >= D and np.nanmin(rec[:, 3]) >= D, (rec[:, 2].min(), rec[:, 3].min())


def test_rained_column_packing_fraction(column):
    # the bulk packing fraction (r < 0.8 R, 3 d above the floor to 3 d below the surface) of
    # a frictional rain is a random loose-to-poured packing: 0.55-0.64 (12 d wide: the wall's
    # layering lowers it a little)
    x = column["sim"].positions()
    zs = measure.free_surface(x, D, column["R"])
    phi = measure.packing_fraction(x, zs, D, column["R"], -1.0, 0.0)
    print(f"rained column: {column['count']} beads, surface {zs:.4f} m, packing fraction {phi:.4f}, {column['secs']:.1f} s")
    assert 0.55 <= phi <= 0.64, phi


# ---------------------------------------------------------------------------- end to end
def _tiny_rain(tmp_path, **output):
    with open(TINY) as fh:
        data = yaml.safe_load(fh)
    data["name"] = "tiny_rain"
    data["fill"] = {"method": "rain", "rain_rate": 8000.0, "rain_velocity": 0.3, "side_wall_mu_during_fill": 0.0}
    data["stirrer"]["turns"] = 0.25
    data["settle"] = {"max_time": 0.2}
    data["output"].update(snapshot_every_turns=0.25, **output)
    path = tmp_path / "tiny_rain.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def rain_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rain")
    path = _tiny_rain(tmp)
    out = str(tmp / "run.h5")
    t = time.perf_counter()
    summary = run_scenario(Scenario.from_yaml(str(path)), out, device="cpu")
    return {"yaml": path, "out": out, "summary": summary, "seconds": time.perf_counter() - t, "tmp": tmp}


def test_stirring_with_the_rain_fill_end_to_end(rain_run):
    s = rain_run["summary"]
    scn = Scenario.from_yaml(str(rain_run["yaml"]))
    assert s["rain_below_beads"] == scn.derived.beads_below_cylinder == s["rain_below_inserted"]
    assert s["rain_above_inserted"] == s["rain_above_beads"] == scn.derived.bead_count - s["rain_above_first_id"]
    assert s["bead_count"] == scn.derived.bead_count
    assert s["rain_mass_flow"] == pytest.approx(8000.0 * scn.derived.bead_mass)
    assert s["rain_slab_bottom"] == pytest.approx(scn.config.container.height + 5 * D)
    assert 0.52 <= s["packing_fraction_global"] <= 0.64, s["packing_fraction_global"]
    assert math.isfinite(s["drag_stationary"]) and s["drag_stationary"] > 0
    with h5py.File(rain_run["out"]) as h:
        assert h.attrs["status"] == "complete"
        assert h.attrs["rain_above_inserted"] == s["rain_above_inserted"]
        st = h["timeseries/stage"][:]
        assert set(np.unique(st)) >= {0, 2, 3, 4}
        assert "snapshots/0" in h
    print(f"tiny rain run: {rain_run['seconds']:.1f} s, packing fraction (global) {s['packing_fraction_global']:.4f}")


def test_pause_mid_rain_resumes_bitwise(rain_run, tmp_path, caplog):
    # paused inside pour_above with beads still parked: the checkpoint carries the schedule,
    # the resumed run continues it and ends bitwise where the uninterrupted run did
    s = rain_run["summary"]
    pause = (s["rain_above_first_step"] + s["rain_above_last_step"]) // 2
    scn = Scenario.from_yaml(str(rain_run["yaml"]))
    out = str(tmp_path / "paused.h5")
    r = pausing_runner(scn, out, pause, device="cpu")
    assert r.run()["paused"]
    parked = r.sim.parked_count()
    assert r.meta["stage"] == "pour_above" and parked > 0
    with caplog.at_level(logging.INFO, logger="warpdem"):
        resumed = Runner(scn, out, device="cpu").run(resume=True)
    assert resumed["rain_above_inserted"] == s["rain_above_inserted"]
    # the rain reports its progress: its first line after the resume counts the beads rained
    # in so far (at least those in at the pause) of the stage's total
    lines = [rec.getMessage() for rec in caplog.records if rec.getMessage().startswith("[3 pour_above (rain)]")]
    assert lines, [rec.getMessage() for rec in caplog.records]
    m = re.search(r"([0-9,]+) of ([0-9,]+) beads rained in", lines[0])
    rained, count = int(m.group(1).replace(",", "")), int(m.group(2).replace(",", ""))
    assert count == s["rain_above_beads"] and s["rain_above_beads"] - parked <= rained <= count, lines[0]
    # and what the skin costs: falling beads outrun half the skin, so the lists are rebuilt
    assert float(re.search(r"([0-9.]+) rebuilds/1000 steps", lines[-1]).group(1)) > 0, lines[-1]
    with h5py.File(rain_run["out"]) as a, h5py.File(out) as b:
        for k in TIMESERIES:
            np.testing.assert_array_equal(b["timeseries"][k][:], a["timeseries"][k][:], err_msg=k)
