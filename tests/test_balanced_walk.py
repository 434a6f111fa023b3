"""The balanced walk (CUDA's: a warp's touching slots dealt out to its threads) against the
two-pass walk it reorganises: the same laws on the same inputs summed in the same slot order.
On the CPU, where the block's threads run as fibers (wp.config.enable_cpu_blocks) and nothing
contracts multiply-adds, the state is bitwise equal over many steps; on CUDA the two kernels'
float32 sums round differently (FMA contraction), so one step from the same state is compared
at the sums' rounding."""

import numpy as np
import pytest
import warp as wp
from util import beads_on_turntable, paths_agree

import warpdem as wd
from warpdem.kernels import particle_contacts
from warpdem.kernels.particle_contacts import MASK_SLOTS, Walk

KEYS = ("particle_x", "particle_v", "particle_w", "particle_f", "particle_t", "pair_ids", "pair_spring")


@pytest.fixture
def balanced(device, monkeypatch):
    """Builds with the balanced walk up to MASK_SLOTS slots on either device."""
    if device == "cpu":
        monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
        monkeypatch.setattr(particle_contacts, "walk_for", lambda is_cuda, m: Walk.BALANCED if m <= MASK_SLOTS else Walk.TWO_PASS)


def _compare(walked, two_pass, device, steps, k_max):
    paths_agree(walked, two_pass, device, steps, KEYS, ("particle_x", "pair_ids"), k_max)


def test_balanced_walk_is_the_two_pass_walk(device, balanced):
    two_pass = beads_on_turntable(device, max_neighbors=MASK_SLOTS + 1)
    walked = beads_on_turntable(device)
    assert walked.walk is Walk.BALANCED and two_pass.walk is Walk.TWO_PASS
    _compare(walked, two_pass, device, 1500, k_max=12)
    assert two_pass.diagnostics()["contacts_particle"] > 100
    if device == "cpu":
        assert walked.rebuilds == two_pass.rebuilds > 1


def _crowded(device, **cfg):
    # a bead of 6 mm among 1 mm beads pressed onto it: more than 32 touching slots on the big
    # bead, so its mask's upper word is used; no gravity; pressed on by a
    # constant force, with a spin (tangential springs)
    mats = wd.MaterialTable()
    p = mats.add(wd.Material("bead", 1e7, 0.3, 2500.0))
    mats.set_pair(p, p, e=0.5, mu=0.5)
    b = wd.ModelBuilder(mats, gravity=(0, 0, 0))
    b.add_particle((0.0, 0.0, 0.0), 3e-3, p)
    n = 60
    k = np.arange(n) + 0.5
    polar, azim = np.arccos(1 - 2 * k / n), np.pi * (1 + 5**0.5) * k  # a Fibonacci sphere
    u = np.stack([np.sin(polar) * np.cos(azim), np.sin(polar) * np.sin(azim), np.cos(polar)], 1)
    b.add_particles(u * (3.5e-3 - 2e-6), 0.5e-3, p, w=np.cross(u, [0.0, 0.0, 30.0]))
    model = b.finalize(device)
    sim = wd.Simulation(model, dt=0.1 * wd.rayleigh_time(0.5e-3, 2500.0, 1e7, 0.3), config=wd.SimulationConfig(**cfg))
    sim.set_external_forces(np.vstack([np.zeros((1, 3)), -2e-4 * u]))  # [N], pressing them on
    return sim


def test_balanced_walk_with_more_than_32_contacts_on_a_bead(device, balanced):
    box = ((-0.01,) * 3, (0.01,) * 3)
    two_pass = _crowded(device, max_neighbors=MASK_SLOTS + 1, domain=box)
    walked = _crowded(device, max_neighbors=MASK_SLOTS, domain=box)
    assert walked.walk is Walk.BALANCED and two_pass.walk is Walk.TWO_PASS
    _compare(walked, two_pass, device, 300, k_max=61)
    assert int(walked.contacts.nbr_count.numpy().max()) > 32
    assert len(walked.get_state()["pair_ids"]) > 32


def test_balanced_walk_clears_the_upper_word_of_its_masks(device, balanced):
    # The crowded bead's slots from 32 on sit in the upper word of the live mask: pressed on
    # (every contact closed), then pulled off by a force outwards for 150 steps (about 30 um,
    # no rebuild: the skin is 1.2 mm), its contacts open, and the springs of the open slots in
    # both words are zero as the two-pass walk's, bitwise. CPU only (the bitwise comparison).
    if device != "cpu":
        pytest.skip("bitwise only on the CPU")
    box = ((-0.01,) * 3, (0.01,) * 3)
    two_pass = _crowded(device, max_neighbors=MASK_SLOTS + 1, domain=box)
    walked = _crowded(device, max_neighbors=MASK_SLOTS, domain=box)
    for sim in (walked, two_pass):
        sim.run(200)
    big = int(np.argmax(walked.contacts.nbr_count.numpy()))
    upper = np.abs(walked.contacts.pair_spring.numpy()[32:, big]).sum(axis=1) > 0
    assert upper.sum() > 10  # touching slots in the upper word
    rebuilds = walked.rebuilds
    x = walked.positions()
    out = x - x[0]
    out[0] = 0.0
    out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-30)
    for sim in (walked, two_pass):
        sim.set_external_forces(2e-4 * out)  # [N], outwards
        sim.run(150)
    assert walked.rebuilds == rebuilds  # the lists and slots stayed: only the masks clear
    assert len(two_pass.get_state()["pair_ids"]) == 0  # every contact opened
    for a, b in zip(_open_history(walked), _open_history(two_pass)):
        np.testing.assert_array_equal(a, b)


def _open_history(sim):
    """The springs of the slots in use, the wall springs and the wall forces (storage order)."""
    c = sim.contacts
    cnt = c.nbr_count.numpy()
    used = np.arange(c.pair_spring.shape[0])[:, None] < cnt[None, :]
    return c.pair_spring.numpy()[used], c.wall_spring.numpy(), c.wall_contact_force.numpy()


def test_balanced_walk_clears_the_history_that_stopped_touching(device, balanced):
    """The balanced walk clears a spring or a wall force only where its live masks say it may be
    non-zero: over many steps, with rebuilds, contacts opening and closing and beads leaving
    walls, the whole history (every slot in use, every wall) is bitwise the two-pass walk's,
    which clears every open slot and wall each step. CPU only (the bitwise comparison)."""
    if device != "cpu":
        pytest.skip("bitwise only on the CPU; on CUDA test_balanced_walk_is_the_two_pass_walk compares one step")
    two_pass = beads_on_turntable(device, max_neighbors=MASK_SLOTS + 1)
    walked = beads_on_turntable(device)
    assert walked.walk is Walk.BALANCED and two_pass.walk is Walk.TWO_PASS
    opened = 0
    before = None
    for _ in range(15):
        for sim in (walked, two_pass):
            sim.run(100)
        for a, b in zip(_open_history(walked), _open_history(two_pass)):
            np.testing.assert_array_equal(a, b)
        live = {tuple(p) for p in walked.get_state()["pair_ids"]}
        if before is not None:
            opened += len(before - live)
        before = live
    assert opened > 10  # pairs did open, so their springs were cleared
    assert walked.rebuilds == two_pass.rebuilds > 1
    assert np.abs(_open_history(walked)[2]).max() > 0  # beads on the walls
