"""Sweeps (issue 21): a sweep file's points, their runs as Dask tasks (a local cluster of 2 CPU
workers, points that run as `python -m warpdem run` subprocesses), resume, refusal of bad points,
the results table, and the study sweep files against the scenarios they replace.

The runs are the tiny scenario cut down further (d = 3 mm: about 500 beads, 0.05 turn, short
settling): about 10 s each on one core. One module fixture runs them once: a 1-point sweep
paused by --max-wall, then the 2x2 sweep that contains that point (three fresh runs and the
resumed one), then the same command again (nothing to run)."""

import glob
import json
import os
import re
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
import yaml

pytest.importorskip("distributed", reason="warpdem sweep needs Dask distributed (pip install -e '.[sweep]')")

from warpdem.analysis.runfile import ROTATE_ROW_STAGE  # noqa: E402
from warpdem.stirring.protocol import STAGES  # noqa: E402
from warpdem.sweep.run import in_order, output_status, run_sweep, worker_devices  # noqa: E402
from warpdem.sweep.spec import SweepError, auto_name, expand, load_sweep, resolved_point  # noqa: E402
from warpdem.sweep.table import collect  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = os.path.join(ROOT, "scenarios", "small", "tiny.yaml")
STUDY = os.path.join(ROOT, "scenarios", "study")
FAST = {
    "beads.d": 3.0e-3,
    "stirrer.turns": 0.05,
    "time_step.rayleigh_fraction": 0.25,
    "settle.max_time": 0.05,
    "output.snapshot_every_turns": 0,
    "output.timeseries_every": 50,
    "output.progress_every_seconds": 2,
}
TURNS = FAST["stirrer.turns"]
GRID = {"beads.E": [5.0e6, 1.0e7], "seed": [1, 2]}
NAMES = [
    "t__beads.E=5e+06__seed=1",
    "t__beads.E=5e+06__seed=2",
    "t__beads.E=1e+07__seed=1",
    "t__beads.E=1e+07__seed=2",
]


def _sweep_file(path, grid, **extra):
    spec = {"base": TINY, "name": "t", "set": FAST, "grid": grid, **extra}
    with open(path, "w") as fh:
        yaml.safe_dump(spec, fh, sort_keys=False)
    return str(path)


def _mtimes(out):
    return {p: os.path.getmtime(p) for p in glob.glob(os.path.join(out, "*.h5")) + glob.glob(os.path.join(out, "*.log"))}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sweep")
    out = str(tmp / "out")
    lines = {"pause": [], "run": [], "again": []}
    # one point of the grid (same name, same scenario), paused by a sweep --max-wall of 1 s (the
    # run gets what is left when it starts, less than the few seconds it needs)
    one = _sweep_file(tmp / "one.sweep.yaml", {"beads.E": [5.0e6], "seed": [1]})
    rc_pause = run_sweep(one, out, workers=1, device="cpu", max_wall=1.0, progress_every=5, log=lines["pause"].append)
    paused = {n: output_status(os.path.join(out, n + ".h5")) for n in NAMES}
    # the paused point's output removed, its checkpoint kept (as one moved from another machine)
    os.remove(os.path.join(out, NAMES[0] + ".h5"))
    full = _sweep_file(tmp / "t.sweep.yaml", GRID)
    t0 = time.time()
    rc_run = run_sweep(full, out, workers=2, device="cpu", progress_every=5, log=lines["run"].append)
    wall = time.time() - t0
    before = _mtimes(out)
    rc_again = run_sweep(full, out, workers=2, device="cpu", log=lines["again"].append)
    return {
        "out": out,
        "rc": {"pause": rc_pause, "run": rc_run, "again": rc_again},
        "paused": paused,
        "lines": lines,
        "wall": wall,
        "mtimes": (before, _mtimes(out)),
    }


def test_sweep_runs_every_point_on_a_local_cluster(swept):
    assert swept["rc"]["run"] == 0, "\n".join(swept["lines"]["run"])
    for n in NAMES:
        assert output_status(os.path.join(swept["out"], n + ".h5")) == "complete"
        assert os.path.exists(os.path.join(swept["out"], n + ".yaml"))
    text = "\n".join(swept["lines"]["run"])
    assert "local cluster of 2 workers" in text and "scheduler tcp://" in text
    assert "sweep: 4/4 complete, 0 running, 0 queued, 0 failed, 0 paused" in text
    # the point's scenario name is its sweep name (what the output stores)
    with open(os.path.join(swept["out"], NAMES[2] + ".yaml")) as fh:
        assert yaml.safe_load(fh)["name"] == NAMES[2]


def test_paused_point_resumes_from_its_checkpoint(swept):
    assert swept["rc"]["pause"] == 3, "\n".join(swept["lines"]["pause"])
    assert swept["paused"][NAMES[0]] == "paused", "\n".join(swept["lines"]["pause"])
    assert all(swept["paused"][n] is None for n in NAMES[1:])
    # the pause line says where the point stands: its stage, simulated time and turns of the total
    pause = [line for line in swept["lines"]["pause"] if f"{NAMES[0]} paused after" in line]
    assert len(pause) == 1, "\n".join(swept["lines"]["pause"])
    m = re.search(r"in stage (\w+) at t = ([0-9.e+-]+) s, ([0-9.]+) of ([0-9.]+) turns \(checkpoint written", pause[0])
    assert m, pause[0]
    stage, t_sim, turns, total = m.group(1), float(m.group(2)), float(m.group(3)), float(m.group(4))
    assert stage in STAGES and t_sim > 0 and 0 <= turns < total == TURNS, pause[0]
    with open(os.path.join(swept["out"], NAMES[0] + ".log")) as fh:
        log = fh.read()
    starts = [line for line in log.splitlines() if line.startswith("sweep: ") and " start " in line]
    assert len(starts) == 2 and "resume" in starts[1] and "--resume" in starts[1]
    assert f"{NAMES[0]} complete" in "\n".join(swept["lines"]["run"])
    # its output was removed after the pause: the resume rebuilt it from the checkpoint
    with h5py.File(os.path.join(swept["out"], NAMES[0] + ".h5"), "r") as h:
        assert "rebuilt_from_checkpoint" in h.attrs


def test_finished_sweep_runs_nothing_again(swept):
    assert swept["rc"]["again"] == 0
    assert any("4 complete, 0 to resume, 0 to start" in line for line in swept["lines"]["again"])
    assert any("nothing to run" in line for line in swept["lines"]["again"])
    assert not any("local cluster" in line for line in swept["lines"]["again"])
    before, after = swept["mtimes"]
    assert before == after


def test_table_has_one_row_per_point(swept):
    df = collect(swept["out"])
    assert list(df["name"]) == NAMES
    assert list(df["beads.E"]) == [5e6, 5e6, 1e7, 1e7] and list(df["seed"]) == [1, 2, 1, 2]
    assert set(df["status"]) == {"complete"}
    assert (df["bead_count"] > 100).all() and (df["drag_stationary"] > 0).all()
    assert (df["depth_over_L"] > 0).all() and df["side_wall_load_fraction"].notna().all()
    for col in ("packing_fraction", "drag_first_half_turn", "drag_first_half_turn_dimensionless", "wall_weight_fraction"):
        assert col in df.columns
    assert os.path.exists(os.path.join(swept["out"], "table.csv"))
    with open(os.path.join(swept["out"], "table.md")) as fh:
        assert sum(1 for line in fh if line.startswith("| t__")) == 4
    from warpdem.sweep.__main__ import main  # noqa: PLC0415  (what `warpdem table DIR` runs)

    assert main(["table", swept["out"]]) == 0 and main(["table", os.path.join(swept["out"], "nosuch")]) == 2


def test_each_call_records_its_particle_steps(swept):
    """DIR/calls.jsonl: one line per call that ran points (the paused one, the full one; not
    the call with nothing to run), each point's particle-steps of that call, turns and rate,
    and the call's aggregate rate (issue 22's scaling report)."""
    import h5py  # noqa: PLC0415

    with open(os.path.join(swept["out"], "calls.jsonl")) as fh:
        records = [json.loads(line) for line in fh]
    assert len(records) == 2
    assert [(p["name"], p["state"]) for p in records[0]["points"]] == [(NAMES[0], "paused")]
    full = records[1]
    assert sorted(p["name"] for p in full["points"]) == sorted(NAMES) and {p["state"] for p in full["points"]} == {"complete"}
    assert full["workers"] == 2 and full["devices"] and all(d.startswith("cpu") for d in full["devices"])
    for p in full["points"]:
        assert p["particle_steps"] > 0 and p["wall"] > 0 and p["rate"] == pytest.approx(p["particle_steps"] / p["wall"], rel=0.01)
        assert p["turns"] == pytest.approx(FAST["stirrer.turns"], abs=0.01)
        if p["name"] == NAMES[0]:
            continue  # resumed: its attempt re-ran the steps after its checkpoint
        with h5py.File(os.path.join(swept["out"], p["name"] + ".h5"), "r") as h:
            beads = int(h.attrs["bead_count"])
            step = h["timeseries/step"][:]
            stage = h["timeseries/stage"][:]
            assert int(h.attrs["attempt_particle_steps"]) == p["particle_steps"]
        # every step ran at most the final bead count (the pours insert in parts), the rotation all of it
        rotation = step[stage == 4]
        assert beads * (rotation[-1] - rotation[0]) <= p["particle_steps"] <= beads * step[-1]
    assert full["particle_steps"] == sum(p["particle_steps"] for p in full["points"])
    assert full["aggregate_rate"] == pytest.approx(full["particle_steps"] / full["wall"], rel=0.01)
    assert 0 < full["gpus_busy"] <= full["workers"] * 1.25
    assert any(line.startswith("sweep: this call ran 4 points on 2 workers") for line in swept["lines"]["run"])


def test_call_record_tells_the_gpus_apart():
    """Local workers each see their GPU as cuda:0: the record names CUDA_VISIBLE_DEVICES; two
    runs of 1e9 particle-steps/s side by side for 100 s of a 100 s call keep 2 workers busy."""
    from warpdem.sweep import calls  # noqa: PLC0415

    def ran(name, gpu):
        return {
            "name": name,
            "state": "paused",
            "wall": 100.0,
            "particle_steps": 10**11,
            "turns": 1.5,
            "gpu": "cuda:0 (NVIDIA H100 80GB HBM3)",
            "visible_devices": gpu,
            "skipped": False,
        }

    deferred = {"name": "c", "state": "deferred", "wall": 0.0, "skipped": True}
    rec = calls.summarise([ran("a", "0"), ran("b", "1"), deferred], wall=100.0, start=0.0, host="h", workers=2)
    assert [p["name"] for p in rec["points"]] == ["a", "b"]
    assert rec["devices"] == [f"cuda:0 (NVIDIA H100 80GB HBM3) [CUDA_VISIBLE_DEVICES={k}]" for k in (0, 1)]
    assert rec["particle_steps"] == 2 * 10**11 and rec["aggregate_rate"] == rec["mean_point_rate"] * 2 == 2e9
    assert rec["gpus_busy"] == 2.0 and rec["start"] == "1970-01-01T00:00:00Z"


def test_bad_points_are_refused_before_anything_runs(tmp_path):
    bad = _sweep_file(
        tmp_path / "bad.sweep.yaml",
        {"beads.E": [5.0e6, 1.0e20], "stirrer.depth": [0.01, 0.5]},
        zip={"stirrer.colour": ["red"]},
    )
    lines = []
    out = str(tmp_path / "out")
    assert run_sweep(bad, out, workers=1, device="cpu", log=lines.append) == 2
    text = "\n".join(lines)
    assert "t__beads.E=1e+20__stirrer.colour=red__stirrer.depth=0.01: beads.E = 1e+20: allowed range" in text
    assert sum(line.strip().startswith("stirrer.colour: unknown key (allowed: length,") for line in lines) == 1
    assert "t__beads.E=5e+06__stirrer.colour=red__stirrer.depth=0.5: stirrer.depth = 0.5" in text  # all at once
    assert not os.path.exists(out)
    with pytest.raises(SweepError) as exc:
        expand({"base": {"seed": 1}, "grid": {"nosuch.key": [1]}, "zip": {"seed": [1, 2], "beads.E": [5e6]}})
    problems = "\n".join(exc.value.problems)
    assert "zip: the lists must have one length" in problems
    assert "nosuch.key: unknown key 'nosuch'" in problems


def test_failed_point_is_reported_with_its_log(tmp_path):
    """What a worker does with a point the run refuses (exit status 2): failed, the log's last lines."""
    from warpdem.sweep.run import run_point  # noqa: PLC0415

    point = {"name": "broken", "beads": {"d": 2e-3, "E": 5e6}, "container": {"diameter": 0.028, "height": 0.02}}
    point["stirrer"] = {"length": 0.016, "diameter": 0.00533, "depth": 0.01, "turns": -1}
    paths = {k: str(tmp_path / f"broken{ext}") for k, ext in (("yaml", ".yaml"), ("output", ".h5"), ("log", ".log"))}
    paths["checkpoint"] = paths["output"] + ".ckpt"
    with open(paths["yaml"], "w") as fh:
        yaml.safe_dump(point, fh)
    r = run_point("broken", paths, device="cpu")
    assert r["state"] == "failed" and r["rc"] == 2
    assert "stirrer.turns = -1" in r["error"] and "exit status 2" in open(paths["log"]).read()
    # the sweep's --max-wall is spent: the point is not started
    r = run_point("broken", paths, device="cpu", max_wall=600, deadline=time.time() + 10)
    assert r["state"] == "deferred" and open(paths["log"]).read().count(" start broken ") == 1


def test_progress_counts_points_not_started_apart_from_paused_ones():
    """A point deferred for lack of --max-wall has no checkpoint; the line must not call it paused."""
    from warpdem.sweep.run import Progress  # noqa: PLC0415

    p = Progress(total=5, slots=1, log=print)
    for state in ("complete", "paused", "deferred", "deferred"):
        p.add({"state": state, "wall": 10.0, "skipped": state == "deferred"})
    line = p.line(running=0)
    assert "1/5 complete, 0 running, 1 queued, 0 failed, 1 paused, 2 not started (" in line
    p = Progress(total=2, slots=1, log=print)
    p.add({"state": "interrupted", "wall": 1.0})
    assert "0 failed, 1 paused (" in p.line(running=1)


def test_names_grid_zip_points_and_aliases():
    spec = {
        "base": {k: v for k, v in yaml.safe_load(open(TINY)).items() if k != "name"},
        "name": "p",
        "grid": {"stirrer.depth_over_L": [0.75, 0.8], "beads.E": ["5e6"]},  # YAML 1.1 reads 5e6 as a string
        "zip": {"seed": [1, 2]},
        "points": [{"name": "extra", "beads.mu": 0.3}],
        "names": {"p__beads.E=5e+06__seed=2__stirrer.depth_over_L=0.8": "deep2"},
    }
    sweep = expand(spec, validate=False)
    assert sweep.names == [
        "p__beads.E=5e+06__seed=1__stirrer.depth_over_L=0.75",
        "p__beads.E=5e+06__seed=2__stirrer.depth_over_L=0.75",
        "p__beads.E=5e+06__seed=1__stirrer.depth_over_L=0.8",
        "deep2",
        "extra",
    ]
    assert expand(spec, validate=False).names == sweep.names  # deterministic
    p = sweep.points[2]
    assert p.data["stirrer"]["depth"] == 0.0128 and p.data["beads"]["E"] == 5e6 and p.data["name"] == p.name
    assert sweep.points[4].data["beads"]["mu"] == 0.3 and sweep.points[4].overrides == {"beads.mu": 0.3}
    assert auto_name("a b", {"x": 1.5, "a/b": "c d"}) == "a-b__a-b=c-d__x=1.5"
    templ = expand(dict(spec, name="E{beads.E:g}_s{seed}_h{stirrer.depth_over_L}", names={}, points=None), validate=False)
    assert templ.names == ["E5e+06_s1_h0.75", "E5e+06_s2_h0.75", "E5e+06_s1_h0.8", "E5e+06_s2_h0.8"]
    with pytest.raises(SweepError, match="2 points have this name"):  # a template that leaves a key out
        expand(dict(spec, name="E{beads.E:g}_s{seed}", names={}, points=None), validate=False)


def test_workers_one_per_gpu_or_cpu(monkeypatch):
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "2,3")
    assert worker_devices(None, None) == [
        {"CUDA_VISIBLE_DEVICES": "2", "WARPDEM_SWEEP_DEVICE": "cuda:0"},
        {"CUDA_VISIBLE_DEVICES": "3", "WARPDEM_SWEEP_DEVICE": "cuda:0"},
    ]
    assert [w["CUDA_VISIBLE_DEVICES"] for w in worker_devices("cuda:1", None)] == ["3"]
    assert worker_devices("cpu", 3) == [{"WARPDEM_SWEEP_DEVICE": "cpu", "CUDA_VISIBLE_DEVICES": ""}] * 3
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "")
    assert len(worker_devices(None, None)) == min(2, os.cpu_count() or 1)


def _scenario_text(path):
    """A former study scenario: the file, else its version at FORMER_COMMIT (the sweeps replace them)."""
    if os.path.exists(path):
        with open(path) as fh:
            return fh.read()
    rel = os.path.relpath(path, ROOT)
    try:
        return subprocess.run(
            ["git", "show", f"{FORMER_COMMIT}:{rel}"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None


# the last commit holding the former scenarios/study/*.yaml, which the sweep files replace
FORMER_COMMIT = "09b397d"
FORMER = [
    "study_E15MPa_h3.9L", "study_E50MPa_h1L", "study_E50MPa_h2L", "study_E50MPa_h3.9L", "study_E5MPa_h1L",
    "study_E5MPa_h2L", "study_E5MPa_h3.9L", "study_loose3_E50MPa_h1L", "study_loose3_E50MPa_h2L",
    "study_loose3_E50MPa_h3.9L", "study_loose_E150MPa_h3.9L", "study_loose_E15MPa_h3.9L", "study_loose_E500MPa_h3.9L",
    "study_loose_E50MPa_h1L", "study_loose_E50MPa_h2L", "study_loose_E50MPa_h3.9L", "study_loose_E5MPa_h1L",
    "study_loose_E5MPa_h2L", "study_loose_E5MPa_h3.9L",
]  # fmt: skip


def test_the_scripts_list_a_sweeps_points_in_its_order():
    # bench/device_tree.sh and bench/gpu_session.sh read the study's point names this way
    path = os.path.join(STUDY, "study_rain.sweep.yaml")
    r = subprocess.run([sys.executable, "-m", "warpdem.sweep.spec", path], capture_output=True, text=True, timeout=60, check=True)
    assert r.stdout.split() == load_sweep(path).names
    assert r.stdout.split()[:2] == ["rain_E150MPa_h1L", "rain_E150MPa_h3.9L"]


def test_study_sweeps_make_the_former_study_scenarios():
    points = {}
    for f in ("study_dense", "study_loose", "study_loose3"):
        for p in load_sweep(os.path.join(STUDY, f + ".sweep.yaml")).points:
            assert p.name not in points
            points[p.name] = p
    assert sorted(points) == sorted(FORMER)
    lines = []
    out = os.path.join(ROOT, "results")
    assert run_sweep(os.path.join(STUDY, "study_loose3.sweep.yaml"), out, dry_run=True, log=lines.append) == 0
    assert len(lines) == 7 and lines[0].split()[0] == "study_loose3_E50MPa_h1L" and "dry run" in lines[-1]
    # each point's cost: its beads and rotation steps, against what the stored run of
    # study_loose3_E50MPa_h3.9L did (bead_count; the steps from its last row before the
    # rotation to its last row)
    cost = lines[lines.index(next(li for li in lines if li.split()[0] == "study_loose3_E50MPa_h3.9L")) + 1]
    m = re.search(r"([0-9,]+) beads, dt = ([0-9.e+-]+) s; the rotation ([0-9,]+) steps, ([0-9.e+]+) particle-steps", cost)
    assert m, cost
    beads, steps = int(m.group(1).replace(",", "")), int(m.group(3).replace(",", ""))
    with h5py.File(os.path.join(out, "study_loose3_E50MPa_h3.9L.h5"), "r") as h:
        stage, step = h["timeseries/stage"][:], h["timeseries/step"][:]
        rotating = stage == ROTATE_ROW_STAGE
        ran = int(step[rotating][-1] - step[np.argmax(rotating) - 1])
        assert beads == int(h.attrs["bead_count"]) and steps == ran, (cost, ran)
    assert float(m.group(4)) == pytest.approx(beads * steps, rel=1e-3)
    for name in FORMER:
        text = _scenario_text(os.path.join(STUDY, name + ".yaml"))
        assert text is not None, f"{name}.yaml: neither in the tree nor in git"
        expected = resolved_point(json.dumps(yaml.safe_load(text)))
        assert resolved_point(points[name].yaml_text()) == expected, name


def test_points_start_in_the_files_order_the_resumed_first(tmp_path):
    # A worker with resource slots (the sweep's local cluster) takes its queued tasks last in,
    # first out unless they carry priorities: one slot, five tasks, the third with a checkpoint.
    # The worker runs in this process (processes=False), so the tasks note their order here.
    import distributed  # noqa: PLC0415

    todo = []
    for k in range(5):
        ckpt = tmp_path / f"p{k}.h5.ckpt"
        if k == 2:
            ckpt.write_text("")
        todo.append({"name": f"p{k}", "paths": {"checkpoint": str(ckpt)}})
    _RAN.clear()
    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None, resources={"warpdem_slot": 1}
    )
    with cluster, distributed.Client(cluster) as client:
        futures = [
            client.submit(_note, r["name"], key=f"p-{r['name']}", pure=False, priority=p, resources={"warpdem_slot": 1})
            for r, p in in_order(todo)
        ]
        distributed.wait(futures)
    assert _RAN == ["p2", "p0", "p1", "p3", "p4"]


_RAN = []


def _note(name):
    _RAN.append(name)


def test_resume_only_finishes_the_paused_point_and_starts_no_other(tmp_path):
    # the last call on a machine about to go: the paused point resumes to its end, the point
    # never started stays unstarted (started then, it would be lost with the machine)
    out = str(tmp_path / "out")
    two = _sweep_file(tmp_path / "t.sweep.yaml", {"beads.E": [5.0e6], "seed": [1, 2]})
    one = _sweep_file(tmp_path / "one.sweep.yaml", {"beads.E": [5.0e6], "seed": [1]})
    assert run_sweep(one, out, workers=1, device="cpu", max_wall=1.0, log=[].append) == 3
    assert output_status(os.path.join(out, NAMES[0] + ".h5")) == "paused"
    lines = []
    assert run_sweep(two, out, workers=1, device="cpu", resume_only=True, log=lines.append) == 3
    text = "\n".join(lines)
    assert f"--resume-only: 1 points not started ({NAMES[1]})" in text
    assert f"sweep: {NAMES[0]} complete" in text and "(without --resume-only to start the others)" in text
    assert output_status(os.path.join(out, NAMES[0] + ".h5")) == "complete"
    assert not os.path.exists(os.path.join(out, NAMES[1] + ".h5"))
    again = []
    assert run_sweep(two, out, workers=1, device="cpu", resume_only=True, log=again.append) == 3
    assert "sweep: 1/2 complete, nothing to run (--resume-only)" in again and not any("local cluster" in x for x in again)
