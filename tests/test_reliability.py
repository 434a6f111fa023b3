"""Nothing a user made is lost and every failure is a message (docs/reliability.md): an existing
output is refused without --resume or --overwrite, a reader never stops the run, SIGTERM and
failures leave a true status, bad input and unreadable files give one line and exit 2, inputs
that would eat the machine are refused before anything runs, and resume survives a moved
scenario, raised capacities and a kill at a random step of every stage (bitwise on the CPU).

One small run (~900 beads, 0.3 turn, ~10 s) is shared by the module; the other tests copy its
files or use the scenario without running it."""

import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
import yaml
from util import pausing_runner

from warpdem.cli import main
from warpdem.errors import ConfigError, SimulationError
from warpdem.io.checkpoint import read_checkpoint
from warpdem.io.output import TIMESERIES, info
from warpdem.stirring import record, restart
from warpdem.stirring.config import Scenario
from warpdem.stirring.guards import scenario_names as _scenario_names
from warpdem.stirring.protocol import ROW_STAGE
from warpdem.stirring.runner import Runner, check_memory, run_scenario, scenario_changes

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = os.path.join(ROOT, "scenarios", "small", "tiny.yaml")
CKPT_STEPS = 1000


def _small() -> dict:
    """scenarios/small/tiny.yaml cut down: a narrower, shallower bed, short settling, 0.3 turn."""
    with open(TINY) as fh:
        data = yaml.safe_load(fh)
    data["container"] = {"diameter": 0.024, "height": 0.014}
    data["stirrer"] = {"length": 0.012, "diameter": 0.004, "depth": 0.007, "rate": 2.0, "turns": 0.3}
    data["settle"] = {"max_time": 0.05}
    data["fill"] = {"side_wall_mu_during_fill": 0.0}  # adds the settle_wall stage
    data["output"].update(timeseries_every=100, snapshot_every_turns=0.1, checkpoint_every_steps=CKPT_STEPS)
    return data


@pytest.fixture(autouse=True)
def _restore_logging():
    """main() configures the "warpdem" logger for its stream (pytest's capture): undo it."""
    log = logging.getLogger("warpdem")
    saved = list(log.handlers), log.propagate, log.level
    yield
    log.handlers[:] = saved[0]
    log.propagate, log.level = saved[1], saved[2]


def _write(path, data) -> str:
    path.write_text(yaml.safe_dump(data))
    return str(path)


class _Recording(Runner):
    """Notes (stage, step) at every chance to checkpoint; after the header, starts `on_header`."""

    on_header = None

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.seen = []

    def write_header(self):
        super().write_header()
        if self.on_header is not None:
            self.on_header()

    def maybe_checkpoint(self):
        self.seen.append((self.meta["stage"], self.sim.step_count))
        super().maybe_checkpoint()


READER = """
import sys, h5py
h = h5py.File(sys.argv[1], "r")  # h5py's default: with HDF5's file lock
print(len(h["timeseries/step"]), flush=True)
sys.stdin.readline()
h.close()
with h5py.File(sys.argv[1], "r") as h:
    print(len(h["timeseries/step"]), h.attrs["status"], flush=True)
"""


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """The uninterrupted run, with a reader process holding its output open from the header
    on (as `warpdem info`, analyze or a notebook may): every flush happens under that reader."""
    tmp = tmp_path_factory.mktemp("small")
    yml = _write(tmp / "small.yaml", _small())
    out = str(tmp / "run.h5")
    run = _Recording(Scenario.from_yaml(yml), out, device="cpu")
    reader = {}

    def start_reader():
        p = subprocess.Popen(
            [sys.executable, "-c", READER, out], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        reader["p"], reader["rows_at_open"] = p, p.stdout.readline()

    run.on_header = start_reader
    try:
        summary = run.run()
    finally:
        if "p" in reader:
            p = reader["p"]
            reader["after"], reader["stderr"] = p.communicate("\n", timeout=60)
    return {"yaml": yml, "out": out, "tmp": tmp, "summary": summary, "seen": run.seen, "reader": reader}


def _copy_run(small_run, dest) -> str:
    out = str(dest / "run.h5")
    shutil.copy(small_run["out"], out)
    shutil.copy(small_run["out"] + ".ckpt", out + ".ckpt")
    return out


def _bytes(path) -> bytes:
    with open(path, "rb") as fh:
        return fh.read()


# ---------------------------------------------------------------- 1. never delete without asking
def test_existing_output_is_refused_without_resume_or_overwrite(small_run, tmp_path, capsys):
    out = _copy_run(small_run, tmp_path)
    before = _bytes(out), _bytes(out + ".ckpt")
    assert main(["run", small_run["yaml"], "-o", out, "--device", "cpu"]) == 2
    err = capsys.readouterr().err
    assert out in err and "--resume" in err and "--overwrite" in err
    assert (_bytes(out), _bytes(out + ".ckpt")) == before
    # a checkpoint alone (the output deleted) is refused as well
    os.remove(out)
    assert main(["run", small_run["yaml"], "-o", out, "--device", "cpu"]) == 2
    assert _bytes(out + ".ckpt") == before[1]
    assert main(["run", small_run["yaml"], "-o", out, "--resume", "--overwrite"]) == 2


def test_overwrite_starts_anew(small_run, tmp_path):
    out = _copy_run(small_run, tmp_path)
    r = Runner(Scenario.from_yaml(small_run["yaml"]), out, device="cpu")
    r.start_new(overwrite=True)
    assert not os.path.exists(out + ".ckpt")
    with h5py.File(out, "r") as h:
        assert h.attrs["status"] == "running" and len(h["timeseries/step"]) == 0


def test_output_over_the_scenario_file_is_refused(tmp_path, capsys):
    yml = _write(tmp_path / "s.yaml", _small())
    text = _bytes(yml)
    os.symlink(yml, tmp_path / "link.h5")
    for out in (yml, str(tmp_path / "." / "s.yaml"), str(tmp_path / "link.h5")):
        assert main(["run", yml, "-o", out, "--device", "cpu", "--overwrite"]) == 2
        assert "would write over the scenario file" in capsys.readouterr().err
    assert _bytes(yml) == text


# ---------------------------------------------------------------- 2. a reader does not stop the run
def test_reader_holding_the_output_open_does_not_stop_the_run(small_run):
    # the reader opened the file with HDF5's lock right after the header and held it through
    # every flush; the run completed and a fresh open shows all its rows
    reader = small_run["reader"]
    assert reader["p"].returncode == 0, reader["stderr"][-2000:]
    assert int(reader["rows_at_open"]) == 0
    with h5py.File(small_run["out"], "r") as h:
        rows = len(h["timeseries/step"])
        assert h.attrs["status"] == "complete"
    assert rows > 10 and reader["after"].split() == [str(rows), "complete"]
    assert "status: complete" in info(small_run["out"])  # info reads without taking the lock


# ---------------------------------------------------------------- 3. failures that tell the truth
def test_failure_at_step_0_leaves_status_failed_and_claims_no_checkpoint(tmp_path, caplog):
    data = _small()
    data["engine"] = {"max_neighbors": 1}
    yml = _write(tmp_path / "f.yaml", data)
    out = str(tmp_path / "f.h5")
    with caplog.at_level(logging.INFO, logger="warpdem.stirring.runner"), pytest.raises(SimulationError) as err:
        run_scenario(Scenario.from_yaml(yml), out, device="cpu")
    assert "engine.max_neighbors" in str(err.value) and "SimulationConfig" not in str(err.value)
    assert not os.path.exists(out + ".ckpt")
    with h5py.File(out, "r") as h:
        assert h.attrs["status"].startswith("failed") and "engine.max_neighbors" in h.attrs["status"]
    assert "no checkpoint was written" in caplog.text and "last checkpoint" not in caplog.text


def test_sigterm_is_an_interrupt_with_status_and_checkpoint(tmp_path):
    yml = _write(tmp_path / "s.yaml", _small())
    out = str(tmp_path / "t.h5")
    p = subprocess.Popen(
        [sys.executable, "-m", "warpdem", "run", yml, "-o", out, "--device", "cpu"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.time() + 120
        while not os.path.exists(out + ".ckpt") and time.time() < deadline and p.poll() is None:
            time.sleep(0.05)
        assert p.poll() is None, "the run ended before SIGTERM"
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=120)
    finally:
        p.kill()
    assert p.returncode == 143, err[-2000:]
    assert "terminated (SIGTERM)" in err and "Traceback" not in err
    assert os.path.exists(out + ".ckpt")
    with h5py.File(out, "r") as h:
        assert h.attrs["status"] == "interrupted"


# Ctrl-C arrives while the writer is between two columns of the time series (the third column's
# dtype lookup sends it), and again while a snapshot group is half made
_CTRL_C_MID_WRITE = """
import os, signal, sys
import numpy as np
from warpdem.io import output
from warpdem.io.output import TIMESERIES, Output
out = Output(sys.argv[1])
out.create({"scenario": "{}"})
calls = []
real = output._dtype
def dtype_and_ctrl_c(column):
    calls.append(column)
    if len(calls) == 3:
        os.kill(os.getpid(), signal.SIGINT)
    return real(column)
output._dtype = dtype_and_ctrl_c
try:
    out.write({k: list(range(5)) for k in TIMESERIES}, {"stage": "rotate"}, status="interrupted")
except KeyboardInterrupt:
    print("interrupted after the write", flush=True)
real_create = output.h5py.Group.create_dataset
def create_and_ctrl_c(self, name, **kw):
    if name == "positions":
        os.kill(os.getpid(), signal.SIGINT)
    return real_create(self, name, **kw)
output.h5py.Group.create_dataset = create_and_ctrl_c
contacts = {k: np.zeros(2) for k in ("kind", "id_i", "id_j", "force", "branch")}
try:
    out.write_snapshot(0, {"step": 5}, {"positions": np.zeros((2, 3)), "radius": np.ones(2)}, contacts)
except KeyboardInterrupt:
    print("interrupted after the snapshot", flush=True)
"""


def test_ctrl_c_during_a_write_takes_effect_when_the_file_is_whole(tmp_path):
    # Output's writes defer SIGINT to their end (warpdem.io.signals.uninterrupted): the
    # KeyboardInterrupt comes after the call, and the file holds every column's rows, the status
    # and the whole snapshot. In a child process: the signal goes to its own main thread.
    path = str(tmp_path / "run.h5")
    r = subprocess.run([sys.executable, "-c", _CTRL_C_MID_WRITE, path], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split("\n")[:2] == ["interrupted after the write", "interrupted after the snapshot"]
    with h5py.File(path, "r") as h:
        assert h.attrs["status"] == "interrupted"
        assert [h["timeseries"][k].shape[0] for k in TIMESERIES] == [5] * len(TIMESERIES)
        assert set(h["snapshots/0"]) == {"positions", "radius", "contacts"}
        assert set(h["snapshots/0/contacts"]) == {"kind", "id_i", "id_j", "force", "branch"}


def test_resume_with_the_output_deleted_rebuilds_it_and_says_so(small_run, tmp_path, capsys):
    out = _copy_run(small_run, tmp_path)
    os.remove(out)
    assert main(["run", small_run["yaml"], "-o", out, "--device", "cpu", "--resume"]) == 0
    with h5py.File(out, "r") as h, h5py.File(small_run["out"], "r") as a:
        note = h.attrs["rebuilt_from_checkpoint"]
        assert "snapshots 0 to" in note and "lost" in note
        for k in TIMESERIES:
            np.testing.assert_array_equal(h["timeseries"][k][:], a["timeseries"][k][:], err_msg=k)
    assert "rebuilt_from_checkpoint" in info(out)


def test_an_output_rebuilt_by_other_code_lists_both_sources(small_run, tmp_path, monkeypatch):
    # the checkpoint remembers the lost output's source, so that the rebuilt output names the code
    # of each part as a resume onto the output does
    out = _copy_run(small_run, tmp_path)
    os.remove(out)
    with h5py.File(small_run["out"], "r") as a:
        first = {k: str(a.attrs[k]) for k in ("source_sha256", "source_commit")}
    other = {"source_sha256": "f" * 64, "source_commit": "abc+changes"}
    for module in (record, restart):
        monkeypatch.setattr(module, "provenance", lambda: dict(other))
    Runner(Scenario.from_yaml(small_run["yaml"]), out, device="cpu").run(resume=True)
    with h5py.File(out, "r") as h:
        assert h.attrs["source_sha256"] == other["source_sha256"]
        parts = json.loads(h.attrs["resumed_with_source"])
        assert parts[0] == f"step 0: {first['source_commit'] or 'not a git checkout'}, sha256 {first['source_sha256'][:16]}"
        assert parts[1].endswith(": abc+changes, sha256 ffffffffffffffff") and len(parts) == 2
    assert "resumed with other sources: step 0: " in info(out)


def test_resume_with_an_unreadable_output_is_refused_and_leaves_it(small_run, tmp_path, capsys):
    out = _copy_run(small_run, tmp_path)
    with open(out, "r+b") as fh:
        fh.write(b"\0" * 4096)  # the superblock gone
    before = _bytes(out)
    assert main(["run", small_run["yaml"], "-o", out, "--device", "cpu", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "unreadable" in err and "--overwrite" in err and "Traceback" not in err
    assert _bytes(out) == before


# ---------------------------------------------------------------- 4. one-line messages
def _one_line_error(capsys, argv, code=2, needle=""):
    assert main(argv) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err and needle in err, err
    return err


def test_unreadable_scenario_files_are_messages(tmp_path, capsys):
    binary = tmp_path / "b.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    latin = tmp_path / "l.yaml"
    latin.write_bytes("name: caf\xe9\n".encode("latin-1"))
    out = str(tmp_path / "x.h5")
    for path, needle in ((binary, "UTF-8"), (latin, "not UTF-8"), (tmp_path, "is a directory")):
        _one_line_error(capsys, ["run", str(path), "-o", out], needle=needle)
    assert not os.path.exists(out)


def test_bad_device_and_output_folder_are_messages(tmp_path, capsys):
    yml = _write(tmp_path / "s.yaml", _small())
    _one_line_error(capsys, ["run", yml, "-o", str(tmp_path / "x.h5"), "--device", "banana"], needle="--device = 'banana'")
    import warp as wp  # noqa: PLC0415

    if not wp.is_cuda_available():
        _one_line_error(capsys, ["run", yml, "-o", str(tmp_path / "x.h5"), "--device", "cuda:0"], needle="--device = 'cuda:0'")
    _one_line_error(capsys, ["run", yml, "-o", str(tmp_path / "no" / "x.h5")], needle="does not exist")
    _one_line_error(capsys, ["run", yml, "-o", str(tmp_path)], needle="is a directory")
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        _one_line_error(capsys, ["run", yml, "-o", str(ro / "x.h5")], needle="not writable")


def test_corrupt_checkpoint_is_a_message(small_run, tmp_path, capsys):
    out = _copy_run(small_run, tmp_path)
    data = bytearray(_bytes(out + ".ckpt"))
    data[len(data) // 2] ^= 0xFF
    with open(out + ".ckpt", "wb") as fh:
        fh.write(bytes(data))
    _one_line_error(capsys, ["run", small_run["yaml"], "-o", out, "--device", "cpu", "--resume"], needle="checkpoint")
    with open(out + ".ckpt", "wb") as fh:
        fh.write(b"not a zip")
    err = _one_line_error(capsys, ["run", small_run["yaml"], "-o", out, "--device", "cpu", "--resume"], needle="unreadable")
    assert out + ".ckpt" in err


def test_corrupt_or_missing_hdf5_for_info_analyze_reduce(small_run, tmp_path, capsys):
    bad = tmp_path / "bad.h5"
    data = bytearray(_bytes(small_run["out"]))
    data[: len(data) // 2] = b"\0" * (len(data) // 2)
    bad.write_bytes(bytes(data))
    for argv in (["info", str(bad)], ["analyze", str(bad)], ["reduce", str(bad), str(tmp_path / "r.h5")]):
        _one_line_error(capsys, argv, needle=str(bad))
    missing = str(tmp_path / "missing.h5")
    for argv in (["info", missing], ["analyze", missing]):
        _one_line_error(capsys, argv, needle="does not exist")
    assert not os.path.exists(missing)  # analyze does not create it


# ---------------------------------------------------------------- 5. inputs that eat the machine
def test_large_file_and_yaml_aliases_and_duplicates_are_refused(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * (1 << 20) + "\n")
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text('a: &a ["x","x","x","x","x","x","x","x","x"]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\nc: [*b,*b,*b,*b,*b]\n')
    dup = tmp_path / "dup.yaml"
    dup.write_text("seed: 1\nseed: 2\n")
    for path, needle in ((big, "bytes, more than"), (bomb, "aliases"), (dup, "duplicate key 'seed'")):
        t = time.perf_counter()
        with pytest.raises(ConfigError) as err:
            Scenario.from_yaml(str(path))
        assert needle in str(err.value) and time.perf_counter() - t < 2


def test_echoed_values_are_cut():
    data = _small()
    data["name"] = ["x" * 1000]
    with pytest.raises(ConfigError) as err:
        Scenario(data)
    assert max(len(p) for p in err.value.problems) < 200


@pytest.mark.parametrize(
    "section,values,needle",
    [
        ("fill", {"count": 10**9}, "fill.count = 1000000000"),
        ("container", {"diameter": 0.03, "height": 1000.0}, "container.height = 1000"),
        ("stirrer", {"facets": 4096, "segments": 4096}, "stirrer.facets x stirrer.segments = 4096 x 4096"),
    ],
)
def test_memory_is_checked_before_running(section, values, needle, tmp_path):
    data = _small()
    data[section].update(values)
    scn = Scenario(data)
    with pytest.raises(ConfigError) as err:
        check_memory(scn, "cpu", memory=8 << 30)
    assert needle in str(err.value) and "GiB" in str(err.value)
    if section == "fill":  # the runner checks the device's memory before building anything
        with pytest.raises(ConfigError, match="fill.count"):
            Runner(scn, str(tmp_path / "x.h5"), device="cpu")
    check_memory(Scenario(_small()), "cpu", memory=1 << 30)


# ---------------------------------------------------------------- 6. resume that works
def test_checkpoint_packed_to_travel_resumes_in_a_fresh_folder(small_run, tmp_path, capsys):
    # what moves a paused GPU run to the next machine: the checkpoint packed into parts,
    # unpacked elsewhere without the output; the resume rebuilds the output from it and its
    # time series are bitwise the first machine's (the checkpoint comes back bitwise)
    parts = tmp_path / "parts"
    assert main(["checkpoint", "pack", small_run["out"] + ".ckpt", str(parts), "--part-mib", "1"]) == 0
    assert "unpack with: warpdem checkpoint unpack" in capsys.readouterr().out
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    out = str(fresh / "run.h5")
    assert main(["checkpoint", "unpack", str(parts / "run.h5.ckpt.travel.json"), out + ".ckpt"]) == 0
    assert main(["run", small_run["yaml"], "-o", out, "--device", "cpu", "--resume"]) == 0
    with h5py.File(out, "r") as h, h5py.File(small_run["out"], "r") as a:
        assert "rebuilt_from_checkpoint" in h.attrs
        for k in TIMESERIES:
            np.testing.assert_array_equal(h["timeseries"][k][:], a["timeseries"][k][:], err_msg=k)


def test_a_reduced_output_travels_with_the_checkpoint_and_keeps_its_analysis(small_run, tmp_path):
    # a point paused at a machine's end, its first-half-turn window analysed there and the output
    # reduced (no snapshots): the reduced file beside the unpacked checkpoint on the next machine
    # keeps the analysis, and the resumed run's time series are bitwise the uninterrupted run's
    with h5py.File(small_run["out"], "r") as a:
        rot = a["timeseries/stage"][:] == ROW_STAGE["rotate"]
        steps = a["timeseries/step"][:][rot & (a["timeseries/turns"][:] > 0.2)]
        snapshots = sorted(a["snapshots"], key=int)
    first = tmp_path / "first"
    first.mkdir()
    out = str(first / "run.h5")
    scn = Scenario.from_yaml(small_run["yaml"])
    r = pausing_runner(scn, out, int(steps[0]), device="cpu")
    assert r.run()["paused"]
    assert main(["analyze", out, "--window", "first-half-turn", "--grid", "4x4x6"]) == 0
    with h5py.File(out, "r") as h:
        kept = sorted(h["snapshots"], key=int)
        fields = h["analysis/first_half_turn_rotating/pressure"][:]
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    moved = str(fresh / "run.h5")
    assert main(["reduce", out, moved]) == 0
    shutil.copy(out + ".ckpt", moved + ".ckpt")
    assert main(["run", small_run["yaml"], "-o", moved, "--device", "cpu", "--resume"]) == 0
    with h5py.File(moved, "r") as h, h5py.File(small_run["out"], "r") as a:
        assert h.attrs["status"] == "complete" and "rebuilt_from_checkpoint" not in h.attrs
        for k in TIMESERIES:
            np.testing.assert_array_equal(h["timeseries"][k][:], a["timeseries"][k][:], err_msg=k)
        np.testing.assert_array_equal(h["analysis/first_half_turn_rotating/pressure"][:], fields.astype(np.float32))
        # the snapshots before the pause stayed behind; those after it are the first run's
        assert h["snapshots"].attrs["dropped"] == len(kept)
        assert sorted(h["snapshots"], key=int) == [k for k in snapshots if k not in kept]
        last = snapshots[-1]
        np.testing.assert_array_equal(h[f"snapshots/{last}/positions"][:], a[f"snapshots/{last}/positions"][:])


def test_moved_scenario_resumes(small_run, tmp_path):
    out = _copy_run(small_run, tmp_path)
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    yml = shutil.copy(small_run["yaml"], moved / "small.yaml")
    meta, _ = read_checkpoint(out + ".ckpt")
    blocking, _ = scenario_changes(meta["scenario"], Scenario.from_yaml(str(yml)).to_text())
    assert blocking == []
    assert main(["run", str(yml), "-o", out, "--device", "cpu", "--resume"]) == 0


class _Kill(BaseException):
    """A kill: nothing of the runner's handling runs (no flush, no status, no checkpoint)."""


class _KillAt(Runner):
    def __init__(self, *a, kill_at, **kw):
        super().__init__(*a, **kw)
        self.kill_at = kill_at

    def maybe_checkpoint(self):
        if self.kill_at is not None and (self.meta["stage"], self.sim.step_count) == self.kill_at:
            raise _Kill()
        super().maybe_checkpoint()


def test_killed_at_a_random_step_of_every_stage_resumes_bitwise(small_run, tmp_path):
    # one run killed once in every stage that steps, at a random step of it (seed in the
    # message), each time resumed from its last checkpoint: the time series, summary and
    # snapshots equal the uninterrupted run's bitwise (CPU kernels are serial)
    seed = int(os.environ.get("WARPDEM_KILL_SEED", time.time_ns() % 10**6))
    rng = np.random.default_rng(seed)
    stages = list(dict.fromkeys(s for s, _ in small_run["seen"]))
    kills = []
    for st in stages:
        steps = [k for s, k in small_run["seen"] if s == st]
        kills.append((st, int(rng.choice(steps))))
    assert {"pour_below", "pour_above", "settle", "settle_wall", "rotate"} <= set(stages), stages
    out = str(tmp_path / "k.h5")
    scn = Scenario.from_yaml(small_run["yaml"])
    for i, kill in enumerate(kills + [None]):
        r = _KillAt(scn, out, device="cpu", kill_at=kill)
        if kill is None:
            r.run(resume=True)
        else:
            with pytest.raises(_Kill):
                r.run(resume=i > 0)
    with h5py.File(small_run["out"], "r") as a, h5py.File(out, "r") as b:
        msg = f"seed {seed}, kills {kills}"
        for k in TIMESERIES:
            np.testing.assert_array_equal(b["timeseries"][k][:], a["timeseries"][k][:], err_msg=f"{k}: {msg}")
        for k in ("drag_first_half_turn", "drag_stationary", "packing_fraction_global", "free_surface_height"):
            assert b.attrs[k] == a.attrs[k], msg
        assert sorted(b["snapshots"]) == sorted(a["snapshots"]), msg
        last = max(a["snapshots"], key=int)
        np.testing.assert_array_equal(b[f"snapshots/{last}/positions"][:], a[f"snapshots/{last}/positions"][:], err_msg=msg)
        assert b.attrs["status"] == "complete"


def test_resume_with_raised_capacities(small_run, tmp_path, caplog):
    # a run stopped by a capacity overflow goes on with the capacity raised: the checkpoint's
    # contact arrays are padded to the new capacities, and the run continues as before
    scn = Scenario.from_yaml(small_run["yaml"])
    out = str(tmp_path / "c.h5")
    settle = next(k for s, k in small_run["seen"] if s == "settle")
    with pytest.raises(_Kill):
        _KillAt(scn, out, device="cpu", kill_at=("settle", settle)).run()
    data = _small()
    data["engine"] = {"max_neighbors": 40, "max_mesh_contacts": 8, "max_mesh_candidates": 80}
    raised = _write(tmp_path / "raised.yaml", data)
    with caplog.at_level(logging.INFO, logger="warpdem.stirring.runner"):
        run_scenario(Scenario.from_yaml(raised), out, device="cpu", resume=True)
    assert "resuming with engine.max_neighbors: 32 -> 40" in caplog.text
    with h5py.File(small_run["out"], "r") as a, h5py.File(out, "r") as b:
        assert b.attrs["status"] == "complete"
        assert "engine.max_mesh_contacts: 6 -> 8" in b.attrs["resume_changes"]
        for k in TIMESERIES:
            np.testing.assert_array_equal(b["timeseries"][k][:], a["timeseries"][k][:], err_msg=k)
        assert json.loads(b.attrs["scenario"])["engine"]["max_neighbors"] == 40
    data["engine"]["max_neighbors"] = 16
    lowered = _write(tmp_path / "lowered.yaml", data)
    with pytest.raises(ConfigError, match="engine.max_neighbors: 40 -> 16: a resume may raise a capacity, not lower it"):
        run_scenario(Scenario.from_yaml(lowered), out, device="cpu", resume=True)


# ---------------------------------------------------------------- 7. smaller ones
def test_no_empty_allowed_range_when_the_container_is_too_low():
    data = _small()
    data["container"]["height"] = 0.006
    data["stirrer"]["depth"] = 0.005
    with pytest.raises(ConfigError) as err:
        Scenario(data)
    msg = "\n".join(err.value.problems)
    assert "container.height = 0.006: too low" in msg and "(0, -" not in msg


def test_stl_outside_the_scenario_folder_is_refused(tmp_path):
    for stl in ("../stirrer.stl", "/etc/passwd"):
        data = _small()
        data["stirrer"]["stl"] = stl
        with pytest.raises(ConfigError) as err:
            Scenario(data, base_dir=str(tmp_path))
        assert "must lie in the scenario's folder" in str(err.value)


def test_engine_messages_name_scenario_keys_and_the_stage():
    from warpdem.engine.config import STOP_TEXT  # noqa: PLC0415
    from warpdem.kernels.types import Flag  # noqa: PLC0415

    texts = [
        STOP_TEXT[Flag.NEIGHBOR_OVERFLOW].format(max_neighbors=32),
        STOP_TEXT[Flag.MESH_CONTACT_OVERFLOW].format(max_mesh_contacts=6),
        STOP_TEXT[Flag.NAN],
    ]
    exc = _scenario_names(SimulationError(texts, step=700), "pour_above")
    msg = str(exc)
    assert "SimulationConfig" not in msg and exc.step == 700
    for key in ("engine.max_neighbors", "engine.skin", "engine.max_mesh_contacts", "time_step.dt"):
        assert key in msg
    assert all(p.startswith("stage pour_above: ") for p in exc.problems)


def test_a_stage_that_fails_placing_its_beads_names_the_run_step(tmp_path):
    # a stage builds a new simulation (whose own count starts at 0): the error has the run's step
    r = Runner(Scenario(_small()), str(tmp_path / "x.h5"), device="cpu")
    r.sim = type("Previous", (), {"step_count": 1234, "particle_steps_run": 0})()
    r.meta["stage"] = "pour_above"
    z = r.der.axis_height + 0.004
    with pytest.raises(SimulationError) as err:
        r.make_sim(np.array([[0.0, 0.0, z], [0.0, 0.0, z + 0.1 * r.d]]), True, r.app.domain(0.014))
    assert err.value.step == 1234 and "at step 1234" in str(err.value) and "stage pour_above" in str(err.value)


def test_analyze_warns_on_an_incomplete_output(small_run, tmp_path, capsys):
    out = _copy_run(small_run, tmp_path)
    with h5py.File(out, "a") as h:
        h.attrs["status"] = "paused"
    assert main(["analyze", out, "--grid", "2x2x4", "--window", "0:0.3"]) == 0
    assert "status 'paused'" in capsys.readouterr().err


def test_reduce_failing_midway_leaves_no_temporary_file(small_run, tmp_path, capsys, monkeypatch):
    import warpdem.io.reduce as reduce_module  # noqa: PLC0415

    def broken(*a, **kw):
        raise OSError("can't read data (a damaged chunk)")

    monkeypatch.setattr(reduce_module, "_copy", broken)
    out = str(tmp_path / "r.h5")
    _one_line_error(capsys, ["reduce", small_run["out"], out], needle="damaged chunk")
    assert not os.path.exists(out + ".tmp") and not os.path.exists(out)


def test_full_disk_is_a_run_failure_with_status(small_run, tmp_path, capsys, monkeypatch):
    from warpdem.io.output import Output  # noqa: PLC0415

    write, calls = Output.write, []

    def full_once(self, *a, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(28, "No space left on device", self.path)
        return write(self, *a, **kw)

    monkeypatch.setattr(Output, "write", full_once)
    out = str(tmp_path / "full.h5")
    err = _one_line_error(capsys, ["run", small_run["yaml"], "-o", out, "--device", "cpu"], code=1, needle="No space left")
    assert "the last checkpoint" in err
    assert os.path.exists(out + ".ckpt")
    with h5py.File(out, "r") as h:
        assert h.attrs["status"].startswith("failed: OSError") and "No space left" in h.attrs["status"]


def test_analyze_without_pyvista_writes_the_analysis_and_says_no_vti(small_run, tmp_path, capsys, monkeypatch):
    out = _copy_run(small_run, tmp_path)
    monkeypatch.setitem(sys.modules, "pyvista", None)  # import pyvista now raises ImportError
    assert main(["analyze", out, "--grid", "2x2x4", "--window", "0:0.3"]) == 0
    assert "no .vti file" in capsys.readouterr().err
    with h5py.File(out, "r") as h:
        assert "axis_profile" in h["analysis/turns_0_0.3_rotating"]
    assert not list(tmp_path.glob("*.vti"))
