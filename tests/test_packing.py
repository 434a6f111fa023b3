"""Many-bead checks: a settled column carries its weight; history survives rebuilds, re-sorts
and a save/load round trip; Newton's third law holds exactly in the pair sums."""

import numpy as np
import pytest
from util import box_column

import warpdem as wd
from warpdem.engine import STANDARD_GRAVITY as G
from warpdem.engine import snapshot


@pytest.fixture(scope="module")
def settled(device):
    # 300 beads (5 x 5 x 12) of d = 2 mm, E = 10 MPa, poured into a 5.25 d square box and left
    # to settle for 0.6 s (about 20 fall times of the column), with a weak global damping
    # (20 /s: its force at rest is ~1e-6 of the weight) so that the bed comes to rest.
    sim, builder, half = box_column(device, config=wd.SimulationConfig(damping=20.0, check_every=500))
    sim.run(int(0.6 / sim.control.dt_host))
    return sim


def test_floor_and_walls_carry_the_weight(settled):
    # Static column: the floor plus the walls carry exactly the total weight (docs/physics.md 6).
    # Tolerance 0.5 % (issue); at rest the residual is the beads' mean acceleration over g.
    sim = settled
    weight = sim.model.particle_mass_host.sum() * G
    ke = sim.kinetic_energy()
    assert ke < 1e-4 * weight * 2e-3  # at rest: kinetic energy << weight x d
    fz = sim.wall_forces()[:, 2].sum()  # forces *on* the walls: the beads push down
    assert -fz == pytest.approx(weight, rel=5e-3)
    # the side walls carry part of it by friction (Janssen), the floor the rest
    assert 0.0 < -sim.wall_forces()[1:, 2].sum() < 0.6 * weight


def test_pair_forces_obey_newton_three(settled):
    # Each pair's force is computed in one canonical orientation (by both partners on CUDA, by
    # the lower-id one, which hands it to the other, on the CPU), so the sum of all contact
    # forces equals minus the force on the walls to float32 rounding (1e-6 W).
    sim = settled
    weight = sim.model.particle_mass_host.sum() * G
    total = sim.forces().sum(axis=0)
    np.testing.assert_allclose(total, -sim.wall_forces().sum(axis=0), atol=1e-5 * weight)


def test_wall_sums_match_the_contact_list(settled, device):
    # The walls' forces and torques are summed on demand from the per-bead wall forces of the
    # last evaluation. Reference: the recorded step's contact list, where a wall contact
    # carries the force on the bead from wall id_j and the branch from the contact point to
    # the bead's centre, so the wall gets -force at x - branch (torque about the origin). Both
    # sum the same float32 forces in float64, in other orders: 1e-6 W and 1e-6 W x 1 cm bound
    # them (float32 rounding of the sum). A load_state keeps the last evaluation's values, and
    # reading twice gives the same (the sums are redone, not accumulated).
    sim, _, _ = box_column(device, config=wd.SimulationConfig(damping=20.0, check_every=500))
    weight = sim.model.particle_mass_host.sum() * G
    sim.load_state(settled.get_state())
    np.testing.assert_allclose(sim.wall_forces(), settled.wall_forces(), rtol=0, atol=1e-6 * weight)
    rec = sim.record_step()
    x = sim.positions()
    walls = sim.model.wall_count
    f_ref, t_ref = np.zeros((walls, 3)), np.zeros((walls, 3))
    on_wall = rec["kind"] == 1
    assert on_wall.sum() > 50  # the column presses on the floor and the four side walls
    for i, w, f, b in zip(rec["id_i"][on_wall], rec["id_j"][on_wall], rec["force"][on_wall], rec["branch"][on_wall]):
        f_ref[w] -= f
        t_ref[w] += np.cross(x[i] - b, -f)
    wf, wt = sim.wall_forces(), sim.wall_torques()
    np.testing.assert_allclose(wf, f_ref, rtol=0, atol=1e-6 * weight)
    np.testing.assert_allclose(wt, t_ref, rtol=0, atol=1e-6 * weight * 1e-2)
    # A second call sums the same forces again, not on top of the first; on CUDA the atomic
    # adds come in another order, so the repeat agrees to float64 rounding of the sum (~1e-14).
    np.testing.assert_allclose(sim.wall_forces(), wf, rtol=1e-12, atol=1e-12 * weight)
    np.testing.assert_allclose(sim.wall_torques(), wt, rtol=1e-12, atol=1e-14 * weight)


@pytest.mark.parametrize("max_neighbors", [32, 65], ids=["device_walk", "two_pass"])
def test_history_survives_rebuilds_resorting_and_reload(settled, device, max_neighbors):
    # The settled state is saved and loaded into (a) a plain simulation and (b) one that
    # rebuilds its lists every 3 steps and reverses both the storage order and every
    # particle's neighbour-slot order at each rebuild. Static friction holds the column only
    # if every spring follows its pair: with springs dropped at rebuilds the beads creep by
    # ~0.2 d and net forces change by ~1 m g within 3000 steps (measured). With history kept,
    # only the float32 summation order differs: measured 1.6e-7 N (1.6e-3 m g), not growing.
    # Bounds: 1e-2 m g on every bead's net contact force and 1e-8 m on positions. (b) runs
    # both walks: on the CPU, up to 64 neighbour slots use the lower-id walk, whose springs
    # are carried only by the pair's lower-id side.
    state = settled.get_state()
    cfg = dict(damping=20.0, check_every=500)
    a, _, _ = box_column(device, config=wd.SimulationConfig(**cfg))
    b, _, _ = box_column(
        device, config=wd.SimulationConfig(force_rebuild_every=3, alternate_sort=True, max_neighbors=max_neighbors, **cfg)
    )
    a.load_state(state)
    b.load_state(state)
    for sim in (a, b):  # the round trip is exact
        np.testing.assert_array_equal(sim.positions(), settled.positions())
        np.testing.assert_array_equal(sim.forces(), settled.forces())
    steps = 3000
    a.run(steps)
    b.run(steps)
    assert b.rebuilds > steps // 3
    mg = settled.model.particle_mass_host[0] * G
    assert np.max(np.abs(a.forces() - b.forces())) < 1e-2 * mg
    assert np.max(np.abs(a.positions() - b.positions())) < 1e-8


def test_exact_state_without_the_wall_force_array_continues_bitwise(settled, device):
    # An exact state without contacts.wall_contact_force (older checkpoints) restores: it does
    # not feed the next step, so the run continues bitwise as from the full one, and the
    # walls' sums read zero until the first step.
    full = settled.exact_state()
    old = {k: v for k, v in full.items() if k != "contacts.wall_contact_force"}
    settled.restore_exact_state(old)
    assert not settled.wall_forces().any()
    settled.run(50)
    x_old, f_old, w_old = settled.positions(), settled.forces(), settled.wall_forces()
    settled.restore_exact_state(full)
    settled.run(50)
    np.testing.assert_array_equal(settled.positions(), x_old)
    np.testing.assert_array_equal(settled.forces(), f_old)
    np.testing.assert_array_equal(settled.wall_forces(), w_old)
    settled.restore_exact_state(full)


def test_exact_state_with_the_older_key_names_restores_bitwise(settled):
    # Exact states written when the Model held the storage-order particle arrays and the
    # runtime parameters (model.*) and the Simulation the rebuild bookkeeping (sim.*) restore:
    # their keys are mapped to the State, Control and Contacts arrays.
    full = settled.exact_state()
    back = {new: old for old, new in snapshot._RENAMED.items()}
    older = {back.get(k, k): v for k, v in full.items() if k not in ("state.mesh_force", "state.mesh_torque")}
    assert "model.particle_radius" in older and "sim.x_at_build" in older
    settled.restore_exact_state(full)
    settled.run(50)
    x_ref, f_ref = settled.positions(), settled.forces()
    settled.restore_exact_state(older)
    settled.run(50)
    np.testing.assert_array_equal(settled.positions(), x_ref)
    np.testing.assert_array_equal(settled.forces(), f_ref)
    settled.restore_exact_state(full)


def test_states_with_float32_velocities_and_radii_restore(settled):
    # States written with float32 velocities, spins (get_state and exact_state) and radii
    # (exact_state) restore: cast to the storage types (kernels/types.py vec_v, radius_t), the
    # run continues as from the same values in float64.
    portable, full = settled.get_state(), settled.exact_state()
    assert full["state.particle_v"].dtype == full["state.particle_radius"].dtype == np.float64
    narrow = {
        k: v.astype(np.float32) for k, v in full.items() if k in ("state.particle_v", "state.particle_w", "state.particle_radius")
    }
    widened = {k: v.astype(np.float64) for k, v in narrow.items()}
    settled.restore_exact_state(dict(full, **widened))
    settled.run(20)
    x_ref, v_ref = settled.positions(), settled.velocities()
    settled.restore_exact_state(dict(full, **narrow))
    settled.run(20)
    np.testing.assert_array_equal(settled.positions(), x_ref)
    np.testing.assert_array_equal(settled.velocities(), v_ref)
    old = dict(
        portable, particle_v=portable["particle_v"].astype(np.float32), particle_w=portable["particle_w"].astype(np.float32)
    )
    settled.load_state(old)
    np.testing.assert_array_equal(settled.velocities(), old["particle_v"].astype(np.float64))
    np.testing.assert_array_equal(settled.angular_velocities(), old["particle_w"].astype(np.float64))
    settled.restore_exact_state(full)
