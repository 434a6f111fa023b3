"""Studies as one file: a sweep of scenario points run as Dask tasks, and their results table.

    warpdem sweep STUDY.sweep.yaml -o DIR [--scheduler ADDR] [--workers N] [--device D] [--max-wall S]
    warpdem table DIR

(or `python -m warpdem.sweep sweep ...` / `python -m warpdem.sweep table DIR`; docs/sweep.md).
The sweep file (spec.py), the runner (run.py, needs `dask[distributed]`: `pip install -e
".[sweep]"`), the table (table.py, needs pandas) and the subcommands' arguments (cli.py).
Importing this package loads nothing: the names below import their module when first used.
"""

import importlib

_NAMES = {
    "Point": "spec",
    "Sweep": "spec",
    "SweepError": "spec",
    "expand": "spec",
    "load_sweep": "spec",
    "validate_point": "spec",
    "run_sweep": "run",
    "run_point": "run",
    "collect": "table",
    "write_table": "table",
}

__all__ = list(_NAMES)


def __getattr__(name):
    if name in _NAMES:
        return getattr(importlib.import_module(f"warpdem.sweep.{_NAMES[name]}"), name)
    raise AttributeError(f"module 'warpdem.sweep' has no attribute {name!r}")
