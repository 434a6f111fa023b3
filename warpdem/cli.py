"""Command line: `warpdem run | info | analyze | reduce | plot | demo | sweep | table` (and `python -m warpdem ...`).

Exit status (docs/reliability.md): 0 done, 1 the run failed (unstable, capacity, a full disk),
2 invalid input (scenario, arguments, an unreadable file), 3 paused after --max-wall (continue
with --resume), 130 interrupted (SIGINT, Ctrl-C), 143 terminated (SIGTERM); after 1, 3, 130 and
143 the checkpoint is kept and the output's status says what happened. Each command imports what it
needs when it runs, so that `warpdem --help` and a bad argument answer without loading HDF5,
pydantic, matplotlib or pyvista.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

import warp as wp

from warpdem import __version__
from warpdem.errors import ConfigError, SimulationError
from warpdem.sweep.cli import SWEEP_HELP, TABLE_HELP, add_sweep_arguments, add_table_arguments, sweep_command, table_command

SUMMARY_KEYS = (
    "bead_count",
    "packing_fraction",
    "free_surface_height",
    "depth_over_L",
    "drag_first_half_turn",
    "drag_stationary",
    "drag_first_half_turn_dimensionless",
    "drag_stationary_dimensionless",
)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="warpdem", description="Discrete element method for granular media on CPU and CUDA (NVIDIA Warp)."
    )
    p.add_argument("--version", action="version", version=f"warpdem {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="settle beads around a capped cylinder and stir them; prints the drag")
    d.add_argument("--device", default=None, help="cpu or cuda:0 (default: Warp's default device)")
    d.add_argument("--beads", type=int, default=4000, help="number of beads (default 4000)")
    d.add_argument("--turns", type=float, default=1.0, help="turns of the stirrer (default 1)")
    d.add_argument("--rate", type=float, default=1.0, help="rotation rate [turn/s] (default 1)")
    r = sub.add_parser("run", help="run a scenario file (YAML) and write an HDF5 file")
    r.add_argument("scenario", help="scenario file (YAML), see docs/scenarios.md")
    r.add_argument("-o", "--output", default=None, help="output HDF5 file (default: <scenario name>.h5)")
    r.add_argument("--device", default=None, help="cpu or cuda:0 (default: Warp's default device)")
    r.add_argument("--resume", action="store_true", help="continue from <output>.ckpt")
    r.add_argument("--overwrite", action="store_true", help="start anew over an existing output (deletes it and its checkpoint)")
    r.add_argument(
        "--max-wall",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop after this much wall-clock time with a fresh checkpoint (exit code 3; --resume continues)",
    )
    i = sub.add_parser("info", help="summarise an output file")
    i.add_argument("file")
    a = sub.add_parser("analyze", help="coarse-grained stress and volume fraction averaged over snapshots")
    a.add_argument("file")
    a.add_argument("--window", default="stationary", help="first-half-turn, stationary (default) or T0:T1 in turns")
    a.add_argument("--frame", default="rotating", help="rotating (with the stirrer, default) or lab")
    a.add_argument("--grid", default="10x10x40", help="grid points NXxNYxNZ over the container (default 10x10x40)")
    a.add_argument("--radius", default="2d", help="averaging radius, metres or a multiple of d (default 2d)")
    a.add_argument("--device", default="cpu", help="cpu or cuda:0")
    pl = sub.add_parser("plot", help="draw a figure (PNG) from a run and its analysis")
    pl.add_argument("file")
    pl.add_argument(
        "--figure",
        required=True,
        help="drag, profiles, pressure-map, ellipses (matplotlib), or isosurfaces, "
        'ellipsoids (3D, pyvista: pip install -e ".[viz]")',
    )
    pl.add_argument("--analysis", default=None, help="analysis group, e.g. stationary_rotating (default: the first)")
    pl.add_argument("-o", "--output", default=None, help="PNG file (default: <file>_<figure>.png)")
    pl.add_argument("--size", default=None, help="WIDTHxHEIGHT in pixels (default 720x540, 1200x900 for the 3D figures)")
    rd = sub.add_parser("reduce", help="copy a run without its snapshots (attributes, time series, analyses) for results/")
    rd.add_argument("file")
    rd.add_argument("output")
    rd.add_argument(
        "--fields",
        choices=("float32", "float64"),
        default="float32",
        help="analysis fields rounded to float32 without their principal axes (default: a third of the size) or kept bitwise",
    )
    ck = sub.add_parser("checkpoint", help="pack a run's checkpoint into parts to move it to another machine, or unpack it")
    cks = ck.add_subparsers(dest="action", required=True)
    cp = cks.add_parser("pack", help="CKPT into DIR: parts of at most --part-mib MiB and a manifest (NAME.travel.json)")
    cp.add_argument("checkpoint", help="a run's checkpoint (OUTPUT.h5.ckpt)")
    cp.add_argument("dir", help="the folder the parts go to")
    cp.add_argument("--part-mib", type=float, default=15.0, help="largest part [MiB] (default 15)")
    cu = cks.add_parser("unpack", help="the parts listed by MANIFEST, checked, back into a checkpoint (bitwise the packed one)")
    cu.add_argument("manifest", help="DIR/NAME.travel.json written by pack (the parts beside it)")
    cu.add_argument("checkpoint", help="the checkpoint to write (OUTPUT.h5.ckpt next to the run's output; never replaced)")
    add_sweep_arguments(sub.add_parser("sweep", help=SWEEP_HELP))
    add_table_arguments(sub.add_parser("table", help=TABLE_HELP))
    return p


def _run(args) -> int:
    from warpdem.stirring.config import Scenario  # noqa: PLC0415  (loads pydantic: only when a command runs)
    from warpdem.stirring.progress import configure_logging  # noqa: PLC0415  (idem)
    from warpdem.stirring.runner import SIGTERM, Terminated, run_scenario  # noqa: PLC0415  (idem)

    if args.resume and args.overwrite:
        raise ConfigError(["--resume and --overwrite: choose one (continue the run, or start anew over it)"])
    scn = Scenario.from_yaml(args.scenario)
    configure_logging()
    out = args.output or scn.name + ".h5"

    SIGTERM.pending = False
    previous = signal.signal(signal.SIGTERM, SIGTERM)
    try:
        summary = run_scenario(scn, out, device=args.device, resume=args.resume, max_wall=args.max_wall, overwrite=args.overwrite)
    except Terminated:
        print("terminated (SIGTERM)", file=sys.stderr)
        return 143
    finally:
        signal.signal(signal.SIGTERM, previous)
    if summary.get("paused"):
        print(
            f"paused: {out} and {out}.ckpt written; continue with: warpdem run {args.scenario} -o {out} --resume", file=sys.stderr
        )
        return 3
    print(f"wrote {out}")
    for k in SUMMARY_KEYS:
        if k in summary:
            print(f"  {k} = {summary[k]:.5g}")
    return 0


def _unreadable(path: str, exc: Exception) -> ConfigError:
    return ConfigError([f"{path!r}: not a readable warpdem output ({type(exc).__name__}: {str(exc)[:200]})"])


def _info(args) -> int:
    from warpdem.io.output import info  # noqa: PLC0415  (loads h5py: only when a command runs)

    print(info(args.file))
    from warpdem.analysis.tables import half_turns  # noqa: PLC0415  (loads pandas: only for this command)

    try:
        ht = half_turns(args.file)
    except KeyError as exc:  # a file of another layout: the summary above stands alone
        print(f"  per half turn: not available ({exc!r} missing)")
        return 0
    if len(ht["turns"]):
        print("  per half turn, to turn " + " ".join(f"{t:.3g}" for t in ht["turns"]))
        print("    drag / (rho_g g L^2 D)  " + " ".join(f"{v:.2f}" for v in ht["drag_dimensionless"]))
        print("    side wall load / weight " + " ".join(f"{v:+.3f}" for v in ht["side_wall_load_fraction"]))
    return 0


def _reduce(args) -> int:
    from warpdem.io.reduce import reduce  # noqa: PLC0415  (idem)

    tmp = args.output + ".tmp"  # reduce's temporary file: removed when it fails
    tmp_before = os.path.exists(tmp)
    try:
        text = reduce(args.file, args.output, fields=args.fields)
    except BaseException as exc:
        if not tmp_before and os.path.exists(tmp):
            os.remove(tmp)
        if isinstance(exc, (OSError, KeyError, ValueError)) and not isinstance(exc, ConfigError):
            raise _unreadable(args.file, exc) from None
        raise
    print(f"wrote {args.output}: {text}")
    return 0


def _checkpoint(args) -> int:
    from warpdem.io import travel  # noqa: PLC0415

    if args.action == "pack":
        paths = travel.pack(args.checkpoint, args.dir, part_bytes=int(args.part_mib * 2**20))
        size = sum(os.path.getsize(p) for p in paths[:-1])
        print(
            f"packed {args.checkpoint} ({os.path.getsize(args.checkpoint) / 2**20:.1f} MiB) into {len(paths) - 1} parts "
            f"of {size / 2**20:.1f} MiB in all; unpack with: warpdem checkpoint unpack {paths[-1]} CHECKPOINT"
        )
        return 0
    record = travel.unpack(args.manifest, args.checkpoint)
    print(f"wrote {args.checkpoint} ({len(record['parts'])} parts checked); resume with: warpdem run SCENARIO -o OUTPUT --resume")
    return 0


def _plot(args) -> int:
    from warpdem.viz.plots import plot  # noqa: PLC0415  (loads matplotlib or pyvista: only when a command runs)

    print(f"wrote {plot(args.file, args.figure, args.analysis, args.output, args.size)}")
    return 0


def _analyze(args) -> int:
    from warpdem.analysis.fields import analyze, parse_grid  # noqa: PLC0415  (loads h5py: only when a command runs)
    from warpdem.io import vtk  # noqa: PLC0415  (only when analyze runs)
    from warpdem.io.output import open_output  # noqa: PLC0415  (loads h5py)

    if not os.path.isfile(args.file):
        raise ConfigError([f"{args.file!r}: does not exist"])
    try:
        with open_output(args.file) as h:
            status = h.attrs.get("status")
        if status not in (None, "complete"):
            print(f"warning: {args.file} has status {status!r}: the analysis covers the snapshots so far", file=sys.stderr)
        # the .vti is a ParaView copy of the fields the file already holds: without pyvista the
        # analysis is written all the same, and the note says how to get the copy
        vti = vtk.available()
        analyze(args.file, args.window, args.frame, parse_grid(args.grid), args.radius, device=args.device, vti=vti)
        if not vti:
            print("note: no .vti file for ParaView written: it needs pyvista (pip install warpdem[viz])", file=sys.stderr)
    except (ConfigError, SimulationError):
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise _unreadable(args.file, exc) from None
    return 0


def _demo(args) -> int:
    problems = []
    if args.beads < 100:
        problems.append(f"--beads = {args.beads}: must be >= 100")
    if not args.turns > 0:
        problems.append(f"--turns = {args.turns}: must be > 0")
    if not 0 < args.rate <= 10:
        problems.append(f"--rate = {args.rate}: allowed range is (0, 10] turn/s")
    if problems:
        print("\n".join(problems), file=sys.stderr)
        return 2
    from warpdem.examples.demo import run_demo  # noqa: PLC0415  (only the demo needs it)

    try:
        run_demo(args.device, args.beads, args.turns, args.rate)
    except (ConfigError, SimulationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


COMMANDS = {
    "run": _run,
    "info": _info,
    "reduce": _reduce,
    "checkpoint": _checkpoint,
    "plot": _plot,
    "analyze": _analyze,
    "demo": _demo,
    "sweep": sweep_command,
    "table": table_command,
}


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING  # no start-up banner or module-load lines, warnings stay
    if args.command == "demo":
        return _demo(args)
    try:
        return COMMANDS[args.command](args)
    except ConfigError as exc:
        print("error: invalid input:\n" + "\n".join("  " + p for p in exc.problems), file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print("error: out of memory (a smaller scenario, or a device with more memory)", file=sys.stderr)
        return 1
    except OSError as exc:  # a full disk, a file that vanished: the run failed, not the input
        print(f"error: {exc.strerror or exc}" + (f": {exc.filename!r}" if exc.filename else ""), file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
