# One call (about 8 minutes) after the two parts of warp: four variants against the head, same
# card and packings, each bitwise the head on the CPU:
#   .devwarp/xr = packed-xr (docs/journal/2026-12-25-gpu-calls/packed-xr-c5113d5.patch): the contact
#     walks gather each partner's position and radius from one aligned 32-byte record
#     (State.particle_xr, written by the drift and the rebuild) instead of a 24-byte position and an
#     8-byte radius from two arrays;
#   .devwarp/info = packed-info, on packed-xr (packed-info-on-packed-xr.patch): the pair law also
#     reads the partner's persistent id, material and inverse mass from one 16-byte record
#     (State.particle_info) instead of three arrays;
#   .devwarp/blower = balanced-lower (balanced-lower-c5113d5.patch): each pair evaluated once, by its
#     lower-id side, the block's lower-id contacts dealt out to its threads, the force left in the
#     partner's slot for add_mirrored_pair_forces (the CPU's lower-id walk, dealt as the balanced
#     walk deals; bitwise the CPU's walk on the CPU's fibers);
#   .devwarp/lowerxr = lower-xr: balanced-lower with packed-xr (packed-xr-on-balanced-lower.patch).
# The CUDA tests of the head (skip-clear as adopted) and the four, then 350k beads twice each (head, blower, xr, info, lowerxr, twice:
# the call's drift shows), 1M once each (head, blower, lowerxr, xr, info: what the deadline leaves). Packings
# cached in /tmp/pk (a warm machine keeps them for the study calls).
# Trees: git archive BRANCH kernels warpdem bench scenarios tests pyproject.toml README.md.
# Carry .devwarp/blower, .devwarp/xr, .devwarp/info, .devwarp/lowerxr, .devwarp/cpu_reference.npz,
# .devwarp/warp-env, .devwarp/wheels/run, .devwarp/scripts (and part-ab on call 2).
#   source .devwarp/warp-env [part-ab] && DEADLINE=500 bash .devwarp/scripts/g9.sh
# (DEV=cpu BIG=10000 HUGE=10000 OUT=/tmp/g9 runs its plumbing here on the CPU)
set -u
export PYTHONUNBUFFERED=1
L=/tmp/logs9; mkdir -p $L
end=$(( $(date +%s) + ${DEADLINE:-200} ))
left() { echo $(( end - $(date +%s) )); }
cap() { l=$(( $(left) - 10 )); [ $l -lt $1 ] && echo $l || echo $1; }
pack() { tar -czf $OUT/g9.tgz -C $L . ; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $L/gpu.txt
git log -1 --format='commit %H' 2>/dev/null | tee -a $L/gpu.txt
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .devwarp/wheels/run/*.whl 2>&1 | tail -1
parity() {  # parity TAG TREE
  (cd $2 && WARPDEM_CPU_REFERENCE=$OLDPWD/.devwarp/cpu_reference.npz WARPDEM_TEST_DEVICE=${DEV:-cuda:0} PYTHONPATH=$PWD:${PYTHONPATH:-} \
    timeout $(cap 60) python3 -m pytest -q -p no:cacheprovider -o addopts="" tests/test_cuda.py tests/test_balanced_walk.py tests/test_step_paths.py > $L/pytest_$1.log 2>&1)
  echo "$1 tests: $(tail -1 $L/pytest_$1.log)"; pack
}
parity head .
parity blower .devwarp/blower
parity xr .devwarp/xr
parity info .devwarp/info
parity lowerxr .devwarp/lowerxr
bench() {  # bench TAG TREE BEADS
  tag=$1; tree=$2; beads=$3
  [ $(left) -lt 30 ] && { echo "skip $tag $beads: time"; return; }
  B="--device ${DEV:-cuda:0} --beads $beads --skip 1000 --steps 3000 --split-reps 20 --cache /tmp/pk --mesh-stream on"
  (cd $tree && PYTHONPATH=$PWD:${PYTHONPATH:-} timeout $(cap 120) python3 bench/stirring.py $B --json $L/${tag}_$beads.json > $L/${tag}_$beads.log 2>&1)
  echo "$tag $beads: $(grep 'particle-steps/s, ' $L/${tag}_$beads.log | tail -1)"; pack
}
for round in "" 2; do
  bench head$round . ${BIG:-350000}
  bench blower$round .devwarp/blower ${BIG:-350000}
  bench xr$round .devwarp/xr ${BIG:-350000}
  bench info$round .devwarp/info ${BIG:-350000}
  bench lowerxr$round .devwarp/lowerxr ${BIG:-350000}
done
bench head . ${HUGE:-1000000}
bench blower .devwarp/blower ${HUGE:-1000000}
bench lowerxr .devwarp/lowerxr ${HUGE:-1000000}
bench xr .devwarp/xr ${HUGE:-1000000}
bench info .devwarp/info ${HUGE:-1000000}
echo "left $(left) s" | tee -a $L/gpu.txt
pack
