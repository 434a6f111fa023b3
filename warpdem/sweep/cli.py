"""The `warpdem sweep` and `warpdem table` subcommands: their arguments and entry points.

Adding the arguments loads nothing (no YAML, Dask, HDF5 or Warp), so that `warpdem --help`
stays quick; the commands import what they need when they run. warpdem/cli.py wires them:

    from warpdem.sweep.cli import add_sweep_arguments, add_table_arguments, sweep_command, table_command
    add_sweep_arguments(sub.add_parser("sweep", help=SWEEP_HELP))
    add_table_arguments(sub.add_parser("table", help=TABLE_HELP))
    COMMANDS["sweep"], COMMANDS["table"] = sweep_command, table_command

`python -m warpdem.sweep sweep ...` and `python -m warpdem.sweep table DIR` run them without it.
"""

from __future__ import annotations

import os

SWEEP_HELP = "run the points of a sweep file (YAML) as Dask tasks, one per GPU, and write their results table"
TABLE_HELP = "the results table of a sweep directory (DIR/table.csv and DIR/table.md)"


def add_sweep_arguments(p):
    p.add_argument("sweep", help="sweep file (YAML): a base scenario and its overrides, see docs/sweep.md")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="directory of the points' scenarios, outputs and logs")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a running Dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=int, default=None, help="local workers (default: one per GPU, else min(2, cores) CPU)")
    p.add_argument("--device", default=None, help="cpu, cuda:K or cuda:0,cuda:1 (default: every GPU, else the CPU)")
    p.add_argument(
        "--max-wall",
        type=float,
        default=None,
        metavar="SECONDS",
        help="the sweep stops after this much wall-clock time: running points pause with a checkpoint, later points get "
        "the time left (exit 3); the same command continues",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="validate and list the points, their state and their rotation's particle-steps; run nothing",
    )
    p.add_argument(
        "--resume-only",
        action="store_true",
        help="run only the paused points (those with a checkpoint), start no other: for a machine's last minutes (exit 3 "
        "while points are left)",
    )
    p.add_argument("--progress-every", type=float, default=30.0, metavar="SECONDS", help="progress line interval (default 30)")
    return p


def add_table_arguments(p):
    p.add_argument("dir", help="a sweep's output directory (warpdem sweep ... -o DIR)")
    return p


def sweep_command(args) -> int:
    """0 every point complete, 1 some failed, 2 invalid sweep (nothing ran), 3 some paused, 130 interrupted."""
    from warpdem.sweep.run import run_sweep  # noqa: PLC0415  (Dask: only when a sweep runs)

    return run_sweep(
        args.sweep,
        args.output,
        scheduler=args.scheduler,
        workers=args.workers,
        device=args.device,
        max_wall=args.max_wall,
        progress_every=args.progress_every,
        dry_run=args.dry_run,
        resume_only=args.resume_only,
    )


def table_command(args) -> int:
    """Write DIR/table.csv and DIR/table.md and print the table; 2 when DIR is not a directory."""
    from warpdem.sweep.table import write_table  # noqa: PLC0415  (pandas, h5py: only when it runs)

    if not os.path.isdir(args.dir):
        print(f"error: {args.dir} is not a directory")
        return 2
    csv, md = write_table(args.dir)
    with open(md) as fh:
        print(fh.read(), end="")
    print(f"wrote {csv} and {md}")
    return 0
