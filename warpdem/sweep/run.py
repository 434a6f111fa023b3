"""Run the points of a sweep as tasks on Dask distributed (one task per point, one point per GPU).

Each point runs as a subprocess of the command line, `python -m warpdem run DIR/NAME.yaml -o
DIR/NAME.h5 --device DEV [--resume] [--max-wall S]`, its output appended to DIR/NAME.log: a
GPU context per process, and pausing, interrupting and resuming stay the CLI's job. A point whose
output's `status` attribute is "complete" is skipped; one with a checkpoint (DIR/NAME.h5.ckpt)
resumes; a failed point is reported with the last lines of its log and does not stop the others.

    run_sweep("scenarios/study/study_loose.sweep.yaml", "runs/loose")            # a LocalCluster
    run_sweep(path, out, scheduler="tcp://10.0.0.1:8786")                          # a running cluster
    run_sweep(path, out, client=distributed.Client(SLURMCluster(...)))            # docs/sweep.md

Exit status (what `warpdem sweep` returns): 0 every point complete, 3 some paused, interrupted
or, under --resume-only, not started (run the same command again to continue), 1 some failed,
2 the sweep file or a point is invalid (nothing ran), 130 interrupted.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import uuid

from warpdem.sweep import calls
from warpdem.sweep.spec import Sweep, SweepError, load_sweep
from warpdem.sweep.table import write_manifest, write_table

EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_PAUSED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
DEVICE_ENV = "WARPDEM_SWEEP_DEVICE"  # a worker's device (set per worker by the local cluster)
RESOURCE = "warpdem_slot"  # one per worker: two points never share a worker (a GPU)
LOG_TAIL_LINES = 12


# ----------------------------------------------------------------------------- a point's state
def output_status(path: str) -> str | None:
    """The `status` root attribute of an output file (running, paused, interrupted, complete,
    failed), "unreadable" when it cannot be read, None when there is no file."""
    if not os.path.exists(path):
        return None
    try:
        import h5py  # noqa: PLC0415

        with h5py.File(path, "r", locking=False) as h:
            s = h.attrs.get("status")
    except Exception:  # noqa: BLE001  (a file a killed run left half-written)
        return "unreadable"
    if isinstance(s, bytes):
        s = s.decode()
    return None if s is None else str(s)


def log_tail(path: str, lines: int = LOG_TAIL_LINES) -> str:
    try:
        with open(path, errors="replace") as fh:
            return "".join(fh.readlines()[-lines:]).rstrip()
    except OSError:
        return ""


def _die_with_parent():  # pragma: no cover  (runs in the child between fork and exec)
    """Linux: the run gets SIGINT (checkpoint, exit 130) when the worker that started it dies."""
    try:
        import ctypes  # noqa: PLC0415

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGINT)  # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001
        pass


def in_order(todo: list[dict]) -> list[tuple[dict, int]]:
    """The points to run in the order they start, with their Dask priorities (higher runs
    first): those with a checkpoint to resume first, then the others, each in the sweep file's
    order. Submitted in this order and with these priorities, since a worker starts the first
    task it gets at once and, with resource slots, takes the queued ones last in, first out."""
    n = len(todo)
    ranked = [(r, (2 * n if os.path.exists(r["paths"]["checkpoint"]) else n) - k) for k, r in enumerate(todo)]
    return sorted(ranked, key=lambda rp: -rp[1])


def run_point(
    name: str, paths: dict, device: str | None = None, max_wall: float | None = None, deadline: float | None = None
) -> dict:
    """Run one point to completion or pause (the Dask task; runs on a worker). The device is
    `device`, else the worker's WARPDEM_SWEEP_DEVICE, else Warp's default. `deadline` (epoch
    seconds, the sweep's start plus its --max-wall): the run gets --max-wall with the time left,
    and does not start when less than a tenth of `max_wall` (at most 30 s) is left ("deferred")."""
    device = device or os.environ.get(DEVICE_ENV) or None
    out, ckpt, log = paths["output"], paths["checkpoint"], paths["log"]
    before = output_status(out)
    if before == "complete":
        return {"name": name, "state": "complete", "rc": 0, "wall": 0.0, "skipped": True, "device": device}
    if deadline is not None:
        left = deadline - time.time()
        if left < min(30.0, 0.1 * (max_wall or 0.0)) or left <= 0:
            return {"name": name, "state": "deferred", "rc": None, "wall": 0.0, "skipped": True, "device": device, "left": left}
        max_wall = left if max_wall is None else min(max_wall, left)
    # a checkpoint is resumed, with its output or without (a checkpoint moved from another
    # machine: the run rebuilds the output from it), never written over
    resume = os.path.exists(ckpt)
    cmd = [sys.executable, "-m", "warpdem", "run", paths["yaml"], "-o", out]
    if device:
        cmd += ["--device", device]
    if resume:
        cmd.append("--resume")
    elif os.path.exists(out):
        # what is left of a point that failed or stopped before its first checkpoint: the sweep owns DIR
        cmd.append("--overwrite")
    if max_wall is not None:
        cmd += ["--max-wall", f"{max_wall:g}"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    host = os.uname().nodename
    t0 = time.time()
    with open(log, "a") as fh:
        fh.write(
            f"sweep: {time.strftime('%Y-%m-%d %H:%M:%S')} start {name} on {host} "
            f"(device {device or 'default'}, CUDA_VISIBLE_DEVICES={os.environ.get('CUDA_VISIBLE_DEVICES', '')}"
            f"{', resume' if resume else ''}): {' '.join(cmd)}\n"
        )
        fh.flush()
        kw = {"preexec_fn": _die_with_parent} if sys.platform.startswith("linux") else {}
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, **kw)
        try:
            rc = proc.wait()
        except BaseException:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
            raise
        wall = time.time() - t0
        fh.write(f"sweep: {time.strftime('%Y-%m-%d %H:%M:%S')} end {name}: exit status {rc} after {wall:.1f} s\n")
    status = output_status(out)
    done = calls.attempt(out, since=t0)
    if rc == 0 and status == "complete":
        state = "complete"
    elif rc == EXIT_PAUSED:
        state = "paused"
    elif rc == EXIT_INTERRUPTED or (rc < 0 and os.path.exists(ckpt)):
        state = "interrupted"
    else:
        state = "failed"
    return {
        "name": name,
        "state": state,
        "rc": rc,
        "wall": wall,
        "skipped": False,
        "resumed": resume,
        "device": device,
        "host": host,
        "status": status,
        "error": log_tail(log) if state == "failed" else "",
        "particle_steps": done["particle_steps"],
        "turns": done["turns"],
        "turns_total": done["turns_total"],
        "time": done["time"],
        "stage": done["stage"],
        "gpu": done["device"],
        "visible_devices": os.environ.get("CUDA_VISIBLE_DEVICES", ""),
    }


# ----------------------------------------------------------------------------- devices and cluster
def detect_gpus() -> list[str]:
    """The GPUs this machine shows (indices for CUDA_VISIBLE_DEVICES), without loading Warp:
    CUDA_VISIBLE_DEVICES when set, else `nvidia-smi -L`; [] without GPU."""
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:
        return [v.strip() for v in visible.split(",") if v.strip() and v.strip() != "-1"]
    exe = shutil.which("nvidia-smi")
    if not exe:
        return []
    try:
        out = subprocess.run([exe, "-L"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    return [str(i) for i, line in enumerate(l for l in out.splitlines() if l.startswith("GPU "))]


def worker_devices(device: str | None, workers: int | None) -> list[dict]:
    """The environment of each local worker: one per GPU (CUDA_VISIBLE_DEVICES=K, device
    cuda:0), or `workers` CPU workers (default min(2, cores)) without GPU or with --device cpu.
    `device` may also list devices: "cuda:0,cuda:2"."""
    listed = [d.strip() for d in (device or "").split(",") if d.strip()]
    if listed and all(d.startswith("cuda:") for d in listed):
        visible = detect_gpus() if os.environ.get("CUDA_VISIBLE_DEVICES") is not None else None
        ids = [d.split(":", 1)[1] for d in listed]
        # cuda:K is the K-th visible GPU: under CUDA_VISIBLE_DEVICES=2,3 cuda:1 is GPU 3
        gpus = [visible[int(k)] if visible and k.isdigit() and int(k) < len(visible) else k for k in ids]
    elif device == "cpu":
        gpus = []
    else:
        gpus = detect_gpus()
    if gpus:
        gpus = gpus[:workers] if workers else gpus
        return [{"CUDA_VISIBLE_DEVICES": g, DEVICE_ENV: "cuda:0"} for g in gpus]
    n = workers or min(2, os.cpu_count() or 1)
    return [{DEVICE_ENV: "cpu", "CUDA_VISIBLE_DEVICES": ""} for _ in range(n)]


def local_cluster(envs: list[dict]):
    """A LocalCluster of one single-threaded worker process per entry of `envs` (its environment,
    kept across a restart of the worker), each with one RESOURCE slot."""
    import copy  # noqa: PLC0415

    from distributed import LocalCluster  # noqa: PLC0415

    cluster = LocalCluster(
        n_workers=0,
        threads_per_worker=1,
        processes=True,
        memory_limit=0,
        dashboard_address=":0",
        resources={RESOURCE: 1},
    )
    for i, env in enumerate(envs):
        spec = copy.deepcopy(cluster.new_spec)
        spec.setdefault("options", {})["env"] = dict(env)
        cluster.worker_spec[f"point-worker-{i}"] = spec
    cluster.scale(len(envs))  # starts the workers of worker_spec (each with its environment)
    return cluster


def _dashboard(client) -> str | None:
    try:
        if "dashboard" in client.scheduler_info().get("services", {}):
            return client.dashboard_link
    except Exception:  # noqa: BLE001
        pass
    return None


def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


class Progress:
    """Counts of the whole sweep and an ETA from the wall times of the points finished here."""

    def __init__(self, total: int, slots: int, log):
        self.total, self.slots, self.log = total, max(slots, 1), log
        self.counts = {"complete": 0, "paused": 0, "interrupted": 0, "deferred": 0, "failed": 0}
        self.walls: list[float] = []
        self.t0 = time.time()

    def add(self, r: dict):
        self.counts[r["state"]] += 1
        if r["state"] == "complete" and not r.get("skipped"):
            self.walls.append(r["wall"])

    def line(self, running: int) -> str:
        c = self.counts
        finished = sum(c.values())
        queued = max(self.total - finished - running, 0)
        left = self.total - finished
        eta = ""
        if left and self.walls:
            mean = sum(self.walls) / len(self.walls)
            eta = f", ETA {_fmt_s(mean * -(-left // self.slots))}"
        # points left for lack of --max-wall have no checkpoint: they are counted apart
        deferred = f", {c['deferred']} not started" if c["deferred"] else ""
        return (
            f"sweep: {c['complete']}/{self.total} complete, {running} running, {queued} queued, "
            f"{c['failed']} failed, {c['paused'] + c['interrupted']} paused{deferred} "
            f"({_fmt_s(time.time() - self.t0)} elapsed{eta})"
        )


def _running(client, keys: set) -> int:
    try:
        processing = client.processing()
        nthreads = client.nthreads()
    except Exception:  # noqa: BLE001
        return 0
    n = 0
    for w, ks in processing.items():
        n += min(len([k for k in ks if k in keys]), nthreads.get(w, 1))
    return n


# ----------------------------------------------------------------------------- the sweep
def prepare(sweep: Sweep, out_dir: str) -> list[dict]:
    """Write each point's scenario file into `out_dir` (only when its text changed); its state."""
    os.makedirs(out_dir, exist_ok=True)
    write_manifest(out_dir, sweep.points, sweep.stem)
    rows = []
    for p in sweep.points:
        paths = {k: os.path.abspath(v) for k, v in p.paths(out_dir).items()}
        text = p.yaml_text()
        try:
            with open(paths["yaml"]) as fh:
                same = fh.read() == text
            existed = True
        except OSError:
            same, existed = False, False
        if not same:
            with open(paths["yaml"], "w") as fh:
                fh.write(text)
        replaced = p.copy_files(out_dir)
        status = output_status(paths["output"])
        changed = existed and (not same or replaced) and status is not None
        rows.append({"name": p.name, "paths": paths, "status": status, "changed": changed})
    return rows


def run_sweep(
    sweep_path: str,
    out_dir: str,
    scheduler: str | None = None,
    workers: int | None = None,
    device: str | None = None,
    max_wall: float | None = None,
    progress_every: float = 30.0,
    client=None,
    log=None,
    dry_run: bool = False,
    resume_only: bool = False,
) -> int:
    """Validate every point, then run those not complete; the exit status (module docstring).
    `dry_run`: validate and list the points and their state, write and run nothing.
    `resume_only`: run only the points with a checkpoint to resume, start none (the last call
    on a machine about to go: a point started then would be lost with it); exit 3 while
    points are left unstarted."""
    log = log or (lambda msg: print(msg, flush=True))
    try:
        sweep = load_sweep(sweep_path)
    except SweepError as exc:
        log(f"error: invalid sweep {sweep_path} ({len(exc.problems)} problems, nothing ran):")
        for p in exc.problems:
            log("  " + p)
        return EXIT_INVALID
    if dry_run:
        total = 0
        for p in sweep.points:
            st = output_status(os.path.join(out_dir, p.name + ".h5")) or "not run"
            log(f"  {p.name}  [{st}]  " + ", ".join(f"{k}={v!r}" for k, v in p.overrides.items()))
            der = p.scenario().derived
            cost = der.bead_count * der.rotation_steps
            total += cost
            log(
                f"      {der.bead_count:,} beads, dt = {der.dt:.3g} s; the rotation {der.rotation_steps:,} steps, "
                f"{cost:.3g} particle-steps"
            )
        log(
            f"sweep: {len(sweep.points)} valid points; their rotations {total:.3g} particle-steps in all, the fill "
            "and settling on top (dry run: nothing written or run)"
        )
        return EXIT_OK
    rows = prepare(sweep, out_dir)
    for r in rows:
        if r["changed"]:
            log(
                f"sweep: warning: {r['name']}: its scenario changed since {r['paths']['output']} was written "
                f"(status {r['status']}); the output is kept: delete {r['paths']['output']}* to run it again"
            )
    todo = [r for r in rows if r["status"] != "complete"]
    done = len(rows) - len(todo)
    resume = sum(1 for r in todo if os.path.exists(r["paths"]["checkpoint"]))
    log(f"sweep: {len(rows)} points in {out_dir}: {done} complete, {resume} to resume, {len(todo) - resume} to start")
    unstarted = [r["name"] for r in todo if not os.path.exists(r["paths"]["checkpoint"])] if resume_only else []
    if unstarted:
        todo = [r for r in todo if r["name"] not in unstarted]
        log(f"sweep: --resume-only: {len(unstarted)} points not started ({', '.join(unstarted)})")
    if not todo:
        log(f"sweep: {done}/{len(rows)} complete, nothing to run" + (" (--resume-only)" if unstarted else ""))
        return EXIT_PAUSED if unstarted else EXIT_OK
    try:
        import distributed  # noqa: PLC0415
    except ImportError:
        log('error: warpdem sweep needs Dask distributed: pip install -e ".[sweep]"')
        return EXIT_FAILED

    own_cluster = None
    if client is None:
        if scheduler:
            client = distributed.Client(scheduler)
        else:
            envs = worker_devices(device, workers)
            try:
                own_cluster = local_cluster(envs)
                client = distributed.Client(own_cluster)
                client.wait_for_workers(len(envs), timeout=300)
            except Exception as exc:  # noqa: BLE001  (the workers did not start: nothing ran)
                log(f"error: the local cluster did not start: {type(exc).__name__}: {exc}")
                _shutdown(client, own_cluster, [])
                return EXIT_FAILED
            gpus = [e["CUDA_VISIBLE_DEVICES"] for e in envs if e[DEVICE_ENV] != "cpu"]
            log(f"sweep: local cluster of {len(envs)} workers ({'GPU ' + ', '.join(gpus) if gpus else 'cpu'})")
        own_client = True
    else:
        own_client = False
    # the device goes with the task only where the workers do not have their own (a running cluster)
    task_device = None if own_cluster is not None else (device if device and "," not in device else None)
    wks = client.scheduler_info().get("workers", {})
    if not wks:  # a batch cluster whose jobs are still queued: their resources decide how tasks are sent
        log("sweep: waiting for a first worker to join the cluster")
        client.wait_for_workers(1)
        wks = client.scheduler_info().get("workers", {})
    slotted = bool(wks) and all(RESOURCE in (w.get("resources") or {}) for w in wks.values())
    slots = len(wks) if slotted else sum(w.get("nthreads", 1) for w in wks.values()) or 1
    link = _dashboard(client)
    log(f"sweep: scheduler {client.scheduler.address}" + (f", dashboard {link}" if link else " (no dashboard)"))
    progress = Progress(len(rows), slots, log)
    for r in rows:
        if r["status"] == "complete":
            progress.add({"state": "complete", "skipped": True, "wall": 0.0})
    futures = {}
    token = uuid.uuid4().hex[:8]
    try:  # the workers import this module (and Warp, through warpdem) now, not on the clock of --max-wall
        client.run(_ready)
    except Exception:  # noqa: BLE001  (a worker that cannot: its tasks will say why)
        pass
    # --max-wall bounds the whole sweep: a point started later gets the time left
    started = time.time()
    deadline = started + max_wall if max_wall is not None else None
    for r, priority in in_order(todo):
        kw = {"resources": {RESOURCE: 1}} if slotted else {}
        f = client.submit(
            run_point,
            r["name"],
            r["paths"],
            task_device,
            max_wall,
            deadline,
            key=f"warpdem-{r['name']}-{token}",
            pure=False,
            priority=priority,
            **kw,
        )
        futures[f] = r["name"]
    keys = {f.key for f in futures}
    results = []
    pending = set(futures)
    interrupted = False
    last = 0.0
    try:
        while pending:
            try:
                finished, pending = distributed.wait(pending, timeout=min(progress_every, 5.0), return_when="FIRST_COMPLETED")
            except (TimeoutError, getattr(distributed, "TimeoutError", TimeoutError)):
                finished = set()
            for f in finished:
                name = futures[f]
                keys.discard(f.key)
                try:
                    r = f.result()
                except Exception as exc:  # noqa: BLE001  (the task itself failed: a worker died, ...)
                    r = {"name": name, "state": "failed", "rc": None, "wall": 0.0, "error": f"{type(exc).__name__}: {exc}"}
                results.append(r)
                progress.add(r)
                _report(r, log)
            if finished or time.time() - last >= progress_every:
                log(progress.line(_running(client, keys)))
                last = time.time()
    except KeyboardInterrupt:
        interrupted = True
        log("sweep: interrupted; the running points stop with a checkpoint (the same command resumes them)")
    finally:
        _shutdown(client if own_client else None, own_cluster, list(pending) if interrupted else [])
    record = calls.summarise(results, time.time() - started, started, os.uname().nodename, slots)
    if record["points"]:
        calls.append(out_dir, record)
        log(calls.line(record))
    try:
        csv, _ = write_table(out_dir)
        log(f"sweep: results table {csv} (and table.md)")
    except Exception as exc:  # noqa: BLE001  (pandas missing: the runs are what matters)
        log(f"sweep: no results table ({type(exc).__name__}: {exc})")
    states = [r["state"] for r in results]
    failed = [r for r in results if r["state"] == "failed"]
    if failed:
        log(f"sweep: {len(failed)} failed: {', '.join(r['name'] for r in failed)} (their logs: {out_dir}/NAME.log)")
    if interrupted:
        return EXIT_INTERRUPTED
    if failed:
        return EXIT_FAILED
    if any(s in ("paused", "interrupted", "deferred") for s in states) or unstarted:
        more = " (without --resume-only to start the others)" if unstarted else ""
        log("sweep: run the same command again to continue the paused points" + more)
        return EXIT_PAUSED
    return EXIT_OK


def _ready() -> bool:
    return True


def _shutdown(client, cluster, cancel: list):
    """Cancel what is left, close our client and cluster; a second Ctrl-C does not stop this
    (a local worker that closes sends SIGINT to its run, which writes its checkpoint)."""
    for step in (
        (lambda: client.cancel(cancel)) if cancel and client is not None else None,
        client.close if client is not None else None,
        cluster.close if cluster is not None else None,
    ):
        if step is None:
            continue
        for _ in range(3):
            try:
                step()
                break
            except KeyboardInterrupt:
                continue
            except Exception:  # noqa: BLE001  (closing a cluster that is going away anyway)
                break


def _progress(r: dict) -> str:
    """Where a stopped point stands: its stage, its simulated time [s] and the stirrer's turns so
    far against the scenario's (empty when its output names no stage yet)."""
    if not r.get("stage"):
        return ""
    total = r.get("turns_total")
    of = f" of {total:g}" if total else ""
    return f", in stage {r['stage']} at t = {r.get('time', 0.0):.4g} s, {r.get('turns', 0.0):.3f}{of} turns"


def _report(r: dict, log):
    state, name = r["state"], r["name"]
    if state == "complete":
        log(f"sweep: {name} complete ({r['wall']:.0f} s{', resumed' if r.get('resumed') else ''})")
    elif state == "deferred":
        log(f"sweep: {name} not started ({max(r.get('left', 0.0), 0.0):.0f} s of --max-wall left; the same command runs it)")
    elif state in ("paused", "interrupted"):
        log(f"sweep: {name} {state} after {r['wall']:.0f} s{_progress(r)} (checkpoint written; the same command resumes it)")
    else:
        log(f"sweep: {name} FAILED (exit status {r.get('rc')}, status {r.get('status')}):")
        for line in (r.get("error") or "").splitlines():
            log("    " + line)
