# One call (about 9 minutes) that decides two variants against the head, same card and packings:
#   .devwarp/balanced  = balanced-law-77ea1c5.patch on 77ea1c5 (the law pass shared by the block;
#                        WD_BALANCE_BLOCK beads a block: 64, 128, 32)
#   .devwarp/meshlanes = mesh-lanes-d8783cd.patch on d8783cd (mesh candidates tested by 8 lanes)
# Their CUDA parity (tests/test_cuda.py; the balanced one also against the two-pass walk
# bitwise, tests/test_balanced_walk.py) and the whole step with the kernel split at 350k, then
# 50k beads, in the order of what decides most. Carry .devwarp/balanced, .devwarp/meshlanes, .devwarp/cpu_reference.npz,
# .devwarp/naive_step.py, .devwarp/warp-env, .devwarp/wheels/run, .devwarp/scripts.
#   source .devwarp/warp-env [part-ab] && DEADLINE=560 bash .devwarp/scripts/g5.sh
# (DEV=cpu BIG=10000 SMALL=10000 OUT=/tmp/g5, in a venv without warpdem installed, runs its
# plumbing here on the CPU)
set -u
export PYTHONUNBUFFERED=1
L=/tmp/logs5; mkdir -p $L
end=$(( $(date +%s) + ${DEADLINE:-560} ))
left() { echo $(( end - $(date +%s) )); }
cap() { l=$(( $(left) - 10 )); [ $l -lt $1 ] && echo $l || echo $1; }
pack() { tar -czf $OUT/g5.tgz -C $L . ; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $L/gpu.txt
git log -1 --format='commit %H' 2>/dev/null | tee -a $L/gpu.txt
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .devwarp/wheels/run/*.whl 2>&1 | tail -1
parity() {  # parity TAG TREE TESTS...
  tag=$1; tree=$2; shift 2
  (cd $tree && WARPDEM_CPU_REFERENCE=$OLDPWD/.devwarp/cpu_reference.npz WARPDEM_TEST_DEVICE=${DEV:-cuda:0} PYTHONPATH=$PWD:${PYTHONPATH:-} \
    timeout $(cap 120) python3 -m pytest -q -p no:cacheprovider -o addopts="" "$@" > $L/pytest_$tag.log 2>&1)
  echo "$tag parity: $(tail -1 $L/pytest_$tag.log)"; pack
}
parity balanced .devwarp/balanced tests/test_cuda.py tests/test_balanced_walk.py
# in the order of what decides most, so that a shorter DEADLINE still brings the 350k rows
bench() {  # bench TAG TREE BEADS [ENV=VALUE...]
  tag=$1; tree=$2; beads=$3; shift 3
  [ $(left) -lt 40 ] && { echo "skip $tag $beads: time"; return; }
  B="--device ${DEV:-cuda:0} --beads $beads --skip 1000 --steps 3000 --split-reps 20 --cache /tmp/pk --mesh-stream on"
  (cd $tree && env "$@" PYTHONPATH=$PWD:${PYTHONPATH:-} timeout $(cap 90) python3 bench/stirring.py $B \
    --json $L/${tag}_$beads.json > $L/${tag}_$beads.log 2>&1)
  echo "$tag $beads: $(grep 'particle-steps/s, ' $L/${tag}_$beads.log | tail -1)"; pack
}
bench head . ${BIG:-350000}
bench balanced64 .devwarp/balanced ${BIG:-350000} WD_BALANCE_BLOCK=64
bench meshlanes .devwarp/meshlanes ${BIG:-350000}
bench balanced128 .devwarp/balanced ${BIG:-350000} WD_BALANCE_BLOCK=128
parity meshlanes .devwarp/meshlanes tests/test_cuda.py
bench balanced32 .devwarp/balanced ${BIG:-350000} WD_BALANCE_BLOCK=32
for tag in head balanced64 meshlanes; do
  case $tag in head) tree=. ;; meshlanes) tree=.devwarp/meshlanes ;; *) tree=.devwarp/balanced ;; esac
  bench $tag $tree ${SMALL:-50000} WD_BALANCE_BLOCK=64
done
echo "left $(left) s" | tee -a $L/gpu.txt
pack
