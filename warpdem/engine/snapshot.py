"""Saved states of a simulation: the portable, device-independent form (`get_state` /
`load_state`: persistent-id order, contact history keyed by ids) and the bit-exact form of one
device (`exact_state` / `restore_exact_state`: every device array in its storage order)."""

from __future__ import annotations

import numpy as np
import warp as wp

from warpdem.engine.config import STOP_TEXT
from warpdem.errors import ConfigError, SimulationError
from warpdem.kernels.types import Flag

PARTICLE_FIELDS = ("particle_x", "particle_v", "particle_w", "particle_f", "particle_t", "particle_f_ext")

# Contacts arrays derived from the lists or rewritten within every step: not part of an exact state
_DERIVED = ("pair_side", "pair_mirror", "pair_recv", "pair_out", "pair_live", "wall_live")

# exact-state keys of the layout in which the Model held the storage-order particle arrays and
# the runtime parameters, and the Simulation the rebuild bookkeeping: their keys now
_RENAMED = {
    "model.particle_radius": "state.particle_radius",
    "model.particle_inv_mass": "state.particle_inv_mass",
    "model.particle_inv_inertia": "state.particle_inv_inertia",
    "model.particle_material": "state.particle_material",
    "model.particle_id": "state.particle_id",
    "model.mesh_omega": "control.mesh_omega",
    "model.mesh_velocity": "control.mesh_velocity",
    "model.gravity": "control.gravity",
    "sim.dt": "control.dt",
    "sim.flags": "state.flags",
    "sim.vertex_world": "state.vertex_world",
    "sim.rebuild_count": "contacts.rebuild_count",
    "sim.sort_reverse": "contacts.sort_reverse",
    "sim.x_at_build": "contacts.x_at_build",
    "sim.vertex_at_build": "contacts.vertex_at_build",
}

# arrays that do not carry into the next step: an exact state without them restores the rest
# (contacts.wall_contact_force then reads zero, the mesh force and torque keep their values,
# until the next step writes them)
_OPTIONAL = ("contacts.wall_contact_force", "state.mesh_force", "state.mesh_torque")

# arrays of later versions: an exact state written before them restores them as zero (no
# particle parked)
_ZERO_IF_ABSENT = ("state.particle_parked",)


def get_state(sim) -> dict:
    """The complete dynamic state as numpy arrays in persistent-id order, contact history
    included (pair springs keyed by both partners' ids, wall springs by wall index, mesh
    springs by feature key), and the walls' forces on the beads at the last evaluation (by
    wall index, like particle_f: `wall_forces` sums them)."""
    order = sim._order()
    st, c, ctl, m = sim.state, sim.contacts, sim.control, sim.model
    pid = st.particle_id.numpy()
    out = {"time": sim.time, "step": sim.step_count, "dt": ctl.dt_host}
    out.update({k: getattr(st, k).numpy()[order] for k in PARTICLE_FIELDS})
    out.update(
        {
            "mesh_angle": st.mesh_angle.numpy(),
            "mesh_offset": st.mesh_offset.numpy(),
            "mesh_omega": ctl.mesh_omega.numpy(),
            "mesh_velocity": ctl.mesh_velocity.numpy(),
        }
    )
    cnt, idx, spr = c.nbr_count.numpy(), c.nbr_index.numpy(), c.pair_spring.numpy()
    slot = np.arange(idx.shape[0])[:, None]
    # each pair once, from its lower-id particle (with the lower-id walk the other side's copy is stale)
    live = (slot < cnt[None, :]) & np.any(spr != 0, axis=2) & (pid[np.where(slot < cnt[None, :], idx, 0)] > pid[None, :])
    s_i, i_i = np.nonzero(live)
    out["pair_ids"] = np.stack([pid[i_i], pid[idx[s_i, i_i]]], axis=1).astype(np.int64)
    out["pair_spring"] = spr[s_i, i_i]
    ws = c.wall_spring.numpy()[: m.wall_count]
    w_w, w_i = np.nonzero(np.any(ws != 0, axis=2))
    out["wall_ids"] = np.stack([pid[w_i], w_w], axis=1).astype(np.int64)
    out["wall_spring"] = ws[w_w, w_i]
    wf = c.wall_contact_force.numpy()[: m.wall_count]
    f_w, f_i = np.nonzero(np.any(wf != 0, axis=2))
    out["wall_contact_ids"] = np.stack([pid[f_i], f_w], axis=1).astype(np.int64)
    out["wall_contact_force"] = wf[f_w, f_i]
    mk, ms = c.mesh_contact_key.numpy(), c.mesh_contact_spring.numpy()
    m_s, m_i = np.nonzero(mk >= 0)
    out["mesh_ids"] = np.stack([pid[m_i], mk[m_s, m_i]], axis=1).astype(np.int64)
    out["mesh_spring"] = ms[m_s, m_i]
    return out


def load_state(sim, d: dict):
    """Restore a state from `get_state` (same model: same particles, walls and meshes; a state
    of fewer particles or meshes is extended with the model's initial values for the rest)."""
    m, st, c, ctl = sim.model, sim.state, sim.contacts, sim.control
    n = m.particle_count
    n_state = len(d["particle_x"])
    if n_state > n:
        raise ConfigError([f"state has {n_state} particles, the model only {n}"])
    if n_state < n or len(d["mesh_angle"]) != m.mesh_count:
        d = _extend_state(d, m)
    # back to persistent-id storage order, so the rows below are indexed by id
    sim.search.to_id_order()
    for name in PARTICLE_FIELDS:
        a = getattr(st, name)
        a.assign(np.asarray(d[name], dtype=_numpy_dtype(a)))  # a state of other dtypes is cast
    st.mesh_angle.assign(np.asarray(d["mesh_angle"], dtype=np.float64))
    st.mesh_offset.assign(np.asarray(d["mesh_offset"], dtype=np.float64).reshape(-1, 3))
    ctl.mesh_omega.assign(np.asarray(d["mesh_omega"], dtype=np.float64))
    ctl.mesh_velocity.assign(np.asarray(d["mesh_velocity"], dtype=np.float64).reshape(-1, 3))
    st.time.assign(np.array([d["time"]], dtype=np.float64))
    st.step.assign(np.array([d["step"]], dtype=np.int64))
    sim.set_dt(float(d["dt"]))
    M, K = sim.config.max_neighbors, sim.config.max_mesh_contacts
    pairs = np.asarray(d["pair_ids"], dtype=np.int64).reshape(-1, 2)
    cnt, partner, spring = _rows_by_id(
        pairs[:, 0], pairs[:, 1], d["pair_spring"], M, n, 0, STOP_TEXT[Flag.NEIGHBOR_OVERFLOW].format(max_neighbors=M)
    )
    c.stash_count.assign(cnt)
    c.stash_partner.assign(partner)
    c.stash_spring.assign(spring)
    ws = np.zeros(c.wall_spring.shape + (3,), dtype=np.float32)
    wids = np.asarray(d["wall_ids"], dtype=np.int64).reshape(-1, 2)
    ws[wids[:, 1], wids[:, 0]] = np.asarray(d["wall_spring"]).reshape(-1, 3)
    c.wall_spring.assign(ws)
    mids = np.asarray(d["mesh_ids"], dtype=np.int64).reshape(-1, 2)
    _, mk, ms = _rows_by_id(
        mids[:, 0], mids[:, 1], d["mesh_spring"], K, n, -1, STOP_TEXT[Flag.MESH_CONTACT_OVERFLOW].format(max_mesh_contacts=K)
    )
    c.mesh_contact_key.assign(mk)
    c.mesh_contact_spring.assign(ms)
    st.flags.zero_()
    sim._advance_mesh_pose()
    sim.search.rebuild(from_stash=True)
    # written after the rebuild, in the storage order it chose (the array is not permuted); a
    # state without it reads zero until the next step
    wf = np.zeros(c.wall_contact_force.shape + (3,), dtype=np.float32)
    fids = np.asarray(d.get("wall_contact_ids", np.zeros((0, 2))), dtype=np.int64).reshape(-1, 2)
    wf[fids[:, 1], fids[:, 0]] = np.asarray(d.get("wall_contact_force", np.zeros((0, 3)))).reshape(-1, 3)
    c.wall_contact_force.assign(np.ascontiguousarray(wf[:, st.particle_id.numpy()]))
    sim.check()


def _exact_arrays(sim) -> dict:
    """Every device array whose value carries into the next step, or that a host view reads, by name."""
    st, c, ctl = sim.state, sim.contacts, sim.control
    arrays = {f"state.{k}": v for k, v in vars(st).items() if isinstance(v, wp.array)}
    arrays.update(
        {
            f"contacts.{k}": v
            for k, v in vars(c).items()
            if isinstance(v, wp.array) and not k.startswith(("stash", "scratch")) and k not in _DERIVED
        }
    )
    arrays.update({f"control.{k}": getattr(ctl, k) for k in ("dt", "gravity", "mesh_omega", "mesh_velocity")})
    return arrays


def exact_state(sim) -> dict:
    """A bit-exact copy of the simulation in its storage order (numpy arrays by name): restoring
    it with `restore_exact_state` on the same device continues bitwise as if never stopped."""
    out = {k: a.numpy().copy() for k, a in _exact_arrays(sim).items()}
    out["sim.dt_host"] = np.array(sim.control.dt_host)
    return out


def _numpy_dtype(a: wp.array) -> np.dtype:
    """The numpy dtype of one scalar of a device array's elements."""
    return np.dtype(wp.dtype_to_numpy(getattr(a.dtype, "_wp_scalar_type_", a.dtype)))


def restore_exact_state(sim, d: dict):
    """Restore `exact_state` (also one written with the older key names of `_RENAMED`, or with
    other storage dtypes, float32 velocities or radii: cast to the simulation's)."""
    d = {_RENAMED.get(k, k): v for k, v in d.items()}
    arrays = _exact_arrays(sim)
    missing = sorted(set(arrays) - set(d) - set(_OPTIONAL) - set(_ZERO_IF_ABSENT))
    if missing:
        raise ConfigError([f"exact state lacks {missing[:5]}: it was written by another model or version"])
    for k, a in arrays.items():
        if k not in d:
            if k == "contacts.wall_contact_force" or k in _ZERO_IF_ABSENT:
                a.zero_()
            continue
        if tuple(d[k].shape[: a.ndim]) != tuple(a.shape):
            raise ConfigError([f"exact state: {k} has shape {d[k].shape}, the simulation {a.shape} (another model?)"])
        a.assign(np.asarray(d[k], dtype=_numpy_dtype(a)))
    sim.control.dt_host = float(d["sim.dt_host"])
    sim.search.refresh_derived()
    sim.check()


def _rows_by_id(ids, keys, springs, capacity, n, empty, overflow_message):
    """History entries (particle id, key, spring) as per-particle rows: counts (n,), keys
    (capacity, n) filled with `empty`, springs (capacity, n, 3); raises if a row overflows."""
    ids = np.asarray(ids, dtype=np.int64)
    springs = np.asarray(springs, dtype=np.float32).reshape(-1, 3)
    order = np.argsort(ids, kind="stable")
    ids, keys, springs = ids[order], np.asarray(keys)[order], springs[order]
    counts = np.bincount(ids, minlength=n).astype(np.int32)
    if counts.max(initial=0) > capacity:
        raise SimulationError([overflow_message])
    slot = np.arange(len(ids)) - (np.cumsum(counts) - counts)[ids]
    out_keys = np.full((capacity, n), empty, dtype=np.int32)
    out_springs = np.zeros((capacity, n, 3), dtype=np.float32)
    out_keys[slot, ids] = keys
    out_springs[slot, ids] = springs
    return counts, out_keys, out_springs


def _extend_state(d: dict, m) -> dict:
    """A state of the first particles (and meshes) of `m`, padded with the model's initial
    values for the particles and meshes added since (ids are appended, never renumbered)."""
    d = dict(d)
    n_state, n = len(d["particle_x"]), m.particle_count
    init = {"particle_x": m.initial_x, "particle_v": m.initial_v, "particle_w": m.initial_w}
    for name in PARTICLE_FIELDS:
        full = np.zeros((n, 3), dtype=np.asarray(d[name]).dtype)
        if name in init:
            full[:] = init[name]
        full[:n_state] = d[name]
        d[name] = full
    k = len(d["mesh_angle"])
    if k != m.mesh_count:
        if k > m.mesh_count:
            raise ConfigError([f"state has {k} meshes, the model only {m.mesh_count}"])
        d["mesh_angle"] = np.concatenate([d["mesh_angle"], np.zeros(m.mesh_count - k)])
        d["mesh_offset"] = np.concatenate([np.asarray(d["mesh_offset"]).reshape(-1, 3), np.zeros((m.mesh_count - k, 3))])
        d["mesh_omega"] = np.concatenate([d["mesh_omega"], m.initial_mesh_omega[k:]])
        d["mesh_velocity"] = np.concatenate([np.asarray(d["mesh_velocity"]).reshape(-1, 3), m.initial_mesh_velocity[k:]])
    return d


def subset_state(d: dict, keep) -> dict:
    """The state restricted to particles `keep` (ids, ascending), renumbered 0..len(keep)-1,
    with the contact history of the removed particles dropped."""
    keep = np.asarray(keep, dtype=np.int64)
    new_id = -np.ones(len(d["particle_x"]), dtype=np.int64)
    new_id[keep] = np.arange(len(keep))
    out = dict(d)
    for name in PARTICLE_FIELDS:
        out[name] = np.asarray(d[name])[keep]
    pairs = np.asarray(d["pair_ids"]).reshape(-1, 2)
    ok = (new_id[pairs[:, 0]] >= 0) & (new_id[pairs[:, 1]] >= 0)
    out["pair_ids"], out["pair_spring"] = new_id[pairs[ok]], np.asarray(d["pair_spring"])[ok]
    for key, value in (("wall", "wall_spring"), ("mesh", "mesh_spring"), ("wall_contact", "wall_contact_force")):
        if f"{key}_ids" not in d:  # wall_contact_*: absent from states of older versions
            continue
        ids = np.asarray(d[f"{key}_ids"]).reshape(-1, 2)
        ok = new_id[ids[:, 0]] >= 0
        out[f"{key}_ids"] = np.column_stack([new_id[ids[ok, 0]], ids[ok, 1]])
        out[value] = np.asarray(d[value])[ok]
    return out
