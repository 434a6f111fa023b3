"""The files the notebooks (notebooks/) draw: the runs in results/, or small CPU runs
(scenarios/small/nb_*.yaml) run on first use and cached. The notebooks read them through the
results table (warpdem.sweep.table.notebook_table, which picks one or the other with
enough_for).

    results_dir(), find_results()                        # results/ and its complete files
    enough_for("fig2", table)                            # whether a table's rows can draw a figure
    small_runs("fig2")                                   # the cached small runs of a figure
    small_run("nb_E5MPa_h0.6L")                          # run, analyse, reduce and cache a small scenario
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import os
import time
from pathlib import Path

from warpdem import __version__
from warpdem.analysis.fields import analyze
from warpdem.analysis.runfile import attr, open_run
from warpdem.analysis.tables import depth_series, stiffness_series
from warpdem.errors import ConfigError
from warpdem.io.reduce import reduce
from warpdem.stirring.config import Scenario
from warpdem.stirring.runner import run_scenario

__all__ = [
    "SMALL",
    "ANALYSIS_WINDOWS",
    "ANALYSIS_GRID",
    "repo_root",
    "results_dir",
    "cache_dir",
    "find_results",
    "cached_path",
    "small_run",
    "small_runs",
    "check_figure",
    "enough_for",
]

# Small CPU stand-ins for the paper's runs (scenarios/small/nb_*.yaml), by figure.
SMALL = {
    "fig2": ["nb_E5MPa_h0.6L", "nb_E5MPa_h1.25L", "nb_E20MPa_h0.6L", "nb_E20MPa_h1.25L"],
    "fig3": ["nb_E5MPa_h1.25L", "nb_E20MPa_h1.25L"],
    "fig4": ["nb_E5MPa_h0.6L", "nb_E5MPa_h1.25L", "nb_E20MPa_h0.6L", "nb_E20MPa_h1.25L"],
    "fig5": ["nb_E20MPa_h0.6L", "nb_E20MPa_h1.25L"],
    "fig7": ["nb_E20MPa_h1.25L"],
}
ANALYSIS_WINDOWS = ("first-half-turn", "stationary")
ANALYSIS_GRID = (10, 10, 40)  # the paper's grid


def repo_root() -> Path:
    """The source checkout holding this package (scenarios/, results/, notebooks/)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / "scenarios").is_dir():
        raise ConfigError([f"{root}: not a warpdem source checkout (no scenarios/); the notebooks need one (pip install -e .)"])
    return root


def results_dir() -> Path:
    """results/ of the source checkout: the reduced GPU runs of the study."""
    return repo_root() / "results"


def cache_dir() -> Path:
    """Where the notebooks keep their small runs: $WARPDEM_NOTEBOOK_CACHE, else notebooks/_cache/."""
    d = Path(os.environ.get("WARPDEM_NOTEBOOK_CACHE") or repo_root() / "notebooks" / "_cache")
    d.mkdir(parents=True, exist_ok=True)
    return d


def find_results(directory=None) -> list[str]:
    """Complete warpdem files (status `complete`) in `directory` (default results/), sorted."""
    directory = Path(directory) if directory is not None else results_dir()
    out = []
    for p in sorted(glob.glob(str(directory / "*.h5"))):
        try:
            with open_run(p) as h:
                if attr(h, "status", "") == "complete":
                    out.append(p)
        except ConfigError:
            continue
    return out


@contextlib.contextmanager
def _lock(path):
    """An exclusive lock file, so that notebooks run at the same time share one run."""
    try:
        import fcntl  # noqa: PLC0415  POSIX only: elsewhere the runs are not shared between processes
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _small_scenario(scenario):
    path = Path(scenario)
    if path.suffix not in (".yaml", ".yml"):
        path = repo_root() / "scenarios" / "small" / f"{scenario}.yaml"
    return path, Scenario.from_yaml(str(path))


def cached_path(scenario: str, cache=None) -> Path:
    """Where small_run keeps `scenario`: <cache>/<name>-<key>.h5, the key hashing the scenario's
    keys, the analysis settings and the warpdem version (a changed scenario runs again)."""
    _, scn = _small_scenario(scenario)
    settings = {"scenario": scn.user_keys(), "windows": ANALYSIS_WINDOWS, "grid": ANALYSIS_GRID, "version": __version__}
    key = hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:10]
    cache = Path(cache) if cache is not None else cache_dir()
    return cache / f"{scn.resolved['name']}-{key}.h5"


def small_run(scenario: str, cache=None, device: str = "cpu", log=print) -> str:
    """The reduced, analysed file of a small scenario (a name from scenarios/small/ or a YAML
    path), run on `device` into `cache` (default cache_dir()) on first use and found there
    afterwards (cached_path). Runs through run_scenario, analyses with analysis.fields.analyze
    (windows first-half-turn and stationary, rotating frame, 10x10x40, R = 2 d) as `warpdem
    analyze` does, then reduce(); the full run file is deleted."""
    path, scn = _small_scenario(scenario)
    out = cached_path(str(path), cache)
    if out.exists():
        return str(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _lock(str(out) + ".lock"):
        if out.exists():  # another process ran it while we waited
            return str(out)
        full = out.with_suffix(".run.h5")
        t0 = time.perf_counter()
        c0 = time.process_time()
        log(f"running {path.name} on {device} (cached as {out})")
        run_scenario(scn, str(full), device=device, overwrite=True)  # a leftover of an interrupted cache run
        for w in ANALYSIS_WINDOWS:
            analyze(
                str(full), window=w, frame="rotating", grid_shape=ANALYSIS_GRID, radius="2d", device=device, log=log, vti=False
            )
        reduce(str(full), str(out))
        for p in (full, Path(str(full) + ".ckpt")):
            if p.exists():
                p.unlink()
        log(f"{scn.resolved['name']}: {time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU")
    return str(out)


def check_figure(figure: str) -> None:
    """ConfigError unless `figure` is one the notebooks draw (a key of SMALL)."""
    if figure not in SMALL:
        raise ConfigError([f"figure = {figure!r}: allowed: {', '.join(SMALL)}"])


def enough_for(figure: str, table) -> bool:
    """Whether the rows of a run table (tables.drag_table, sweep.table.collect) hold what a
    notebook needs to draw `figure`: a depth series (fig2, fig4), a stiffness series (fig3), or
    an analysed run (column `analysed`: fig5, fig7)."""
    check_figure(figure)
    if table.empty:
        return False
    if figure in ("fig2", "fig4"):
        return bool(depth_series(table))
    if figure == "fig3":
        return not stiffness_series(table)[1].empty
    return bool(table["analysed"].any())


def small_runs(figure: str, log=print) -> list[str]:
    """The files of the small CPU runs of SMALL[figure] (small_run: run on first use into
    cache_dir())."""
    check_figure(figure)
    return [small_run(name, log=log) for name in SMALL[figure]]
