# call 2 of the next GPU session (after call 1 of the recipe): the CUDA parity tests, the whole 350k step
# of the current tree with the naive step (the skip now a whole graph, so the capture is outside the timed
# steps), the five dev-tree variants not yet measured (env WD_LANES WD_FASTDIST WD_MORTON WD_UNROLL WD_XR),
# then the float32 copy's whole step (issue 17)
set -u
export PYTHONUNBUFFERED=1
L=/tmp/logs; mkdir -p $L
end=$(( $(date +%s) + ${DEADLINE:-560} ))
left() { echo $(( end - $(date +%s) )); }
cap() { l=$(( $(left) - 12 )); [ $l -lt $1 ] && echo $l || echo $1; }
pack() { tar -czf $OUT/g3.tgz -C $L . ; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $L/gpu.txt
git log -1 --format='commit %H' 2>/dev/null | tee -a $L/gpu.txt
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .devwarp/wheels/run/*.whl 2>&1 | tail -1
B="--device cuda:0 --beads 350000 --skip 1000 --cache /tmp/pk --mesh-stream on"
WARPDEM_CPU_REFERENCE=.devwarp/cpu_reference.npz WARPDEM_TEST_DEVICE=cuda:0 timeout $(cap 90) python3 -m pytest -q -p no:cacheprovider -o addopts="" tests/test_cuda.py > $L/pytest_cuda.log 2>&1; tail -1 $L/pytest_cuda.log; pack
timeout $(cap 200) python3 bench/stirring.py $B --steps 5000 --split-reps 30 --naive .devwarp/naive_step.py --json $L/head.json > $L/head.log 2>&1; grep -h "naive step\|filled\|particle-steps/s, \|Error" $L/head.log | tail -4; pack
(cd .devwarp/dev && export PYTHONPATH=$PWD:$PYTHONPATH; for v in ${VARIANTS:-"1 0 0 0 2" "1 1 0 0 0" "1 0 1 0 0" "1 0 0 1 0" "4 0 0 0 0"}; do
  set -- $v; tag="L$1_F$2_M$3_U$4_X$5"
  [ $(left) -lt 80 ] && { echo "skip $tag: time"; continue; }
  WD_LANES=$1 WD_FASTDIST=$2 WD_MORTON=$3 WD_UNROLL=$4 WD_XR=$5 timeout $(cap 80) python3 bench/stirring.py $B --steps 2000 --split-reps 20 --json $L/$tag.json > $L/$tag.log 2>&1
  echo "$tag: $(grep 'particle-steps/s, ' $L/$tag.log | tail -1)"; pack
done)
[ $(left) -gt 70 ] && (cd .devwarp/f32 && PYTHONPATH=$PWD:$PYTHONPATH timeout $(cap 80) python3 bench/stirring.py $B --steps 5000 --split-reps 30 --json $L/f32.json > $L/f32.log 2>&1; echo "f32: $(grep 'particle-steps/s, ' $L/f32.log | tail -1)"); pack
echo "left $(left) s" | tee -a $L/gpu.txt
pack
