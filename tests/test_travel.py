"""A checkpoint packed to travel (warpdem.io.travel): bitwise the same after unpacking, in
parts no larger than asked, refused when a part is missing or changed, never written over an
existing file."""

import json
import os

import numpy as np
import pytest

from warpdem.errors import ConfigError
from warpdem.io.checkpoint import read_checkpoint, write_checkpoint
from warpdem.io.travel import pack, unpack


@pytest.fixture
def ckpt(tmp_path):
    # the shapes of a run's checkpoint: float64 positions, mostly empty slot arrays (zeros; -1
    # for the mesh keys), an int64 step count and a 0-d value
    rng = np.random.default_rng(1)
    n, m = 20000, 32
    slots = np.zeros((m, n), dtype=np.int32)
    slots[:10] = rng.integers(0, n, (10, n))
    springs = np.zeros((m, n, 3), dtype=np.float32)
    springs[:4] = rng.normal(size=(4, n, 3))
    springs[5, :100] = -0.0  # bit patterns, not values, come back
    keys = np.full((6, n), -1, dtype=np.int32)
    keys[0, :50] = 7
    arrays = {
        "exact/state.particle_x": rng.normal(size=(n, 3)),
        "exact/contacts.nbr_index": slots,
        "exact/contacts.pair_spring": springs,
        "exact/contacts.mesh_contact_key": keys,
        "ts/step": np.arange(100, dtype=np.int64),
        "exact/sim.dt_host": np.array(2.5e-6),
    }
    path = str(tmp_path / "run.h5.ckpt")
    write_checkpoint(path, {"stage": "rotate", "snapshot_index": 3}, arrays)
    return path


def test_unpacked_checkpoint_is_bitwise_the_packed_one(ckpt, tmp_path):
    paths = pack(ckpt, str(tmp_path / "parts"), part_bytes=2**20)
    parts, manifest = paths[:-1], paths[-1]
    assert len(parts) > 1 and all(os.path.getsize(p) <= 2**20 for p in parts)
    assert sum(os.path.getsize(p) for p in parts) < 0.5 * os.path.getsize(ckpt)
    out = str(tmp_path / "back" / "run.h5.ckpt")
    os.makedirs(os.path.dirname(out))
    unpack(manifest, out)
    (m0, a0), (m1, a1) = read_checkpoint(ckpt), read_checkpoint(out)
    assert m0 == m1 and a0.keys() == a1.keys()
    for k in a0:
        assert a0[k].dtype == a1[k].dtype and a0[k].shape == a1[k].shape and a0[k].tobytes() == a1[k].tobytes(), k


def test_missing_or_changed_part_and_existing_files_are_refused(ckpt, tmp_path):
    parts_dir = str(tmp_path / "parts")
    paths = pack(ckpt, parts_dir, part_bytes=2**20)
    with pytest.raises(ConfigError, match="already holds a packing of run.h5.ckpt"):
        pack(ckpt, parts_dir)
    with pytest.raises(ConfigError, match="exists: unpack writes a new checkpoint only"):
        unpack(paths[-1], ckpt)
    out = str(tmp_path / "new.ckpt")
    with open(paths[1], "r+b") as fh:  # one byte changed
        b = fh.read(1)
        fh.seek(0)
        fh.write(bytes([b[0] ^ 1]))
    with pytest.raises(ConfigError, match="do not add up to what was packed"):
        unpack(paths[-1], out)
    os.remove(paths[0])
    with pytest.raises(ConfigError, match="lacks run.h5.ckpt.part-000"):
        unpack(paths[-1], out)
    assert not os.path.exists(out)
    with open(paths[-1]) as fh:
        assert json.load(fh)["checkpoint"] == "run.h5.ckpt"
