"""Bad input fails early with a message naming the key, the value and the allowed range;
capacity overflows and instabilities stop the run naming the setting to change."""

import math

import numpy as np
import pytest
from util import one_material

import warpdem as wd
from warpdem import ConfigError, SimulationError


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        (dict(E=5e4, nu=0.3, density=2500.0), "E = 50000.0: allowed range is [100000, 1e+13] Pa"),
        (dict(E=1e9, nu=0.5, density=2500.0), "nu = 0.5: allowed range is [0, 0.5) -"),
        (dict(E=1e9, nu=-0.1, density=2500.0), "nu = -0.1"),
        (dict(E=1e9, nu=0.3, density=-1.0), "density = -1.0: allowed range"),
        (dict(E="soft", nu=0.3, density=2500.0), "E = 'soft': must be a number"),
    ],
)
def test_material_ranges(kwargs, needle):
    with pytest.raises(ConfigError) as err:
        wd.MaterialTable().add(wd.Material("bead", **kwargs))
    assert needle in str(err.value)
    assert "material 'bead'" in str(err.value)


@pytest.mark.parametrize(
    "e,mu,needle",
    [(0.0, 0.5, "e = 0.0: allowed range is (0, 1]"), (1.2, 0.5, "e = 1.2"), (0.5, -1, "mu = -1: allowed range is [0, 10]")],
)
def test_pair_ranges(e, mu, needle):
    mats = wd.MaterialTable()
    a = mats.add(wd.Material("a", 1e9, 0.3, 2500.0))
    with pytest.raises(ConfigError) as err:
        mats.set_pair(a, a, e=e, mu=mu)
    assert needle in str(err.value) and "pair (a, a)" in str(err.value)


def test_missing_pair_and_several_problems_at_once():
    mats = wd.MaterialTable()
    a = mats.add(wd.Material("a", 1e9, 0.3, 2500.0))
    w = mats.add(wd.Material("wall", math.inf, 0.3))
    b = wd.ModelBuilder(mats)
    b.add_particle((0, 0, 0), 1e-3, a)
    b.add_plane((0, 0, 0), (0, 0, 1), w)
    with pytest.raises(ConfigError) as err:
        b.finalize("cpu")
    assert len(err.value.problems) == 2  # (a, a) and (a, wall)
    mats.set_pair(a, a, e=0.5, mu=0.5)
    mats.set_pair(a, w, e=0.5, mu=0.5)
    model = b.finalize("cpu")
    with pytest.raises(ConfigError) as err:
        wd.Simulation(model, dt=-1.0, config=wd.SimulationConfig(skin=-1.0, max_neighbors=0))
    msg = str(err.value)
    assert "dt = -1.0" in msg and "skin = -1.0" in msg and "max_neighbors = 0" in msg
    assert len(err.value.problems) == 3


def _cluster(n_side, config, device, E=1e7):
    mats, p, _ = one_material(E, 0.3, 2500.0, 0.5, 0.5)
    b = wd.ModelBuilder(mats, gravity=(0, 0, 0))
    g = np.stack(np.meshgrid(*[np.arange(n_side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    b.add_particles(g * 2.1e-3, 1e-3, p)
    return b.finalize(device), config


def test_neighbor_overflow_names_the_setting(device):
    # simple-cubic lattice, spacing 1.05 d, skin 0.3 d: 6 neighbours in range; capacity 4
    model, cfg = _cluster(4, wd.SimulationConfig(max_neighbors=4, skin=0.6e-3), device)
    with pytest.raises(SimulationError) as err:
        wd.Simulation(model, dt=1e-6, config=cfg)
    assert "max_neighbors = 4" in str(err.value) and "raise SimulationConfig.max_neighbors" in str(err.value)


def test_unstable_time_step_stops_the_run(device):
    # dt = 50 Rayleigh times: beads fly through each other; the run stops with a message.
    mats, p, w = one_material(1e9, 0.3, 2500.0, 0.5, 0.5)
    b = wd.ModelBuilder(mats)
    b.add_particles([[0, 0, 1e-3], [0, 0, 3.01e-3]], 1e-3, p)
    b.add_plane((0, 0, 0), (0, 0, 1), w)
    dt = 50 * wd.rayleigh_time(1e-3, 2500.0, 1e9, 0.3)
    sim = wd.Simulation(b.finalize(device), dt=dt, config=wd.SimulationConfig(check_every=10))
    with pytest.raises(SimulationError) as err:
        sim.run(1000)
    assert "max_overlap_fraction" in str(err.value) or "NaN" in str(err.value)
    assert err.value.step is not None and err.value.step <= 1000


def test_lost_bead_stops_the_run(device):
    mats, p, _ = one_material(1e7, 0.3, 2500.0, 0.5, 0.5)
    b = wd.ModelBuilder(mats)
    b.add_particle((0, 0, 0.01), 1e-3, p)
    cfg = wd.SimulationConfig(domain=((-0.02, -0.02, 0.0), (0.02, 0.02, 0.05)), check_every=50)
    sim = wd.Simulation(b.finalize(device), dt=1e-5, config=cfg)
    with pytest.raises(SimulationError) as err:
        sim.run(10000)  # free fall out of the bottom after ~0.045 s
    assert "left the domain" in str(err.value)
    assert 4000 < err.value.step < 5000  # t = sqrt(2 * 0.01 / g) = 0.0452 s, checked every 50 steps
