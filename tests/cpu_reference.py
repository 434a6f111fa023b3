"""The CPU side of tests/test_cuda.py, computable here and storable for a machine without it.

The GPU machine's warp is packed without its CPU backend (warp-clang, ../shared/device), so
there the CUDA results are compared with CPU results computed beforehand on a machine with it:

    python tests/cpu_reference.py .devwarp/cpu_reference.npz      # here
    WARPDEM_CPU_REFERENCE=.devwarp/cpu_reference.npz pytest tests/test_cuda.py   # there
    python tests/cpu_reference.py --check REF.npz                 # the CPU bitwise equal to a stored run

Where warp has a CPU backend the tests compute these values in-process instead."""

import os
import sys

import numpy as np

import warpdem as wd
from warpdem.analysis.coarse import Grid, coarse_grain

sys.path.insert(0, os.path.dirname(__file__))
from util import box_column  # noqa: E402

FORCE_STEPS = 200
GRID = ((-5e-3, -5e-3, 0.0), (5e-3, 5e-3, 0.02), (6, 6, 12))
COARSE_WIDTH = 4e-3  # [m]


def load(device, state, **cfg):
    """The box column on `device`, restored to `state` (get_state form)."""
    sim, _, _ = box_column(device, config=wd.SimulationConfig(damping=20.0, check_every=100, **cfg))
    sim.load_state(state)
    return sim


def compute() -> dict:
    """Settled state, forces after FORCE_STEPS steps from it, one recorded step's contact list
    and its coarse-grained fields, all on the CPU. Keys: state/<name>, forces, wall_forces,
    positions_after, rec/<name>, x_rec, radius, field/<name>."""
    sim, _, _ = box_column("cpu", config=wd.SimulationConfig(damping=20.0, check_every=500))
    sim.run(int(0.4 / sim.control.dt_host))
    state = sim.get_state()
    out = {f"state/{k}": np.asarray(v) for k, v in state.items()}
    cpu = load("cpu", state)
    cpu.run(FORCE_STEPS)
    out["forces"], out["wall_forces"], out["positions_after"] = cpu.forces(), cpu.wall_forces(), cpu.positions()
    sim = load("cpu", state)
    rec = sim.record_step()
    out.update({f"rec/{k}": v for k, v in rec.items()})
    out["x_rec"], out["radius"] = sim.positions(), sim.model.particle_radius_host
    fields = coarse_grain(out["x_rec"], out["radius"], rec, Grid(*GRID), COARSE_WIDTH, device="cpu")
    out.update({f"field/{k}": fields[k] for k in ("stress", "volume_fraction", "pressure")})
    return out


def section(ref: dict, prefix: str) -> dict:
    """The entries under `prefix/`, with 0-d arrays turned back into Python scalars."""
    n = len(prefix) + 1
    return {k[n:]: (v.item() if np.ndim(v) == 0 else v) for k, v in ref.items() if k.startswith(prefix + "/")}


def load_file(path: str) -> dict:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _contact_rows(d: dict) -> np.ndarray:
    """The recorded contact list as sorted rows (kind, id_i, id_j, force, branch): the order
    of the list depends on the order in which threads record, its values do not."""
    cols = [
        np.asarray(d[f"rec/{k}"], dtype=np.float64).reshape(len(d["rec/kind"]), -1)
        for k in ("kind", "id_i", "id_j", "force", "branch")
    ]
    rows = np.concatenate(cols, axis=1)
    return rows[np.lexsort(rows.T[::-1])]


def differences(ref: dict, new: dict) -> list[str]:
    """The keys whose arrays are not bitwise equal (rec/*: compared as sorted rows)."""
    if set(ref) != set(new):
        return sorted(set(ref) ^ set(new))
    bad = [k for k in ref if not k.startswith("rec/") and not np.array_equal(np.asarray(ref[k]), np.asarray(new[k]))]
    a, b = _contact_rows(ref), _contact_rows(new)
    if a.shape != b.shape or not np.array_equal(a, b):
        bad.append("rec/*")
    return bad


if __name__ == "__main__":
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    if len(sys.argv) == 3 and sys.argv[1] == "--check":
        ref = load_file(sys.argv[2])
        bad = differences(ref, compute())
        print(f"{len(ref)} arrays against {sys.argv[2]}: " + (f"DIFFER in {bad}" if bad else "all bitwise equal"))
        sys.exit(1 if bad else 0)
    if len(sys.argv) != 2:
        sys.exit("usage: python tests/cpu_reference.py OUT.npz | --check REF.npz")
    np.savez_compressed(sys.argv[1], **compute())
    print(f"wrote {sys.argv[1]}")
