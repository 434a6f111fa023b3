"""Write the LIGGGHTS inputs of the cross-check, run LIGGGHTS (serial) and store its references.

    python tests/liggghts/make_references.py            # all cases
    python tests/liggghts/make_references.py -k belt    # cases whose name contains 'belt'
    python tests/liggghts/make_references.py --inputs-only

For every case of `cases.all_cases()` this writes tests/liggghts/inputs/<name>.in (and the
STL of a mesh case), runs `liggghts -in <name>.in` in a scratch folder when the binary is
found (LIGGGHTS_BIN, else `liggghts` on PATH), reads its per-step dump (id x v f omega at
17 significant digits) and writes tests/liggghts/reference/<name>.json: the case itself (all
that warpdem needs to rebuild it), the measurements of `cases.measure` on the LIGGGHTS run,
and the LIGGGHTS version line. Without LIGGGHTS it writes the inputs only and says so; it
never writes a reference that LIGGGHTS did not produce.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import cases as C  # noqa: E402

INPUTS = HERE / "inputs"
REFERENCE = HERE / "reference"
DUMP_COLUMNS = ["id", "x", "y", "z", "vx", "vy", "vz", "fx", "fy", "fz", "omegax", "omegay", "omegaz"]


def _f(x):
    return repr(float(x))


def _vec(a):
    return " ".join(_f(x) for x in a)


def write_stl(path, mesh):
    v = np.asarray(mesh["vertices"], dtype=np.float64)
    lines = ["solid warpdem"]
    for t in mesh["triangles"]:
        a, b, c = v[t]
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        lines += [f"  facet normal {_vec(n)}", "    outer loop"] + [f"      vertex {_vec(p)}" for p in (a, b, c)]
        lines += ["    endloop", "  endfacet"]
    lines.append("endsolid warpdem")
    path.write_text("\n".join(lines) + "\n")


def _box(case):
    pts = np.asarray(case["x"], dtype=np.float64)
    if "mesh" in case:
        verts = np.asarray(case["mesh"]["vertices"], dtype=np.float64)
        travel = np.asarray(case["mesh_velocity"]) * case["steps"] * case["dt"]
        pts = np.vstack([pts, verts, verts + travel])
    if "plane" in case:
        pts = np.vstack([pts, case["plane"]["point"]])
    pad = 8 * case["radius"]
    return pts.min(axis=0) - pad, pts.max(axis=0) + pad


def liggghts_input(case, stl_name=None):
    """The LIGGGHTS 3.8 input script of one case (serial, SI units, dump every step)."""
    lo, hi = _box(case)
    d = 2 * case["radius"]
    s = [
        f"# warpdem LIGGGHTS cross-check: {case['name']} (written by tests/liggghts/make_references.py)",
        "atom_style granular",
        "atom_modify map array",
        "boundary f f f",
        "newton off",
        "communicate single vel yes",
        "units si",
        "hard_particles yes",  # allows E > 1 GPa in SI units
        f"region domain block {_f(lo[0])} {_f(hi[0])} {_f(lo[1])} {_f(hi[1])} {_f(lo[2])} {_f(hi[2])} units box",
        "create_box 1 domain",
        f"neighbor {_f(0.5 * d)} bin",
        "neigh_modify delay 0",
        # one material type for beads, walls and meshes (walls of the bead's material)
        f"fix m1 all property/global youngsModulus peratomtype {_f(case['E'])}",
        f"fix m2 all property/global poissonsRatio peratomtype {_f(case['nu'])}",
        f"fix m3 all property/global coefficientRestitution peratomtypepair 1 {_f(case['e'])}",
        f"fix m4 all property/global coefficientFriction peratomtypepair 1 {_f(case['mu'])}",
        "pair_style gran model hertz tangential history",
        "pair_coeff * *",
        f"timestep {_f(case['dt'])}",
    ]
    if case["kind"] == "plane":
        assert case["plane"]["normal"] == [0, 0, 1]
        s.append(f"fix wall all wall/gran model hertz tangential history primitive type 1 zplane {_f(case['plane']['point'][2])}")
    elif case["kind"] == "mesh":
        s.append(f"fix cad all mesh/surface file {stl_name} type 1")
        s.append("fix wall all wall/gran model hertz tangential history mesh n_meshes 1 meshes cad")
        if any(case["mesh_velocity"]):
            s.append(f"fix belt all move/mesh mesh cad linear {_vec(case['mesh_velocity'])}")
    g = np.asarray(case["gravity"], dtype=np.float64)
    if np.any(g):
        gn = float(np.linalg.norm(g))
        s.append(f"fix gravi all gravity {_f(gn)} vector {_vec(g / gn)}")
    for k, (x, v) in enumerate(zip(case["x"], case["v"]), start=1):
        s += [
            f"create_atoms 1 single {_vec(x)} units box",
            f"set atom {k} diameter {_f(d)} density {_f(case['density'])}",
            f"group b{k} id {k}",
            f"velocity b{k} set {_vec(v)} units box",
        ]
    s += [
        "fix integr all nve/sphere",
        f"dump traj all custom 1 traj.dump {' '.join(DUMP_COLUMNS)}",
        'dump_modify traj sort id format "%d' + " %.17g" * (len(DUMP_COLUMNS) - 1) + '"',
        "thermo 1000",
        f"run {case['steps']}",
    ]
    return "\n".join(s) + "\n"


def read_dump(path, n_atoms):
    """Per-step arrays x, v, f, w (S, N, 3) from a LAMMPS text dump sorted by id."""
    rows = []
    lines = path.read_text().splitlines()
    k = 0
    while k < len(lines):
        if lines[k].startswith("ITEM: ATOMS"):
            block = [list(map(float, lines[k + 1 + a].split())) for a in range(n_atoms)]
            rows.append(block)
            k += 1 + n_atoms
        else:
            k += 1
    a = np.asarray(rows)  # (S, N, 13)
    return a[..., 1:4], a[..., 4:7], a[..., 7:10], a[..., 10:13]


def liggghts_binary():
    return os.environ.get("LIGGGHTS_BIN") or shutil.which("liggghts") or shutil.which("lmp_serial")


def run_case(case, exe):
    INPUTS.mkdir(exist_ok=True)
    stl = None
    if case["kind"] == "mesh":
        stl = f"{case['name']}.stl"
        write_stl(INPUTS / stl, case["mesh"])
    text = liggghts_input(case, stl)
    (INPUTS / f"{case['name']}.in").write_text(text)
    if exe is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "in.case").write_text(text)
        if stl:
            shutil.copy(INPUTS / stl, tmp / stl)
        cmd = [exe, "-in", "in.case", "-log", "log.liggghts", "-echo", "none"]
        proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if proc.returncode != 0 or not (tmp / "traj.dump").exists():
            tail = f"{proc.stdout[-3000:]}\n{proc.stderr[-2000:]}"
            raise RuntimeError(f"{case['name']}: LIGGGHTS failed ({proc.returncode}):\n{tail}")
        version = next((ln.strip() for ln in proc.stdout.splitlines() if ln.startswith("LIGGGHTS")), "LIGGGHTS (unknown version)")
        for bad in ("WARNING", "ERROR"):
            for ln in proc.stdout.splitlines():
                if ln.startswith(bad):
                    print(f"  {case['name']}: {ln.strip()}")
        x, v, f, w = read_dump(tmp / "traj.dump", len(case["x"]))
    # the dumped force includes fix gravity's m g; the compared force is the contact force alone
    # (as warpdem's Simulation.forces()). LIGGGHTS' mass: density * pi d^3 / 6
    f = f - C.RHO * 4.0 / 3.0 * np.pi * case["radius"] ** 3 * np.asarray(case["gravity"], dtype=np.float64)
    if len(x) != case["steps"] + 1:
        raise RuntimeError(f"{case['name']}: dump has {len(x)} steps, expected {case['steps'] + 1}")
    ref = {
        "case": case,
        "liggghts": {"version": version, "command": "liggghts -in <name>.in -echo none (serial)"},
        "measured": C.measure(case, x, v, w, f),
    }
    REFERENCE.mkdir(exist_ok=True)
    (REFERENCE / f"{case['name']}.json").write_text(json.dumps(ref, indent=1) + "\n")
    return ref


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-k", default="", help="only the cases whose name contains this")
    ap.add_argument("--inputs-only", action="store_true", help="write the inputs, do not run LIGGGHTS")
    args = ap.parse_args(argv)
    exe = None if args.inputs_only else liggghts_binary()
    if exe is None and not args.inputs_only:
        print("LIGGGHTS not found (set LIGGGHTS_BIN or install the Debian package 'liggghts'): writing the inputs only")
    for case in C.all_cases():
        if args.k not in case["name"]:
            continue
        ref = run_case(case, exe)
        if ref:
            m = ref["measured"]
            keys = ("restitution", "vt", "spin", "t_contact", "delta_max", "f_max", "ft_mean")
            print(f"{case['name']:36s} " + " ".join(f"{k}={m[k]:.6g}" for k in keys if isinstance(m.get(k), float)))
            if "sample_steps" in m:
                print(f"{'':36s} vt(t) = {np.round(m['vt'], 6).tolist()}  spin(t) = {np.round(m['spin'], 3).tolist()}")
        else:
            print(f"{case['name']:36s} input written")


if __name__ == "__main__":
    main()
