# One call (about 8 minutes) after the two parts of warp: two variants against their base
# (.devwarp/varbase = 4b85996, the kernels of both bases) and the head, same card and packings,
# each bitwise its base on the CPU (the head too: it calls walls.add_wall_forces in the balanced
# walk and geometry.closest_point_on in the mesh kernels, 114 -> 108 registers in mesh_forces):
#   .devwarp/skipclear = skip-clear (docs/journal/2026-12-22-gpu-calls/skip-clear-ca2a95e.patch):
#     the balanced walk clears springs and wall forces only where live masks say they may be non-zero;
#   .devwarp/orient = storage-orient (storage-orient-4b85996.patch beside it): a pair's law in the
#     orientation of the lower storage index, not the lower persistent id (no gather of the
#     partner's id in the law pass; the springs turned at the rebuild's stash and remap).
# The CUDA tests of the head and both variants, then 350k beads twice each (base, head, skipclear,
# orient, twice: the call's drift shows), 50k once each; then Nsight Compute on the head's particle kernel.
# Trees: git archive BRANCH kernels warpdem bench scenarios tests pyproject.toml README.md.
# Carry .devwarp/varbase, .devwarp/skipclear, .devwarp/orient, .devwarp/cpu_reference.npz, .devwarp/warp-env,
# .devwarp/wheels/run, .devwarp/scripts (and part-ab on call 2).
#   source .devwarp/warp-env [part-ab] && DEADLINE=480 bash .devwarp/scripts/g7.sh
# (DEV=cpu BIG=10000 SMALL=10000 OUT=/tmp/g7 runs its plumbing here on the CPU)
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
parity() {  # parity TAG TREE
  (cd $2 && WARPDEM_CPU_REFERENCE=$OLDPWD/.devwarp/cpu_reference.npz WARPDEM_TEST_DEVICE=${DEV:-cuda:0} PYTHONPATH=$PWD:${PYTHONPATH:-} \
    timeout $(cap 60) python3 -m pytest -q -p no:cacheprovider -o addopts="" tests/test_cuda.py tests/test_balanced_walk.py tests/test_step_paths.py > $L/pytest_$1.log 2>&1)
  echo "$1 tests: $(tail -1 $L/pytest_$1.log)"; pack
}
parity head .
parity skipclear .devwarp/skipclear
parity orient .devwarp/orient
bench() {  # bench TAG TREE BEADS
  tag=$1; tree=$2; beads=$3
  [ $(left) -lt 30 ] && { echo "skip $tag $beads: time"; return; }
  B="--device ${DEV:-cuda:0} --beads $beads --skip 1000 --steps 3000 --split-reps 20 --cache /tmp/pk --mesh-stream on"
  (cd $tree && PYTHONPATH=$PWD:${PYTHONPATH:-} timeout $(cap 100) python3 bench/stirring.py $B --json $L/${tag}_$beads.json > $L/${tag}_$beads.log 2>&1)
  echo "$tag $beads: $(grep 'particle-steps/s, ' $L/${tag}_$beads.log | tail -1)"; pack
}
for round in "" 2; do
  bench base$round .devwarp/varbase ${BIG:-350000}
  bench head$round . ${BIG:-350000}
  bench skipclear$round .devwarp/skipclear ${BIG:-350000}
  bench orient$round .devwarp/orient ${BIG:-350000}
done
bench base .devwarp/varbase ${SMALL:-50000}
bench head . ${SMALL:-50000}
bench skipclear .devwarp/skipclear ${SMALL:-50000}
bench orient .devwarp/orient ${SMALL:-50000}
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
