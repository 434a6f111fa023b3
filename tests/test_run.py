"""The stirring experiment end to end on the CPU (scenarios/small/tiny.yaml, ~1,700 beads):
output layout, pouring without overlaps, torque balance, bitwise kill-and-resume."""

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
import yaml
from util import pausing_runner

from warpdem.engine import STANDARD_GRAVITY
from warpdem.io.checkpoint import read_checkpoint, write_checkpoint
from warpdem.io.output import TIMESERIES, Output, open_output
from warpdem.io.provenance import source_sha256
from warpdem.stirring.config import Scenario
from warpdem.stirring.progress import Throughput
from warpdem.stirring.runner import Runner, run_scenario, scenario_changes

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = os.path.join(ROOT, "scenarios", "small", "tiny.yaml")
CKPT_STEPS = 4000


def _tiny(tmp_path, **output):
    with open(TINY) as fh:
        data = yaml.safe_load(fh)
    data["output"].update(output)
    data.setdefault("fill", {})["side_wall_mu_during_fill"] = 0.0  # as the study runs: walls.mu at the rotation
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tiny")
    path = _tiny(tmp, checkpoint_every_steps=CKPT_STEPS, vtk=True)
    out = str(tmp / "run.h5")
    t = time.perf_counter()
    summary = run_scenario(Scenario.from_yaml(str(path)), out, device="cpu")
    return {"yaml": path, "out": out, "summary": summary, "seconds": time.perf_counter() - t, "tmp": tmp}


def test_output_layout(tiny_run):
    with h5py.File(tiny_run["out"]) as h:
        assert h.attrs["status"] == "complete"
        assert h.attrs["source_sha256"] == source_sha256()  # the code that wrote it (test_provenance.py)
        scn = json.loads(h.attrs["scenario"])
        assert scn["derived"]["dt"] == pytest.approx(h.attrs["dt"])
        for k in (
            "bead_count",
            "packing_fraction_global",
            "free_surface_height",
            "depth_over_L",
            "drag_first_half_turn",
            "drag_stationary",
            "drag_first_half_turn_dimensionless",
            "drag_stationary_dimensionless",
        ):
            assert k in h.attrs, k
        n = int(h.attrs["bead_count"])
        ts = h["timeseries"]
        rows = len(ts["time"])
        for k in TIMESERIES:
            assert len(ts[k]) == rows
        rot = ts["stage"][:] == 4
        assert ts["turns"][:][rot][-1] == pytest.approx(1.5, abs=0.01)
        # drag_force = 4 torque_z / L (definition, exact in float64)
        np.testing.assert_allclose(ts["drag_force"][:], 4 * ts["torque_z"][:] / 0.016, rtol=1e-12)
        snaps = h["snapshots"]
        assert len(snaps) == 4  # turns 0, 0.5, 1.0 and the end
        s = snaps["1"]
        assert s.attrs["turns"] == pytest.approx(0.5, abs=0.01)
        assert s["positions"].shape == (n, 3) and s["positions"].dtype == np.float64
        c = s["contacts"]
        kinds = np.bincount(c["kind"][:], minlength=3)
        assert kinds[0] > n and kinds[1] > 0 and kinds[2] > 0  # bead-bead, wall and stirrer contacts
        # the branch vector of a bead-bead contact is x_i - x_j, of length < d
        pp = c["kind"][:] == 0
        x = s["positions"][:]
        np.testing.assert_allclose(c["branch"][:][pp], x[c["id_i"][:][pp]] - x[c["id_j"][:][pp]], atol=1e-6)
    vtk = os.path.splitext(tiny_run["out"])[0] + "_vtk"
    assert sorted(os.listdir(vtk))[:2] == ["particles_00000.vtp", "particles_00001.vtp"]


def test_pouring_lattice_has_no_overlaps(tiny_run):
    # Inserted beads never overlap: the lattice spacing minus twice the jitter exceeds d.
    scn = Scenario.from_yaml(str(tiny_run["yaml"]))
    r = Runner(scn, str(tiny_run["tmp"] / "unused.h5"), device="cpu")
    r.with_mesh = True  # the second pour avoids the stirrer
    x = r.lattice(1500, 0.0015)
    d = scn.resolved["beads"]["d"]
    diff = x[:, None, :] - x[None, :, :]
    dist = np.sqrt((diff**2).sum(-1)) + np.eye(len(x)) * 1e9
    assert dist.min() > 1.0 * d
    st = scn.resolved["stirrer"]
    a = np.array([-st["length"] / 2, 0, scn.resolved["derived"]["axis_height"]])
    seg = np.clip((x[:, 0] - a[0]) / st["length"], 0, 1)
    to_axis = np.linalg.norm(x - (a + seg[:, None] * np.array([st["length"], 0, 0])), axis=1)
    assert to_axis.min() > 0.5 * st["diameter"] + 0.5 * d  # clear of the stirrer
    assert np.hypot(x[:, 0], x[:, 1]).max() < scn.resolved["derived"]["container_radius"] - 0.5 * d


def test_torque_balance(tiny_run):
    # Angular momentum of the beads about the axis: dL_z/dt = (torque of the stirrer on the
    # beads) - (torque of the beads on the container). Averaged over the rotation (rows are
    # single-step samples, ~300 of them): balance to 2 % of the stirrer torque.
    with h5py.File(tiny_run["out"]) as h:
        ts = h["timeseries"]
        rot = ts["stage"][:] == 4
        tq = ts["torque_z"][:][rot]
        tw = ts["wall_torque_z"][:][rot]
        L = ts["angular_momentum_z"][:][rot]
        t = ts["time"][:][rot]
    dldt = (L[-1] - L[0]) / (t[-1] - t[0])
    assert tq.mean() > 0
    assert abs(tq.mean() - tw.mean() - dldt) < 0.02 * tq.mean()


def test_weight_carried_before_rotation(tiny_run):
    # settled bed: floor + side wall carry the weight of the beads (0.5 %); the stirrer, at
    # rest, carries the rest (its force_z is the load on it).
    with h5py.File(tiny_run["out"]) as h:
        ts = h["timeseries"]
        settle = np.nonzero(ts["stage"][:] == 3)[0][-1]
        n = int(h.attrs["bead_count"])
        load = ts["floor_load"][settle] + ts["wall_load"][settle] - ts["force_z"][settle]
    weight = n * 2500.0 * math.pi * (2e-3) ** 3 / 6 * STANDARD_GRAVITY
    assert load == pytest.approx(weight, rel=5e-3)


def test_frictionless_side_wall_fill_then_friction(tiny_run):
    # fill.side_wall_mu_during_fill = 0: the side wall's normal is radial (n_z = 0 exactly) and a
    # frictionless contact has no tangential force, so the side wall carries exactly none of the
    # weight until stage settle_wall gives it walls.mu = 0.5 (step side_wall_friction_from_step);
    # from then on the settling creep and the stirring load it vertically.
    with h5py.File(tiny_run["out"]) as h:
        ts = h["timeseries"]
        step, wall = ts["step"][:], ts["wall_load"][:]
        n = int(h.attrs["bead_count"])
        k = int(h.attrs["side_wall_friction_from_step"])
    weight = n * 2500.0 * math.pi * (2e-3) ** 3 / 6 * STANDARD_GRAVITY
    assert 0 < k < step[-1]
    assert np.all(wall[step <= k] == 0.0)
    assert np.abs(wall[step > k]).max() > 1e-3 * weight


def test_kill_and_resume_is_bitwise(tiny_run, tmp_path):
    # A subprocess is killed (SIGKILL) after a checkpoint more than half a turn into the
    # rotation (the beads then lie where the stirrer's initial pose was: a resume must not check
    # the set-up evaluation at that pose), resumed with --resume, and its time series and drag
    # summary equal the uninterrupted run bitwise (CPU kernels are serial). The pause test below
    # covers a stop during the fill.
    path = _tiny(tmp_path, checkpoint_every_steps=CKPT_STEPS, vtk=True)
    out = str(tmp_path / "killed.h5")
    cmd = [sys.executable, "-m", "warpdem", "run", str(path), "-o", out, "--device", "cpu"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    ckpt = out + ".ckpt"
    last = None
    deadline = time.time() + 600
    while time.time() < deadline and p.poll() is None:
        if os.path.exists(ckpt) and os.path.getmtime(ckpt) != last:
            last = os.path.getmtime(ckpt)
            try:
                with np.load(ckpt) as z:
                    meta = json.loads(str(z["meta"]))
                    t = float(z["exact/state.time"][0])
            except (OSError, ValueError, KeyError):  # replaced while being read
                continue
            if meta["t_rot0"] is not None and t - meta["t_rot0"] > 0.5:  # 1 turn/s
                break
        time.sleep(0.05)
    assert p.poll() is None, "the run ended before it could be killed"
    p.send_signal(signal.SIGKILL)
    p.wait()
    with np.load(ckpt) as z:
        stage = json.loads(str(z["meta"]))["stage"]
    r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "resumed from" in r.stderr
    with h5py.File(tiny_run["out"]) as a, h5py.File(out) as b:
        for k in TIMESERIES:
            np.testing.assert_array_equal(b["timeseries"][k][:], a["timeseries"][k][:], err_msg=k)
        for k in ("drag_first_half_turn", "drag_stationary", "packing_fraction_global", "free_surface_height"):
            assert b.attrs[k] == a.attrs[k]
        assert sorted(b["snapshots"].keys()) == sorted(a["snapshots"].keys())
        np.testing.assert_array_equal(b["snapshots/3/positions"][:], a["snapshots/3/positions"][:])
    assert stage == "rotate"


def test_max_wall_pauses_with_a_checkpoint_and_resumes_bitwise(tiny_run, tmp_path):
    # `--max-wall` stops at the first step boundary past the budget with a fresh checkpoint
    # (exit code 3, status "paused"); a resume under the same budget pauses again further on,
    # and the rows so far equal the uninterrupted run's first rows bitwise.
    path = _tiny(tmp_path, checkpoint_every_steps=CKPT_STEPS, vtk=True)
    out = str(tmp_path / "paused.h5")
    cmd = [sys.executable, "-m", "warpdem", "run", str(path), "-o", out, "--device", "cpu", "--max-wall", "2"]
    steps = []
    for extra in ([], ["--resume"]):
        r = subprocess.run(cmd + extra, capture_output=True, text=True, timeout=300)
        assert r.returncode == 3, r.stderr[-2000:]
        assert "--resume" in r.stderr
        with h5py.File(out) as h:
            assert h.attrs["status"] == "paused"
            steps.append(int(h["timeseries/step"][-1]))
    assert steps[1] > steps[0] > 0
    with h5py.File(tiny_run["out"]) as a, h5py.File(out) as b:
        n = len(b["timeseries/step"])
        for k in TIMESERIES:
            np.testing.assert_array_equal(b["timeseries"][k][:], a["timeseries"][k][:n], err_msg=k)


def test_pause_on_a_settle_check_step_resumes_bitwise(tiny_run, tmp_path):
    # A pause lands on a step where the settling loop checks the kinetic energy only now and
    # then by chance (a CI run paused on the step where the pour's check succeeds and resumed
    # one check late). Pause exactly there, then a few rows into the next stage: the rows
    # equal the uninterrupted run's bitwise.
    with h5py.File(tiny_run["out"]) as a:
        stage, step = a["timeseries/stage"][:], a["timeseries/step"][:]
    last_pour = int(np.nonzero(stage == 0)[0][-1])
    assert stage[last_pour + 1] == 2  # place_cylinder writes no row
    out = str(tmp_path / "paused.h5")
    scn = Scenario.from_yaml(str(tiny_run["yaml"]))
    for resume, at in ((False, step[last_pour]), (True, step[last_pour + 3])):
        r = pausing_runner(scn, out, int(at), device="cpu")
        assert r.run(resume=resume).get("paused")
        assert r.sim.step_count == at
    with h5py.File(tiny_run["out"]) as a, h5py.File(out) as b:
        n = len(b["timeseries/step"])
        assert n == last_pour + 4
        for k in TIMESERIES:
            np.testing.assert_array_equal(b["timeseries"][k][:], a["timeseries"][k][:n], err_msg=k)


def test_resume_refuses_a_changed_scenario(tiny_run, tmp_path):
    data = yaml.safe_load(open(tiny_run["yaml"]))
    data["stirrer"]["rate"] = 1.5
    changed = tmp_path / "changed.yaml"
    changed.write_text(yaml.safe_dump(data))
    out = tmp_path / "r.h5"
    shutil.copy(tiny_run["out"], out)
    shutil.copy(tiny_run["out"] + ".ckpt", str(out) + ".ckpt")
    r = subprocess.run(
        [sys.executable, "-m", "warpdem", "run", str(changed), "-o", str(out), "--resume", "--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 2 and "the scenario differs" in r.stderr and "stirrer.rate" in r.stderr
    i = subprocess.run([sys.executable, "-m", "warpdem", "info", tiny_run["out"]], capture_output=True, text=True, timeout=120)
    assert i.returncode == 0 and "status: complete" in i.stdout and "drag_stationary" in i.stdout


def test_unstable_run_stops_keeps_checkpoint_and_exits_nonzero(tmp_path):
    # an overlap limit far below the impact overlaps of pouring: the run must stop at once,
    # say why and which setting, mark the output as failed and keep its checkpoint
    data = yaml.safe_load(open(TINY))
    data["engine"] = {"max_overlap_fraction": 1e-4}
    path = tmp_path / "unstable.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "u.h5"
    r = subprocess.run(
        [sys.executable, "-m", "warpdem", "run", str(path), "-o", str(out), "--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 1
    assert "max_overlap_fraction = 0.0001" in r.stderr and "last checkpoint" in r.stderr
    assert os.path.exists(str(out) + ".ckpt")
    with h5py.File(out) as h:
        assert h.attrs["status"].startswith("failed") and "max_overlap_fraction" in h.attrs["status"]
    # the stop threshold is one of the keys a resume may change: with it raised the run goes on
    data["engine"] = {"max_overlap_fraction": 0.1}
    path.write_text(yaml.safe_dump(data))
    p = subprocess.Popen(
        [sys.executable, "-m", "warpdem", "run", str(path), "-o", str(out), "--resume", "--device", "cpu"],
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = []
    try:
        for line in p.stderr:
            lines.append(line)
            if line.startswith("[1 pour_below] t ="):  # stepping again, past the step that stopped it
                break
        p.send_signal(signal.SIGINT)  # Ctrl-C: exit status 130, the output says so, the checkpoint stays
        assert p.wait(timeout=120) == 130
    finally:
        p.kill()
        p.wait()
    text = "".join(lines)
    assert "resuming with engine.max_overlap_fraction: 0.0001 -> 0.1" in text and "resumed from" in text, text[-2000:]
    assert lines[-1].startswith("[1 pour_below] t =")
    assert os.path.exists(str(out) + ".ckpt")
    with h5py.File(out) as h:
        assert "engine.max_overlap_fraction: 0.0001 -> 0.1" in h.attrs["resume_changes"]
        assert h.attrs["status"] == "interrupted"


def test_scenario_changes_a_resume_may_make():
    old = json.dumps(
        {
            "beads": {"E": 5e6, "d": 2e-3},
            "engine": {"max_overlap_fraction": 0.1, "skin": 0.2},
            "output": {"progress_every_seconds": 5},
        }
    )
    new = json.loads(old)
    new["engine"]["max_overlap_fraction"] = 0.3
    new["output"]["progress_every_seconds"] = 30
    assert scenario_changes(old, json.dumps(new)) == (
        [],
        ["engine.max_overlap_fraction: 0.1 -> 0.3", "output.progress_every_seconds: 5 -> 30"],
    )
    new["beads"]["E"] = 5e7
    new["engine"]["skin"] = 0.3
    blocking, _ = scenario_changes(old, json.dumps(new))
    assert blocking == ["beads.E", "engine.skin"]
    # a key the schema gained after the checkpoint was written blocks only when set away from its default
    newer = json.loads(old)
    newer["output"]["timeseries_every"] = 100
    assert scenario_changes(old, json.dumps(newer)) == ([], [])
    newer["output"]["timeseries_every"] = 200
    assert scenario_changes(old, json.dumps(newer))[0] == ["output.timeseries_every"]
    # the capacities may be raised (a run stopped by an overflow goes on), and the folder of the file may change
    moved = json.loads(old)
    moved["engine"]["max_mesh_contacts"] = 8
    assert scenario_changes(json.dumps(dict(json.loads(old), base_dir="/a")), json.dumps(dict(moved, base_dir="/b"))) == (
        [],
        ["engine.max_mesh_contacts: None -> 8"],
    )
    # a key the schema lost (the switchable pair walks) is no change when it was left at null
    older = json.loads(old)
    older["engine"]["pair_once"] = None
    assert scenario_changes(json.dumps(older), old) == ([], [])


def test_timeseries_is_appended_in_place(tiny_run):
    # resizable chunked datasets with their units: each flush appends, none is re-created
    with h5py.File(tiny_run["out"]) as h:
        ts = h["timeseries"]
        for k in TIMESERIES:
            assert ts[k].maxshape == (None,) and ts[k].chunks is not None, k
            assert ts[k].attrs["unit"] == ts.attrs[f"unit_{k}"]


def test_analyze_writes_fields_and_refuses_files_without_snapshots(tiny_run, tmp_path):
    out = tmp_path / "a.h5"
    shutil.copy(tiny_run["out"], out)
    r = subprocess.run(
        [sys.executable, "-m", "warpdem", "analyze", str(out), "--window", "stationary", "--grid", "6x6x10"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    r = subprocess.run(
        [sys.executable, "-m", "warpdem", "analyze", str(out), "--window", "2:1"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2 and "--window = '2:1'" in r.stderr
    with h5py.File(out, "a") as h:
        g = h["analysis/stationary_rotating"]
        assert g["stress"].shape == (360, 3, 3) and g["pressure"].shape == (360,)
        assert g.attrs["snapshots"] == 2  # turns 1.0 and 1.5 lie in the last stationary_turns = 0.75
        P, valid = g["pressure"][:], g["valid"][:]
        assert valid.any() and not valid.all()  # the stirrer and the walls mask some points
        # coarse-grained pressure is the trace of a compressive stress: positive in the bed
        assert np.all(P[valid] > -1.0)
        np.testing.assert_allclose(np.trace(g["stress"][:], axis1=1, axis2=2) / 3, P, rtol=1e-12, atol=1e-12)
        # the simulation groups are untouched
        assert len(h["snapshots"]) == 4 and h.attrs["status"] == "complete"
        del h["snapshots"]
        h.create_group("snapshots")
    r = subprocess.run([sys.executable, "-m", "warpdem", "analyze", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "has no snapshots" in r.stderr


def test_plots_are_written_and_not_blank(tiny_run, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "p.h5"
    shutil.copy(tiny_run["out"], out)
    r = subprocess.run(
        [sys.executable, "-m", "warpdem", "plot", str(out), "--figure", "profiles"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2 and "has no analysis" in r.stderr
    assert (
        subprocess.run(
            [sys.executable, "-m", "warpdem", "analyze", str(out), "--grid", "6x6x10"], capture_output=True, timeout=300
        ).returncode
        == 0
    )
    mpimg = pytest.importorskip("matplotlib.image")
    for fig in ("drag", "profiles", "pressure-map", "ellipses"):
        png = tmp_path / f"{fig}.png"
        r = subprocess.run(
            [sys.executable, "-m", "warpdem", "plot", str(out), "--figure", fig, "-o", str(png)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr[-1500:]
        img = mpimg.imread(png)
        assert img.shape[0] > 100 and img[..., :3].std() > 0.05  # drawn, not a blank canvas


def test_output_appends_to_a_file_with_fixed_size_time_series(tmp_path):
    # files written with fixed-size datasets (results/) read as before; a resumed run's first
    # write turns each into a resizable one holding the same rows, then appends in place
    path = str(tmp_path / "old.h5")
    with h5py.File(path, "w") as h:
        h.attrs["scenario"] = "{}"
        g = h.create_group("timeseries")
        for k in TIMESERIES:
            g.create_dataset(k, data=np.arange(3, dtype=np.int64 if k == "step" else np.float64))
        h.create_group("snapshots")
    out = Output(path)
    out.rows_written = 3
    rows = {k: [0, 1, 2, 3, 4] for k in TIMESERIES}
    out.write(rows, {"stage": "rotate"}, status="running")
    rows = {k: v + [5] for k, v in rows.items()}
    out.write(rows, {})
    with open_output(path) as h:
        for k in TIMESERIES:
            np.testing.assert_array_equal(h["timeseries"][k][:], np.arange(6), err_msg=k)
            assert h["timeseries"][k].maxshape == (None,)
        assert h.attrs["status"] == "running" and h.attrs["stage"] == "rotate"


def test_checkpoint_is_written_atomically_and_read_back(tmp_path):
    path = str(tmp_path / "c.ckpt")
    write_checkpoint(path, {"stage": "rotate", "n": np.int64(3), "x": np.float64(0.5)}, {"a/b": np.arange(4.0)})
    meta, arrays = read_checkpoint(path)
    assert meta == {"stage": "rotate", "n": 3, "x": 0.5}
    np.testing.assert_array_equal(arrays["a/b"], np.arange(4.0))
    assert not os.path.exists(path + ".tmp")


def test_progress_counts_the_rebuilds_of_its_own_steps():
    sim = SimpleNamespace(model=SimpleNamespace(particle_count=10), step_count=5000, rebuilds=7)
    speed = Throughput(sim)
    assert speed.text(1.0e6) == "1.000e+06 particle-steps/s, 0.00 rebuilds/1000 steps"  # no step yet
    sim.step_count, sim.rebuilds = 7000, 10  # 3 rebuilds in the 2,000 steps since it started
    assert speed.text(2.5e6) == "2.500e+06 particle-steps/s, 1.50 rebuilds/1000 steps"
