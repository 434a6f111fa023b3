"""`python -m warpdem.sweep sweep STUDY.yaml -o DIR ...` and `python -m warpdem.sweep table DIR`
(what `warpdem sweep` and `warpdem table` run)."""

import argparse
import sys

from warpdem.sweep.cli import SWEEP_HELP, TABLE_HELP, add_sweep_arguments, add_table_arguments, sweep_command, table_command


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m warpdem.sweep")
    sub = p.add_subparsers(dest="command", required=True)
    add_sweep_arguments(sub.add_parser("sweep", help=SWEEP_HELP))
    add_table_arguments(sub.add_parser("table", help=TABLE_HELP))
    args = p.parse_args(argv)
    return sweep_command(args) if args.command == "sweep" else table_command(args)


if __name__ == "__main__":
    sys.exit(main())
