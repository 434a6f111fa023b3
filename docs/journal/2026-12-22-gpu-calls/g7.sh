# One call (about 4 minutes) after the two parts of warp: the skip-clear variant (the balanced
# walk clears springs and wall forces only where live masks say they may be non-zero;
# docs/journal/2026-12-22-gpu-calls/skip-clear-ca2a95e.patch) against the head, same card and
# packings: its CUDA tests, then 350k and 50k beads, each tree twice at 350k (head, variant,
# head, variant) so that the call's drift shows; then Nsight Compute on the head's particle kernel.
#   .devwarp/skipclear = git archive of the variant (kernels warpdem bench scenarios tests pyproject.toml README.md)
# Carry .devwarp/skipclear, .devwarp/cpu_reference.npz, .devwarp/warp-env, .devwarp/wheels/run,
# .devwarp/scripts (and part-ab on call 2).
#   source .devwarp/warp-env [part-ab] && DEADLINE=270 bash .devwarp/scripts/g7.sh
# (DEV=cpu BIG=10000 SMALL=5000 OUT=/tmp/g7 runs its plumbing here on the CPU)
set -u
export PYTHONUNBUFFERED=1
L=/tmp/logs7; mkdir -p $L
end=$(( $(date +%s) + ${DEADLINE:-200} ))
left() { echo $(( end - $(date +%s) )); }
cap() { l=$(( $(left) - 10 )); [ $l -lt $1 ] && echo $l || echo $1; }
pack() { tar -czf $OUT/g7.tgz -C $L . ; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $L/gpu.txt
git log -1 --format='commit %H' 2>/dev/null | tee -a $L/gpu.txt
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .devwarp/wheels/run/*.whl 2>&1 | tail -1
T=.devwarp/skipclear
(cd $T && WARPDEM_CPU_REFERENCE=$OLDPWD/.devwarp/cpu_reference.npz WARPDEM_TEST_DEVICE=${DEV:-cuda:0} PYTHONPATH=$PWD:${PYTHONPATH:-} \
  timeout $(cap 60) python3 -m pytest -q -p no:cacheprovider -o addopts="" tests/test_cuda.py tests/test_balanced_walk.py tests/test_step_paths.py > $L/pytest_skipclear.log 2>&1)
echo "skipclear tests: $(tail -1 $L/pytest_skipclear.log)"; pack
bench() {  # bench TAG TREE BEADS
  tag=$1; tree=$2; beads=$3
  [ $(left) -lt 30 ] && { echo "skip $tag $beads: time"; return; }
  B="--device ${DEV:-cuda:0} --beads $beads --skip 1000 --steps 3000 --split-reps 20 --cache /tmp/pk --mesh-stream on"
  (cd $tree && PYTHONPATH=$PWD:${PYTHONPATH:-} timeout $(cap 100) python3 bench/stirring.py $B --json $L/${tag}_$beads.json > $L/${tag}_$beads.log 2>&1)
  echo "$tag $beads: $(grep 'particle-steps/s, ' $L/${tag}_$beads.log | tail -1)"; pack
}
bench head . ${BIG:-350000}
bench skipclear $T ${BIG:-350000}
bench head2 . ${BIG:-350000}
bench skipclear2 $T ${BIG:-350000}
bench head . ${SMALL:-50000}
bench skipclear $T ${SMALL:-50000}
# Nsight Compute on the head's particle kernel (the balanced walk: no profile of it yet), with
# the source counters that say where its stalls sit (the overlap pass, the dealing, the laws)
if [ $(left) -ge 70 ] && [ "${DEV:-cuda:0}" != cpu ]; then
  NCU=$(command -v ncu || ls /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1)
  timeout $(cap 90) "$NCU" --clock-control none --target-processes all --kernel-name regex:particle_forces_balanced \
    --launch-skip 8 --launch-count 2 --section SpeedOfLight --section Occupancy --section LaunchStats \
    --section WarpStateStats --section MemoryWorkloadAnalysis --section SchedulerStats --section SourceCounters \
    python3 bench/stirring.py --device cuda:0 --beads ${BIG:-350000} --steps 200 --skip 100 --split-reps 4 \
    --cache /tmp/pk > $L/ncu_head.txt 2>&1
  echo "ncu: $(grep -c 'particle_forces_balanced' $L/ncu_head.txt) lines"; pack
fi
echo "left $(left) s" | tee -a $L/gpu.txt
pack
