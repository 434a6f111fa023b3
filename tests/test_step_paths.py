"""The engine's equivalent step paths give the same state: the fused half kicks of a block of
steps against blocks of one step, and the device's pair walk (lower-id on the CPU, balanced on
CUDA) against the two-pass walk, on beads resting on a turning mesh (every force kernel
contributes)."""

import numpy as np
from util import beads_on_turntable, one_material, paths_agree

import warpdem as wd
from warpdem.kernels import mesh_contacts
from warpdem.kernels.particle_contacts import Walk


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


def test_fixed_beads_after_a_state_restored_in_another_storage_order(device):
    # Free beads resting on a floor of fixed beads (inv_mass 0: the integrator leaves them
    # where they are). With alternate_sort every rebuild reverses the storage order, so after
    # three forced rebuilds the exact state is in the reverse of a new simulation's order;
    # restored there, the run goes on bitwise as the original (every array that a walk
    # gathers by storage index follows the restored order, the fixed beads' too).
    R = 1e-3
    mats, p, _ = one_material(10e6, 0.3, 2500.0, 0.5, 0.5)
    b = wd.ModelBuilder(mats)
    for ix in range(4):
        for iy in range(4):
            b.add_particle((2 * R * ix, 2 * R * iy, R), R, p, fixed=True)
            b.add_particle((2 * R * ix + 0.4 * R, 2 * R * iy + 0.3 * R, 2.935 * R), R, p)  # 1.4e-3 R overlap
    model = b.finalize(device)
    cfg = wd.SimulationConfig(alternate_sort=True, force_rebuild_every=7)
    dt = 0.1 * wd.rayleigh_time(R, 2500.0, 10e6, 0.3)
    first = wd.Simulation(model, dt=dt, config=cfg)
    first.run(25)
    assert first.rebuilds == 4  # the construction's and three forced ones: the reverse order
    saved = first.exact_state()
    second = wd.Simulation(model, dt=dt, config=cfg)
    second.restore_exact_state(saved)
    first.run(30)
    second.run(30)
    assert first.diagnostics()["contacts_particle"] >= 16
    np.testing.assert_array_equal(second.positions(), first.positions())
    np.testing.assert_array_equal(second.forces(), first.forces())


def test_device_walk_agrees_with_the_two_pass_walk(device):
    # Up to 64 neighbour slots the CPU evaluates each pair once, by its lower-id particle, and
    # CUDA deals a warp's touching slots out to its threads; above, both take the two-pass walk.
    # The same contacts and the same contact law on the same inputs: on the CPU the springs are
    # bitwise equal; the per-particle sums run in another order (and CUDA contracts the sums'
    # multiply-adds into FMAs differently in the two kernels): a sum of k float32 terms is exact
    # to k * eps_32 * sum|terms| (k <= 12 here, eps_32 = 6e-8), so forces and torques agree to
    # 1e-6 of the largest, and CUDA's springs to 1e-6 of theirs.
    lower = beads_on_turntable(device)
    both = beads_on_turntable(device, max_neighbors=65)
    assert lower.walk is (Walk.LOWER_ID if device == "cpu" else Walk.BALANCED) and both.walk is Walk.TWO_PASS
    lower.run(1500)
    assert lower.diagnostics()["contacts_particle"] > 100
    start = lower.get_state()
    for sim in (lower, both):
        sim.load_state(start)
        sim.run(1)
    a, b = lower.get_state(), both.get_state()
    np.testing.assert_array_equal(a["particle_x"], b["particle_x"])  # the drift uses the step's start forces
    np.testing.assert_array_equal(a["pair_ids"], b["pair_ids"])
    if device == "cpu":
        np.testing.assert_array_equal(a["pair_spring"], b["pair_spring"])
    else:
        np.testing.assert_allclose(a["pair_spring"], b["pair_spring"], rtol=0, atol=1e-6 * np.abs(b["pair_spring"]).max())
    for k in ("particle_f", "particle_t"):
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-6 * np.abs(b[k]).max())


def test_flagged_mesh_candidates_equal_the_tested_ones(device, monkeypatch):
    # CUDA tests a particle's candidate triangles in eight lanes first (mesh_touching) and
    # mesh_forces_flagged takes the flagged ones; the CPU's mesh_forces tests them itself. The
    # same tests and the same law: on the CPU the state is bitwise equal over many steps; on
    # CUDA the two kernels may contract multiply-adds differently, so one step from the same
    # state is compared, the float32 mesh sums of k <= 4 terms to 4 * eps_32 of the largest.
    own = beads_on_turntable(device)
    monkeypatch.setattr(mesh_contacts, "candidates_flagged", lambda is_cuda: not is_cuda)
    other = beads_on_turntable(device)
    launches = {"cpu": (1, 2)}.get(device, (2, 1))  # (test and) forces launches of own, other
    assert (len(own._forces.mesh), len(other._forces.mesh)) == launches
    keys = ("particle_x", "particle_v", "particle_w", "particle_f", "particle_t", "mesh_ids", "mesh_spring")
    paths_agree(own, other, device, 1500, keys, ("particle_x", "mesh_ids"), k_max=4)
    assert own.diagnostics()["contacts_mesh"] > 20


def test_mesh_candidates_above_the_touching_flags_are_refused():
    # mesh_touching keeps one 32-bit word of flags per lane: 32 x MESH_LANES candidates
    problems = wd.SimulationConfig(max_mesh_candidates=32 * mesh_contacts.MESH_LANES + 1).problems(1e-3)
    assert any("max_mesh_candidates = 257: allowed range is [1, 256]" in p for p in problems), problems
    assert not wd.SimulationConfig(max_mesh_candidates=256).problems(1e-3)


def _bead_on_a_fan(device, n_around=252):
    # a bead resting on the face of triangle 249 of a flat fan of 252 (1.43 deg a sector), near
    # enough to the centre that all 252 are candidates: triangle 249 is candidate 249, flagged in
    # the sign bit (bit 31) of lane 1; its neighbours, which the bead touches on their edges,
    # in bit 31 of lanes 0 and 2 and bit 30 of lane 7. The deepest contact, 249's face, wins
    # the merge, so a lost flag changes the force.
    mats = wd.MaterialTable()
    bead = mats.add(wd.Material("bead", 1e7, 0.3, 2500.0))
    wall = mats.add(wd.Material("wall", 1e8, 0.3, 2500.0))
    for m2 in (bead, wall):
        mats.set_pair(bead, m2, e=0.6, mu=0.5)
    fan = wd.disc(0.01, n_around)
    c = fan.vertices[fan.triangles[249]].mean(axis=0)
    r = 1e-3
    b = wd.ModelBuilder(mats)
    b.add_particle(tuple(1.2e-3 * c / np.linalg.norm(c) + np.array([0.0, 0.0, r - 1e-7])), r, bead, w=(0.0, 0.0, 5.0))
    b.add_mesh(fan, wall)
    model = b.finalize(device)
    cfg = wd.SimulationConfig(skin=1e-3, max_mesh_candidates=256, check_every=100)
    return wd.Simulation(model, 0.1 * wd.rayleigh_time(r, 2500.0, 1e7, 0.3), config=cfg)


def test_flagged_mesh_candidates_in_the_last_bits(device, monkeypatch):
    own = _bead_on_a_fan(device)
    monkeypatch.setattr(mesh_contacts, "candidates_flagged", lambda is_cuda: not is_cuda)
    other = _bead_on_a_fan(device)
    for sim in (own, other):
        sim.run(300)
    assert int(own.contacts.near_ntris.numpy()[0]) == 252
    assert own.diagnostics()["contacts_mesh"] == 1
    a, b = own.get_state(), other.get_state()
    for k in ("particle_x", "particle_v", "particle_w", "particle_f", "particle_t", "mesh_spring"):
        if device == "cpu":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        else:  # 300 steps of one bead on a plane: no chaos; the float32 sums' rounding
            np.testing.assert_allclose(a[k], b[k], rtol=1e-5, atol=1e-12, err_msg=k)
