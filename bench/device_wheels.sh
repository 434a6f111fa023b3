#!/usr/bin/env bash
# Download the pure-Python and binary wheels that the GPU machine lacks (it has numpy, h5py,
# pyyaml and pytest but cannot install from the network) into the git-ignored .devwarp/wheels/,
# for its Python (3.12, x86_64 manylinux). Run here, in the project root with its venv active;
# the versions are those of this venv. There (after `source .devwarp/warp-env ...`):
#   python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .devwarp/wheels/run/*.whl
# and, for `warpdem sweep` (bench/gpu_session.sh study), .devwarp/wheels/sweep/*.whl too
# (4 and 16 MB: carry the second only to calls that sweep).
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
ver() { python3 -c "import importlib.metadata as m; print(m.version('$1'))"; }
dl() { pip download -q --no-deps --python-version 3.12 --platform manylinux2014_x86_64 --only-binary=:all: -d "$@" \
  > /tmp/device_wheels.log 2>&1; }
get() {  # get DIR PACKAGE...: this venv's version, else the newest built for 3.12
  dir=$1; shift
  for p in "$@"; do
    dl "$dir" "$p==$(ver "$p")" || { echo "$p: taking the newest for 3.12"; dl "$dir" "$p"; } \
      || { echo "device_wheels.sh: no wheel of $p for Python 3.12 (pip's output: /tmp/device_wheels.log)" >&2; exit 1; }
  done
}
# the run: scenario validation, progress bars, mesh files
get .devwarp/wheels/run pydantic pydantic_core annotated_types typing_inspection typing_extensions tqdm trimesh
# the sweep (Dask) and its tables; pytz for a pandas 2 (what a venv with pandas 3 but no 3.12
# wheel of it falls back to)
get .devwarp/wheels/sweep dask distributed cloudpickle fsspec partd toolz locket msgpack psutil sortedcontainers \
  tblib tornado zict click pandas python-dateutil tzdata pytz
du -sh .devwarp/wheels/run .devwarp/wheels/sweep
