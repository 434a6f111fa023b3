# One call (about 4 minutes) after the two parts of warp: the head, which adopted the balanced
# walk and the mesh lanes on CUDA, checked and timed against 1bb201d (the tree both variants
# were measured beside), same card and packings.
#   .devwarp/old = git archive 1bb201d (kernels warpdem bench scenarios pyproject.toml)
# 1. the head's CUDA tests: parity with the CPU reference, the balanced walk and the mesh lanes
#    against the two-pass walk and the tested candidates (one step, to the float32 sums' rounding);
# 2. 350k beads: the head, 1bb201d; 50k: the same; 1M: the head and the naive step.
# Carry .devwarp/old, .devwarp/cpu_reference.npz, .devwarp/naive_step.py, .devwarp/warp-env,
# .devwarp/wheels/run, .devwarp/scripts (and part-ab on call 2).
#   source .devwarp/warp-env [part-ab] && DEADLINE=240 bash .devwarp/scripts/g6.sh
# (DEV=cpu BIG=10000 SMALL=5000 HUGE=10000 OUT=/tmp/g6 runs its plumbing here on the CPU)
set -u
export PYTHONUNBUFFERED=1
L=/tmp/logs6; mkdir -p $L
end=$(( $(date +%s) + ${DEADLINE:-240} ))
left() { echo $(( end - $(date +%s) )); }
cap() { l=$(( $(left) - 10 )); [ $l -lt $1 ] && echo $l || echo $1; }
pack() { tar -czf $OUT/g6.tgz -C $L . ; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $L/gpu.txt
git log -1 --format='commit %H' 2>/dev/null | tee -a $L/gpu.txt
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .devwarp/wheels/run/*.whl 2>&1 | tail -1
WARPDEM_CPU_REFERENCE=.devwarp/cpu_reference.npz WARPDEM_TEST_DEVICE=${DEV:-cuda:0} timeout $(cap 120) python3 -m pytest -q -p no:cacheprovider \
  -o addopts="" tests/test_cuda.py tests/test_balanced_walk.py tests/test_step_paths.py > $L/pytest_head.log 2>&1
echo "head tests: $(tail -1 $L/pytest_head.log)"; pack
bench() {  # bench TAG TREE BEADS [stirring.py arguments...]
  tag=$1; tree=$2; beads=$3; shift 3
  [ $(left) -lt 40 ] && { echo "skip $tag $beads: time"; return; }
  B="--device ${DEV:-cuda:0} --beads $beads --skip 1000 --steps 3000 --split-reps 20 --cache /tmp/pk --mesh-stream on"
  (cd $tree && PYTHONPATH=$PWD:${PYTHONPATH:-} timeout $(cap 120) python3 bench/stirring.py $B "$@" \
    --json $L/${tag}_$beads.json > $L/${tag}_$beads.log 2>&1)
  echo "$tag $beads: $(grep 'particle-steps/s, ' $L/${tag}_$beads.log | tail -1)"; pack
}
bench head . ${BIG:-350000}
bench old .devwarp/old ${BIG:-350000}
bench head . ${SMALL:-50000}
bench old .devwarp/old ${SMALL:-50000}
bench head . ${HUGE:-1000000} --naive $PWD/.devwarp/naive_step.py
echo "left $(left) s" | tee -a $L/gpu.txt
pack
