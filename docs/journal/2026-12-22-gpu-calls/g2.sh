# call 3 (same warm machine): parity of the best dev combination BEST="L F M U X", the 50k and 1M rows of the
# current tree with the naive step, BEST's 1M row, Nsight Compute on the current tree's and BEST's step kernels
set -u
export PYTHONUNBUFFERED=1
L=/tmp/logs2; mkdir -p $L
end=$(( $(date +%s) + ${DEADLINE:-500} ))
left() { echo $(( end - $(date +%s) )); }
cap() { l=$(( $(left) - 12 )); [ $l -lt $1 ] && echo $l || echo $1; }
pack() { tar -czf $OUT/g2.tgz -C $L . ; }
set -- ${BEST:-1 0 0 1 1}; V="WD_LANES=$1 WD_FASTDIST=$2 WD_MORTON=$3 WD_UNROLL=$4 WD_XR=$5"; tag="L$1_F$2_M$3_U$4_X$5"
B="--device cuda:0 --steps 4000 --skip 500 --split-reps 30 --cache /tmp/pk --mesh-stream on"
R=$PWD
(cd .devwarp/dev && env $V WARPDEM_CPU_REFERENCE=$R/.devwarp/cpu_reference.npz WARPDEM_TEST_DEVICE=cuda:0 PYTHONPATH=$PWD:$PYTHONPATH timeout $(cap 150) python3 -m pytest -q -p no:cacheprovider -o addopts="" tests/test_cuda.py > $L/pytest_$tag.log 2>&1); echo "parity $tag: $(tail -1 $L/pytest_$tag.log)"; pack
timeout $(cap 220) python3 bench/stirring.py $B --beads 50000,1000000 --naive .devwarp/naive_step.py --json $L/head_50k_1M.json > $L/head_50k_1M.log 2>&1; grep -h "naive step\|particle-steps/s, " $L/head_50k_1M.log | tail -4; pack
(cd .devwarp/dev && env $V PYTHONPATH=$PWD:$PYTHONPATH timeout $(cap 90) python3 bench/stirring.py $B --beads 1000000 --json $L/${tag}_1M.json > $L/${tag}_1M.log 2>&1); echo "$tag 1M: $(grep 'particle-steps/s, ' $L/${tag}_1M.log | tail -1)"; pack
NCU=$(command -v ncu || ls /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1)
for t in head dev; do
  [ $(left) -lt 60 ] && { echo "skip ncu $t: time"; continue; }
  d=$R; [ $t = dev ] && d=$R/.devwarp/dev
  (cd $d && env $V PYTHONPATH=$PWD:$PYTHONPATH timeout $(cap 120) "$NCU" --clock-control none --target-processes all \
    --kernel-name regex:"particle_forces|mesh_forces|integrate_begin|integrate_end|pack_xr" --launch-skip 8 --launch-count 8 \
    --section SpeedOfLight --section Occupancy --section LaunchStats --section WarpStateStats --section MemoryWorkloadAnalysis --section SchedulerStats \
    python3 bench/stirring.py --device cuda:0 --beads 350000 --steps 200 --skip 100 --split-reps 4 --cache /tmp/pk > $L/ncu_$t.txt 2>&1)
  grep -cE "particle_forces" $L/ncu_$t.txt; pack
done
echo "left $(left) s"; pack
