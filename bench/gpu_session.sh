#!/usr/bin/env bash
# One GPU-machine call, most important first: CPU/CUDA parity and graph tests, the timing
# table against the naive step, then the rest of the engine suite on cuda:0.
# Run after `source .devwarp/warp-env ...` (../shared/device/README.md). Logs go to $OUT.
set -u
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee "$OUT/gpu.txt"
WARPDEM_TEST_DEVICE=cuda:0 timeout ${PARITY_SECONDS:-150} python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py 2>&1 \
  | tee "$OUT/pytest_cuda_parity.log" | tail -15
timeout ${BENCH_SECONDS:-90} python3 bench/gpu_check.py --device cuda:0 --sizes 65536,350000 --steps 1000 \
  --naive .devwarp/naive_step.py 2>&1 | tee "$OUT/bench.log" | tail -10
# The README's main job on the GPU: its drag per half turn is compared with the CPU run's.
timeout ${RUN_SECONDS:-150} python3 -m warpdem run scenarios/small/stir_deep.yaml -o "$OUT/stir_deep_gpu.h5" \
  --device cuda:0 2>&1 | tee "$OUT/stir_deep_gpu.log" | tail -8
WARPDEM_TEST_DEVICE=cuda:0 timeout ${SUITE_SECONDS:-150} python3 -m pytest -q -p no:cacheprovider \
  tests/test_contact_law.py tests/test_precision.py tests/test_incline.py tests/test_packing.py tests/test_impacts.py \
  tests/test_mesh_contacts.py 2>&1 | tee "$OUT/pytest_cuda_suite.log" | tail -15
