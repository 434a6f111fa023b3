#!/usr/bin/env bash
# One GPU-machine call: CPU/GPU parity and graph tests plus part of the engine suite on cuda:0,
# then the timing table. Run after `source .devwarp/warp-env ...` (../shared/device/README.md).
# Logs go to $OUT.
set -u
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee "$OUT/gpu.txt"
WARPDEM_TEST_DEVICE=cuda:0 timeout ${PYTEST_SECONDS:-170} python3 -m pytest -q -p no:cacheprovider \
  tests/test_cuda.py tests/test_contact_law.py tests/test_precision.py tests/test_incline.py tests/test_packing.py \
  tests/test_impacts.py tests/test_mesh_contacts.py 2>&1 | tee "$OUT/pytest_cuda.log" | tail -25
timeout ${BENCH_SECONDS:-120} python3 bench/gpu_check.py --device cuda:0 --sizes 65536,350000 --steps 1000 \
  --naive .devwarp/naive_step.py 2>&1 | tee "$OUT/bench.log" | tail -12
