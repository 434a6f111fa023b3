"""CPU and CUDA run the same kernels: same forces on a settled packing, graph = eager.
Skipped where no CUDA device is present (CI); run on the GPU machine. Where warp has no CPU
backend (the GPU machine's packed warp), the CPU side comes from WARPDEM_CPU_REFERENCE, a file
written by `python tests/cpu_reference.py` (tests/cpu_reference.py)."""

import os

import cpu_reference as cref
import numpy as np
import pytest
import warp as wp
from util import beads_on_turntable

from warpdem.analysis.coarse import Grid, coarse_grain

wp.init()
pytestmark = pytest.mark.skipif(not wp.is_cuda_available(), reason="needs a CUDA device")


@pytest.fixture(scope="module")
def ref():
    path = os.environ.get("WARPDEM_CPU_REFERENCE")
    if path:
        return cref.load_file(path)
    if not wp.is_cpu_available():
        pytest.skip("warp has no CPU backend here and WARPDEM_CPU_REFERENCE is not set")
    return cref.compute()


@pytest.fixture(scope="module")
def settled_state(ref):
    return cref.section(ref, "state")


def test_same_forces_on_cpu_and_cuda(ref, settled_state):
    # Same state and contact history on both devices, 200 steps each: the contact forces agree
    # to 1e-5 relative (float32 arithmetic; the GPU fuses multiply-adds, the CPU may not, and
    # the CPU's lower-id walk sums each particle's contacts in another order).
    gpu = cref.load("cuda:0", settled_state)
    np.testing.assert_array_equal(gpu.positions(), settled_state["particle_x"])
    gpu.run(cref.FORCE_STEPS)
    fc, fg = ref["forces"], gpu.forces()
    assert np.linalg.norm(fg - fc) / np.linalg.norm(fc) < 1e-5
    np.testing.assert_allclose(gpu.wall_forces(), ref["wall_forces"], rtol=1e-5, atol=1e-9)
    # a 1e-5 relative force difference displaces a bead by ~1e-5 g t^2 / 2 ~ 1e-10 m over the
    # 200 steps (t ~ 2e-3 s): positions agree to 1e-9 m = 5e-7 d
    np.testing.assert_allclose(gpu.positions(), ref["positions_after"], rtol=0, atol=1e-9)


def test_graph_capture_equals_eager(settled_state):
    # The captured graph (with its conditional rebuild node) replays exactly the eager steps:
    # no atomics feed back into the state, so the results are bitwise equal.
    eager = cref.load("cuda:0", settled_state, use_graph=False, force_rebuild_every=7, alternate_sort=True)
    graph = cref.load("cuda:0", settled_state, use_graph=True, force_rebuild_every=7, alternate_sort=True)
    eager.run(500)
    graph.run(500)
    assert graph.rebuilds == eager.rebuilds > 70
    np.testing.assert_array_equal(graph.positions(), eager.positions())
    np.testing.assert_array_equal(graph.forces(), eager.forces())


def test_dt_change_reaches_the_captured_graph(settled_state):
    # dt lives in a device array: after set_dt the replayed graph uses the new value.
    sim = cref.load("cuda:0", settled_state)
    sim.run(100)
    t0 = sim.time
    sim.set_dt(0.5 * sim.control.dt_host)
    sim.run(100)
    assert sim.time - t0 == pytest.approx(100 * sim.control.dt_host, rel=1e-12)


def test_coarse_graining_same_on_cpu_and_cuda(ref):
    # the coarse-graining kernels in float64 give the same fields on both devices (1e-12 relative)
    rec = cref.section(ref, "rec")
    b = coarse_grain(ref["x_rec"], ref["radius"], rec, Grid(*cref.GRID), cref.COARSE_WIDTH, device="cuda:0")
    for k in ("stress", "volume_fraction", "pressure"):
        a = ref[f"field/{k}"]
        np.testing.assert_allclose(b[k], a, rtol=1e-12, atol=1e-12 * np.abs(a).max())


def test_mesh_stream_equals_serial_forces():
    # The mesh kernel on a second stream (forked and joined inside the captured graph) writes
    # only its own near-slot buffers, which integrate_end adds: the same state bitwise as the
    # force kernels one after the other, eagerly (no float atomics feed back into the state).
    serial = beads_on_turntable("cuda:0", mesh_stream=False, use_graph=False)
    forked = beads_on_turntable("cuda:0", mesh_stream=True, use_graph=True)
    assert forked._mesh_stream is not None and serial._mesh_stream is None
    serial.run(1500)
    forked.run(1500)
    assert serial.diagnostics()["contacts_mesh"] > 20  # the beads rest on the turning disc
    assert forked.rebuilds == serial.rebuilds > 1
    np.testing.assert_array_equal(forked.positions(), serial.positions())
    np.testing.assert_array_equal(forked.forces(), serial.forces())
