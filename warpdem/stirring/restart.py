"""What a run keeps across a stop: the checkpoint's meta data, the scenario changes a resume
may make, resuming from a checkpoint (`<output>.ckpt`) and starting a new output.

A new run refuses an existing output or checkpoint unless asked to overwrite it; a resume
refuses a changed scenario except for the keys of RESUME_MAY_CHANGE (raised capacities take
the checkpoint's contact arrays, padded with empty slots), and rebuilds a missing output from
the checkpoint, saying what was lost (docs/reliability.md)."""

from __future__ import annotations

import json
import os

import numpy as np

from warpdem.engine import InsertionSchedule
from warpdem.errors import ConfigError
from warpdem.io.checkpoint import read_checkpoint
from warpdem.io.output import TIMESERIES
from warpdem.io.provenance import provenance, resumed_with
from warpdem.stirring.config import REMOVED_KEYS, ScenarioModel

# where a run is (checkpointed): the stage and whether it is set up, where the stage started,
# the next snapshot, the summary numbers so far and when the rotation started
NEW_META = {
    "stage": "pour_below",
    "entered": False,
    "stage_t0": 0.0,
    "stage_step0": 0,
    "snapshot_index": 0,
    "summary": {},
    "t_rot0": None,
    "next_snapshot_turn": None,
}
META_KEYS = tuple(NEW_META)

# keys a resumed run may change: stop thresholds, capacities and reporting cadence, not the
# physics (a run stopped by a transient overlap or a capacity overflow goes on with the setting
# raised: larger capacities take the checkpoint's contact arrays, padded)
RESUME_MAY_CHANGE = (
    ("engine", "max_overlap_fraction"),
    ("engine", "max_neighbors"),
    ("engine", "max_mesh_candidates"),
    ("engine", "max_mesh_contacts"),
    ("engine", "check_every"),
    ("output", "progress_every_seconds"),
    ("output", "checkpoint_every_seconds"),
    ("output", "checkpoint_every_steps"),
)
CAPACITIES = ("max_neighbors", "max_mesh_candidates", "max_mesh_contacts")


def _defaults(section: str) -> dict:
    field = ScenarioModel.model_fields.get(section)
    model = getattr(field, "annotation", None)
    fields = getattr(model, "model_fields", {})
    return {k: f.default for k, f in fields.items() if not f.is_required()}


def scenario_changes(old_text: str, new_text: str) -> tuple[list[str], list[str]]:
    """(keys that differ and forbid a resume, allowed changes as 'key: old -> new')."""
    old, new = json.loads(old_text), json.loads(new_text)
    for d in (old, new):  # where the scenario file lies is no part of the run: a moved file resumes
        d.pop("base_dir", None)
    # a key the schema gained since the checkpoint was written, at its default, is no change;
    # nor is a key it lost, left at null
    for sec in set(old) | set(new):
        a, b = old.get(sec), new.get(sec)
        if not (isinstance(a, dict) and isinstance(b, dict)):
            continue
        for key, default in _defaults(sec).items():
            if key not in a and b.get(key) == default:
                a[key] = default
        for key in REMOVED_KEYS.get(sec, ()):
            if a.get(key) is None and key not in b:
                a.pop(key, None)
    allowed = []
    for sec, key in RESUME_MAY_CHANGE:
        a, b = old.get(sec, {}).pop(key, None), new.get(sec, {}).pop(key, None)
        if a != b:
            allowed.append(f"{sec}.{key}: {a} -> {b}")
    blocking = []
    for sec in sorted(set(old) | set(new)):
        a, b = old.get(sec), new.get(sec)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            blocking += [f"{sec}.{k}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        else:
            blocking.append(sec)
    return blocking, allowed


def resume(run) -> None:
    """Continue from the checkpoint: state, random generator, stage, time series; the output
    drops what came after the checkpoint."""
    if not os.path.exists(run.ckpt):
        raise ConfigError([f"--resume: no checkpoint {run.ckpt!r} next to the output; start without --resume"])
    meta, z = read_checkpoint(run.ckpt)
    lacking = [k for k in (*META_KEYS, "scenario", "with_mesh", "domain", "rng") if k not in meta]
    lacking += [k for k in ("x_by_id", *("ts/" + c for c in TIMESERIES)) if k not in z]
    if lacking:
        raise ConfigError([f"checkpoint {run.ckpt!r} lacks {', '.join(lacking[:5])}: not a warpdem run checkpoint"])
    blocking, allowed = scenario_changes(meta["scenario"], run.scn.to_text())
    if blocking:
        raise ConfigError(
            [
                f"--resume: the scenario differs from the one in {run.ckpt!r} in {', '.join(blocking[:8])}; "
                f"resume with the same file (only {', '.join('.'.join(k) for k in RESUME_MAY_CHANGE)} may change) "
                "or start anew"
            ]
        )
    old_engine = json.loads(meta["scenario"]).get("engine", {})
    lowered = [
        f"engine.{k}: {old_engine[k]} -> {getattr(run.cfg.engine, k)}"
        for k in CAPACITIES
        if isinstance(old_engine.get(k), int) and getattr(run.cfg.engine, k) < old_engine[k]
    ]
    if lowered:
        raise ConfigError([f"--resume: {', '.join(lowered)}: a resume may raise a capacity, not lower it"])
    for change in allowed:
        run.log.info(f"resuming with {change}")
    run.meta = {k: meta[k] for k in META_KEYS}  # the stage first: make_sim sets the fill frictions from it
    domain = tuple(tuple(c) for c in meta["domain"])
    run.make_sim(
        z["x_by_id"], meta["with_mesh"], domain, restoring=True, insertion=InsertionSchedule.from_arrays(z, "insertion/")
    )
    run.sim.restore_exact_state(pad_to_capacity(run.sim, {k[6:]: v for k, v in z.items() if k.startswith("exact/")}))
    run.record.rows = {k: z["ts/" + k].tolist() for k in TIMESERIES}
    run.rng.bit_generator.state = meta["rng"]
    if os.path.exists(run.output):
        try:
            run.source = run.record.out.reopen_for_resume(
                run.meta["snapshot_index"], run.device_text, run.sim.step_count, run.scn.to_text(), allowed, provenance()
            )
        except (OSError, KeyError, ValueError) as exc:
            raise ConfigError(
                [
                    f"--resume: the output {run.output!r} is unreadable ({type(exc).__name__}: {str(exc)[:200]}); "
                    "it is left as it is: "
                    "restore it, or move it away and --resume rebuilds it from the checkpoint (without its "
                    f"{run.meta['snapshot_index']} snapshots), or start anew with --overwrite"
                ]
            ) from None
    else:
        rebuild_output(run, run.meta["snapshot_index"], meta.get("source") or {})
    run.flush()
    run._last_ckpt_step = run.sim.step_count
    run.log.info(f"resumed from {run.ckpt} at step {run.sim.step_count} (stage {run.meta['stage']}, t = {run.sim.time:.4g} s)")


def pad_to_capacity(sim, exact: dict) -> dict:
    """The checkpoint's contact arrays padded to the simulation's capacities (slots x beads),
    when the scenario raised engine.max_* on resume; a slot beyond its bead's count is unused,
    so empty slots continue the run as before. Smaller capacities stay refused (their shapes differ)."""
    out = dict(exact)
    for key, v in exact.items():
        name = key.partition(".")[2]
        a = getattr(sim.contacts, name, None) if key.startswith("contacts.") else None
        if a is None or a.ndim < 2 or v.ndim < 2 or v.shape[0] >= a.shape[0] or tuple(v.shape[1 : a.ndim]) != a.shape[1:]:
            continue
        pad = np.full((a.shape[0] - v.shape[0],) + v.shape[1:], -1 if name == "mesh_contact_key" else 0, dtype=v.dtype)
        out[key] = np.concatenate([v, pad])
    return out


def rebuild_output(run, lost: int, earlier: dict) -> None:
    """A new output for a resume whose output file is missing: the header, and at the next
    flush the checkpoint's time series and summary; the `lost` snapshots written before
    are gone, which the log and the file's `rebuilt_from_checkpoint` attribute say. `earlier`:
    the lost output's source attributes, from the checkpoint (a change of code is listed, as a
    resume onto the output lists it)."""
    run.write_header()
    what = f"snapshots 0 to {lost - 1} were in the missing file and are lost" if lost else "no snapshot was lost"
    note = f"step {run.sim.step_count}: the output was missing, rebuilt from {run.ckpt}; {what}"
    attrs = {"rebuilt_from_checkpoint": note}
    parts = resumed_with(earlier, run.source, run.sim.step_count) if earlier else None
    if parts is not None:
        attrs["resumed_with_source"] = run.source["resumed_with_source"] = parts
    run.record.out.set_attrs(attrs)
    run.log.info(f"the output {run.output!r} was missing: rebuilt from the checkpoint (header, time series, summary); {what}")


def start_new(run, overwrite: bool) -> None:
    """A new output (its header) after the checks: an existing output or checkpoint is
    deleted only with `overwrite`; the output's folder must exist and be writable."""
    if os.path.isdir(run.output):
        raise ConfigError([f"output {run.output!r} is a directory; give a file name (-o run.h5)"])
    existing = [p for p in (run.output, run.ckpt) if os.path.lexists(p)]
    if existing and not overwrite:
        raise ConfigError(
            [
                f"output {existing[0]!r} exists: continue that run with --resume, "
                "or start anew with --overwrite (which deletes it and its checkpoint)"
            ]
        )
    folder = os.path.dirname(os.path.abspath(run.output))
    if not os.path.isdir(folder):
        raise ConfigError([f"output {run.output!r}: the folder {folder!r} does not exist"])
    if not os.access(folder, os.W_OK):
        raise ConfigError([f"output {run.output!r}: the folder {folder!r} is not writable"])
    for p in existing:
        os.remove(p)
    run.write_header()
