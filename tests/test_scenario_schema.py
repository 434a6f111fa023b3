"""Scenario files: every problem is reported before any simulation, one line each, naming the
key, the value and what is allowed; defaults and derived values are resolved and stored."""

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from warpdem import ConfigError
from warpdem.engine.materials import rayleigh_time
from warpdem.stirring.config import Scenario
from warpdem.stirring.keys_doc import schema_markdown
from warpdem.stirring.runner import Runner
from warpdem.sweep.spec import load_sweep

BASE = {
    "beads": {"d": 2e-3, "E": 5e6},
    "container": {"diameter": 0.04, "height": 0.04},
    "stirrer": {"length": 0.016, "diameter": 0.0027, "depth": 0.02},
}


def _with(path, value):
    d = copy.deepcopy(BASE)
    node = d
    keys = path.split(".")
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return d


_DELETE = object()


def test_minimal_scenario_resolves_defaults():
    s = Scenario(copy.deepcopy(BASE), name="t")
    r = s.resolved
    assert r["beads"]["nu"] == 0.45 and r["beads"]["e"] == 0.6 and r["stirrer"]["facets"] == 32 and r["stirrer"]["rate"] == 0.5
    assert r["walls"]["E"] == 5e6 and r["cylinder"]["mu"] == 0.5  # walls and cylinder default to the beads
    # dt = 0.15 T_R, T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766), G = E / (2 (1 + nu))
    assert r["derived"]["dt"] == pytest.approx(0.15 * rayleigh_time(1e-3, 2500.0, 5e6, 0.45), rel=1e-12)
    # bead count from the packing fraction: 0.6 (pi R^2 H - pi (D/2)^2 L) / (pi d^3 / 6)
    expect = 0.6 * (math.pi * 0.02**2 * 0.04 - math.pi * 0.00135**2 * 0.016) / (math.pi * 8e-9 / 6)
    assert r["derived"]["bead_count"] == round(expect)
    assert "stirrer.depth" in schema_markdown()
    assert s.config.stirrer.facets == 32 and s.derived.bead_count == r["derived"]["bead_count"]  # typed access


def test_docs_key_table_is_the_schema():
    # docs/scenarios.md carries the table generated from the model: regenerate it with
    # python -c "from warpdem.stirring.keys_doc import schema_markdown; print(schema_markdown())"
    docs = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text()
    assert schema_markdown() in docs


def test_numbers_read_by_a_yaml_1_1_loader(tmp_path):
    # PyYAML (YAML 1.1) reads 5e6 and 2.0e-3 as strings: they are numbers in a scenario, and a
    # true where a number belongs is refused
    s = Scenario(_with("beads.E", "5e6"))
    assert s.config.beads.E == 5e6
    with pytest.raises(ConfigError) as err:
        Scenario(_with("beads.mu", True))
    assert "beads.mu = True: must be a number" in err.value.problems[0]


def test_stored_scenario_round_trips_and_drops_removed_engine_keys():
    s = Scenario(copy.deepcopy(BASE), name="t")
    assert Scenario.from_text(s.to_text()).to_text() == s.to_text()
    old = json.loads(s.to_text())
    old["engine"].update(pair_once=None, pair_slots=None)  # written by a version with switchable pair walks
    assert Scenario.from_text(json.dumps(old)).to_text() == s.to_text()


@pytest.mark.parametrize(
    "path,value,needle",
    [
        ("beads.d", -1e-3, "beads.d = -0.001: allowed range is (0, 1] m"),
        ("beads.E", 5e4, "beads.E = 50000.0: allowed range is [100000, 1e+13] Pa"),
        ("beads.e", 0.0, "beads.e = 0.0: allowed range is (0, 1]"),
        ("beads.e", 1.5, "beads.e = 1.5: allowed range is (0, 1]"),
        ("beads.nu", 0.5, "beads.nu = 0.5: allowed range is [0, 0.5)"),
        ("beads.nu", -0.2, "beads.nu = -0.2: allowed range is [0, 0.5)"),
        ("container.diameter", -0.04, "container.diameter = -0.04: allowed range is (0, 100] m"),
        ("beads.E", "stiff", "beads.E = 'stiff': must be a number [Pa]"),
        ("stirrer.facets", 32.5, "stirrer.facets = 32.5: must be an integer"),
        ("engine.max_mesh_candidates", 300, "engine.max_mesh_candidates = 300: allowed range is [1, 256]"),
        ("output.vtk", "yes", "output.vtk = 'yes': must be true or false"),
        ("beads.colour", "red", "beads.colour: unknown key"),
        ("stirer", {"length": 1}, "stirer: unknown key"),
        ("stirrer.depth", _DELETE, "stirrer.depth: required [m]"),
        ("beads.d", _DELETE, "beads.d: required [m]"),
        ("time_step.dt", 1e-3, "time_step.dt = 0.001: above the stability limit 0.3 T_R"),
        ("stirrer.depth", 0.039, "stirrer.depth = 0.039: the cylinder bottom must be at least 2 d above the floor"),
        ("stirrer.length", 0.05, "stirrer.length = 0.05: the turning cylinder"),
    ],
)
def test_each_bad_input_names_key_value_and_range(path, value, needle):
    with pytest.raises(ConfigError) as err:
        Scenario(_with(path, value))
    assert any(needle in p for p in err.value.problems), err.value.problems


def test_all_problems_at_once():
    d = _with("beads.e", 2.0)
    d["beads"]["nu"] = 0.7
    d["walls"] = {"E": 10.0, "bogus": 1}
    with pytest.raises(ConfigError) as err:
        Scenario(d)
    msg = "\n".join(err.value.problems)
    for needle in ("beads.e = 2.0", "beads.nu = 0.7", "walls.E = 10.0", "walls.bogus: unknown key"):
        assert needle in msg
    assert len(err.value.problems) == 4


def test_yaml_file_and_cli_exit_code(tmp_path):
    good = tmp_path / "s.yaml"
    good.write_text(
        "beads: {d: 2e-3, E: 5.0e6}\ncontainer: {diameter: 0.04, height: 0.04}\n"
        "stirrer: {length: 0.016, diameter: 0.0027, depth: 0.02}\n"
    )
    s = Scenario.from_yaml(str(good))
    assert s.resolved["beads"]["E"] == 5e6 and s.resolved["name"] == "s"  # 5.0e6 is a number, not a string
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "beads: {d: -2e-3, E: 5.0e6, e: 0}\ncontainer: {diameter: 0.04, height: 0.04}\n"
        "stirrer: {length: 0.016, diameter: 0.0027}\n"
    )
    p = subprocess.run(
        [sys.executable, "-m", "warpdem", "run", str(bad), "-o", str(tmp_path / "x.h5"), "--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2
    assert "beads.d = -0.002" in p.stderr and "beads.e = 0" in p.stderr and "stirrer.depth: required" in p.stderr
    assert not (tmp_path / "x.h5").exists()  # nothing simulated, nothing written


def test_pour_friction_is_set_during_pouring_and_restored(tmp_path):
    # fill.mu_during_pour changes the bead-bead friction of the device tables during stages
    # 1-3 only; the settled bed and the rotation use beads.mu
    d = copy.deepcopy(BASE)
    d["fill"] = {"mu_during_pour": 0.0}
    d["container"]["height"] = 0.03
    d["stirrer"]["depth"] = 0.015
    r = Runner(Scenario(d), str(tmp_path / "x.h5"), device="cpu")
    r.meta["stage"] = "pour_below"
    x = r.lattice(200, 0.0015)
    sim = r.make_sim(x, False, r.app.domain(float(x[:, 2].max())))
    app = r.app
    n = len(app.mats.materials)
    assert sim.control.pairs.mu.numpy()[app.bead * n + app.bead] == 0.0
    assert sim.control.pairs.mu.numpy()[app.bead * n + app.wall] == pytest.approx(0.5)
    sim.set_pair(app.bead, app.bead, mu=r.cfg.beads.mu)
    assert sim.control.pairs.mu.numpy()[app.bead * n + app.bead] == pytest.approx(0.5)
    with pytest.raises(ConfigError):
        sim.set_pair(app.bead, app.bead, mu=-1.0)


# scenario files; *.sweep.yaml are sweep files (a base scenario and its points: docs/sweep.md)
SHIPPED = sorted(
    p for p in (Path(__file__).resolve().parents[1] / "scenarios").glob("*/*.yaml") if not p.name.endswith(".sweep.yaml")
)


SWEEPS = sorted((Path(__file__).resolve().parents[1] / "scenarios").glob("*/*.sweep.yaml"))


@pytest.mark.parametrize("path", SWEEPS, ids=[p.name for p in SWEEPS])
def test_shipped_sweeps_validate(path):
    # every point of every sweep file in scenarios/ is a valid scenario (load_sweep validates
    # them all and raises with every problem at once), named uniquely
    points = load_sweep(str(path)).points
    assert points and len({p.name for p in points}) == len(points)


@pytest.mark.parametrize("path", SHIPPED, ids=[f"{p.parent.name}/{p.stem}" for p in SHIPPED])
def test_shipped_scenarios_validate(path):
    # every scenario in scenarios/ passes validation, and its name is its file's stem: outputs
    # and the reduced results in results/ go by that name (the study's sweep files name their points)
    scn = Scenario.from_yaml(str(path))
    assert scn.resolved["name"] == path.stem
    assert scn.resolved["derived"]["bead_count"] > 0


def test_removed_engine_keys_are_named_as_removed():
    data = {
        "beads": {"d": 1e-3, "E": 5e6},
        "container": {"diameter": 0.04, "height": 0.04},
        "stirrer": {"length": 0.016, "diameter": 0.0027, "depth": 0.02},
        "engine": {"pair_once": True},
    }
    with pytest.raises(ConfigError) as err:
        Scenario(data)
    assert err.value.problems == [
        "engine.pair_once: no longer a key (the particle-force walk is chosen by the device); delete it"
    ]
