#!/usr/bin/env bash
# One GPU-machine call, most important first: CPU/CUDA parity and graph tests, the stirring
# benchmark against the naive step (issue 5), the README's stirring job on cuda:0, then the
# rest of the engine suite on cuda:0. Each part has its own time limit (seconds, env vars).
# Run after `source .devwarp/warp-env ...` (../shared/device/README.md). Logs go to $OUT.
set -u
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee "$OUT/gpu.txt"
git log -1 --format='commit %H %cd' 2>/dev/null | tee -a "$OUT/gpu.txt"
WARPDEM_TEST_DEVICE=cuda:0 timeout ${PARITY_SECONDS:-120} python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py 2>&1 \
  | tee "$OUT/pytest_cuda_parity.log" | tail -15
timeout ${BENCH_SECONDS:-300} python3 bench/stirring.py --device cuda:0 --beads ${BENCH_BEADS:-50000,350000,1000000} \
  --steps ${BENCH_STEPS:-10000} --cache /tmp/warpdem-packings --json "$OUT/stirring.json" \
  --naive .devwarp/naive_step.py 2>&1 | tee "$OUT/stirring.log" | tail -25
# The README's main job on the GPU: its drag per half turn is compared with the CPU run's.
timeout ${RUN_SECONDS:-70} python3 -m warpdem run scenarios/small/stir_deep.yaml -o "$OUT/stir_deep_gpu.h5" \
  --device cuda:0 2>&1 | tee "$OUT/stir_deep_gpu.log" | tail -4
WARPDEM_TEST_DEVICE=cuda:0 timeout ${SUITE_SECONDS:-40} python3 -m pytest -q -p no:cacheprovider \
  tests/test_contact_law.py tests/test_precision.py tests/test_incline.py tests/test_packing.py tests/test_impacts.py \
  tests/test_stiffen.py tests/test_mesh_contacts.py 2>&1 | tee "$OUT/pytest_cuda_suite.log" | tail -15
