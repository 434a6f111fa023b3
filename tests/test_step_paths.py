"""The engine's equivalent step paths give the same state: the fused half kicks of a block of
steps against blocks of one step, and the CPU's lower-id pair walk against the two-pass walk of
CUDA, on beads resting on a turning mesh (every force kernel contributes)."""

import numpy as np
from util import beads_on_turntable


def test_fused_half_kicks_equal_single_steps(device):
    # Inside a block of steps the second half kick of a step and the first of the next run as
    # one kernel (integrate_end_begin), which also adds the mesh kernel's forces from their
    # near slots: the state is bitwise that of blocks of one step (begin, forces, end), with
    # beads resting on a turning mesh so that every force kernel contributes.
    fused = beads_on_turntable(device, check_every=100)
    single = beads_on_turntable(device, check_every=1)
    fused.run(1500)
    single.run(1500)
    assert single.diagnostics()["contacts_mesh"] > 20
    assert fused.rebuilds == single.rebuilds > 1
    np.testing.assert_array_equal(fused.positions(), single.positions())
    np.testing.assert_array_equal(fused.velocities(), single.velocities())
    np.testing.assert_array_equal(fused.forces(), single.forces())
    # the torque on the disc is a float64 atomic sum: its order may differ on CUDA
    np.testing.assert_allclose(fused.mesh_force_torque(0)[1], single.mesh_force_torque(0)[1], rtol=1e-12, atol=0)


def test_cpu_walks_agree(device):
    # The CPU evaluates each pair once, by its lower-id particle, when a particle has at most
    # 64 neighbour slots, and with the two-pass walk of CUDA (both partners) above. The same
    # contacts and the same contact law on the same inputs: the springs are bitwise equal; the
    # per-particle sums run in another order: a sum of k float32 terms is exact to
    # k * eps_32 * sum|terms| (k <= 12 here, eps_32 = 6e-8), so forces and torques agree to
    # 1e-6 of the largest.
    lower = beads_on_turntable(device)
    both = beads_on_turntable(device, max_neighbors=65)
    assert lower.lower_side == (device == "cpu") and not both.lower_side
    lower.run(1500)
    assert lower.diagnostics()["contacts_particle"] > 100
    start = lower.get_state()
    for sim in (lower, both):
        sim.load_state(start)
        sim.run(1)
    a, b = lower.get_state(), both.get_state()
    np.testing.assert_array_equal(a["particle_x"], b["particle_x"])  # the drift uses the step's start forces
    np.testing.assert_array_equal(a["pair_ids"], b["pair_ids"])
    np.testing.assert_array_equal(a["pair_spring"], b["pair_spring"])
    for k in ("particle_f", "particle_t"):
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-6 * np.abs(b[k]).max())
