"""CPU and CUDA run the same kernels: same forces on a settled packing, graph = eager.
Skipped where no CUDA device is present (CI); run on the GPU machine."""

import numpy as np
import pytest
import warp as wp

import warpdem as wd

from util import box_column

wp.init()
pytestmark = pytest.mark.skipif(not wp.is_cuda_available(), reason="needs a CUDA device")


@pytest.fixture(scope="module")
def settled_state():
    sim, _, _ = box_column("cpu", config=wd.SimulationConfig(damping=20.0, check_every=500))
    sim.run(int(0.4 / sim._dt_host))
    return sim.get_state()


def _load(device, state, **cfg):
    sim, _, _ = box_column(device, config=wd.SimulationConfig(damping=20.0, check_every=100, **cfg))
    sim.load_state(state)
    return sim


def test_same_forces_on_cpu_and_cuda(settled_state):
    # Same state and contact history on both devices, 200 steps each: the contact forces agree
    # to 1e-5 relative (float32 arithmetic; the GPU fuses multiply-adds, the CPU may not).
    cpu = _load("cpu", settled_state)
    gpu = _load("cuda:0", settled_state)
    np.testing.assert_array_equal(gpu.positions(), cpu.positions())
    cpu.run(200)
    gpu.run(200)
    fc, fg = cpu.forces(), gpu.forces()
    assert np.linalg.norm(fg - fc) / np.linalg.norm(fc) < 1e-5
    np.testing.assert_allclose(gpu.wall_forces(), cpu.wall_forces(), rtol=1e-5, atol=1e-9)


def test_graph_capture_equals_eager(settled_state):
    # The captured graph (with its conditional rebuild node) replays exactly the eager steps:
    # no atomics feed back into the state, so the results are bitwise equal.
    eager = _load("cuda:0", settled_state, use_graph=False, force_rebuild_every=7, alternate_sort=True)
    graph = _load("cuda:0", settled_state, use_graph=True, force_rebuild_every=7, alternate_sort=True)
    eager.run(500)
    graph.run(500)
    assert graph.rebuilds == eager.rebuilds > 70
    np.testing.assert_array_equal(graph.positions(), eager.positions())
    np.testing.assert_array_equal(graph.forces(), eager.forces())


def test_dt_change_reaches_the_captured_graph(settled_state):
    # dt lives in a device array: after set_dt the replayed graph uses the new value.
    sim = _load("cuda:0", settled_state)
    sim.run(100)
    t0 = sim.time
    sim.set_dt(0.5 * sim._dt_host)
    sim.run(100)
    assert sim.time - t0 == pytest.approx(100 * sim._dt_host, rel=1e-12)


def test_coarse_graining_same_on_cpu_and_cuda(settled_state):
    # the coarse-graining kernels in float64 give the same fields on both devices (1e-12 relative)
    from warpdem.coarse import Grid, coarse_grain

    sim = _load("cpu", settled_state)
    rec = sim.record_step()
    x = sim.positions()
    r = sim.model.particle_radius_host
    grid = Grid((-5e-3, -5e-3, 0.0), (5e-3, 5e-3, 0.02), (6, 6, 12))
    a = coarse_grain(x, r, rec, grid, 4e-3, device="cpu")
    b = coarse_grain(x, r, rec, grid, 4e-3, device="cuda:0")
    for k in ("stress", "volume_fraction", "pressure"):
        np.testing.assert_allclose(b[k], a[k], rtol=1e-12, atol=1e-12 * np.abs(a[k]).max())
