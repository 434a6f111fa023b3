"""Command line: `warpdem demo` (and `python -m warpdem demo`)."""

from __future__ import annotations

import argparse
import sys

from warpdem import __version__


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="warpdem", description="Discrete element method for granular media on CPU and CUDA (NVIDIA Warp).")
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
    r.add_argument("--max-wall", type=float, default=None, metavar="SECONDS",
                   help="stop after this much wall-clock time with a fresh checkpoint (exit code 3; --resume continues)")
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
    pl.add_argument("--figure", required=True, help="drag, profiles, pressure-map, ellipses (matplotlib), or isosurfaces, "
                    "ellipsoids (3D, pyvista: pip install -e \".[viz]\")")
    pl.add_argument("--analysis", default=None, help="analysis group, e.g. stationary_rotating (default: the first)")
    pl.add_argument("-o", "--output", default=None, help="PNG file (default: <file>_<figure>.png)")
    pl.add_argument("--size", default=None, help="WIDTHxHEIGHT in pixels (default 720x540, 1200x900 for the 3D figures)")
    rd = sub.add_parser("reduce", help="copy a run without its snapshots (attributes, time series, analyses) for results/")
    rd.add_argument("file")
    rd.add_argument("output")
    rd.add_argument("--fields", choices=("float32", "float64"), default="float32",
                    help="analysis fields rounded to float32 without their principal axes (default: a third of the size) or kept bitwise")
    args = p.parse_args(argv)
    if args.command in ("run", "info", "analyze", "plot", "reduce"):
        import warp as wp  # noqa: PLC0415

        from warpdem.errors import ConfigError, SimulationError  # noqa: PLC0415

        wp.config.quiet = True
        try:
            if args.command == "info":
                from warpdem.stirring.runner import info  # noqa: PLC0415

                print(info(args.file))
                return 0
            if args.command == "reduce":
                from warpdem.analysis.results import reduce  # noqa: PLC0415

                sizes = reduce(args.file, args.output, fields=args.fields)
                print(f"wrote {args.output}: {sizes}")
                return 0
            if args.command == "plot":
                from warpdem.viz.plots import plot  # noqa: PLC0415

                print(f"wrote {plot(args.file, args.figure, args.analysis, args.output, args.size)}")
                return 0
            if args.command == "analyze":
                from warpdem.analysis.fields import analyze, parse_grid  # noqa: PLC0415

                analyze(args.file, args.window, args.frame, parse_grid(args.grid), args.radius, device=args.device)
                return 0
            from warpdem.stirring.config import Scenario  # noqa: PLC0415

            scn = Scenario.from_yaml(args.scenario)
            out = args.output or scn.resolved["name"] + ".h5"
            summary = scn.run(out, device=args.device, resume=args.resume, max_wall=args.max_wall)
            if summary.get("paused"):
                print(f"paused: {out} and {out}.ckpt written; continue with: warpdem run {args.scenario} -o {out} --resume", file=sys.stderr)
                return 3
            print(f"wrote {out}")
            for k in ("bead_count", "packing_fraction", "free_surface_height", "depth_over_L", "drag_first_half_turn", "drag_stationary",
                      "drag_first_half_turn_dimensionless", "drag_stationary_dimensionless"):
                if k in summary:
                    print(f"  {k} = {summary[k]:.5g}")
            return 0
        except ConfigError as exc:
            print("error: invalid input:\n" + "\n".join("  " + p for p in exc.problems), file=sys.stderr)
            return 2
        except SimulationError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
    if args.command == "demo":
        import warp as wp  # noqa: PLC0415

        from warpdem.examples.demo import run_demo  # noqa: PLC0415
        from warpdem.errors import ConfigError, SimulationError  # noqa: PLC0415

        wp.config.quiet = True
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
        try:
            run_demo(args.device, args.beads, args.turns, args.rate)
        except (ConfigError, SimulationError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
