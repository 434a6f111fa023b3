# the tail of the next GPU session, after the study point (about 150 s): the mesh-lanes variant
# (.devwarp/meshlanes = mesh-lanes-d8783cd.patch on d8783cd: the candidates tested by 8 lanes per
# near bead) against the head, same packing and call: its CUDA parity, then the whole step and the
# kernel split at 350k and 50k beads. Carry .devwarp/meshlanes, .devwarp/cpu_reference.npz,
# .devwarp/naive_step.py, .devwarp/warp-env, .devwarp/wheels/run, .devwarp/scripts.
set -u
export PYTHONUNBUFFERED=1
L=/tmp/logs4; mkdir -p $L
end=$(( $(date +%s) + ${DEADLINE:-200} ))
left() { echo $(( end - $(date +%s) )); }
cap() { l=$(( $(left) - 10 )); [ $l -lt $1 ] && echo $l || echo $1; }
pack() { tar -czf $OUT/g4.tgz -C $L . ; }
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee $L/gpu.txt
git log -1 --format='commit %H' 2>/dev/null | tee -a $L/gpu.txt
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .devwarp/wheels/run/*.whl 2>&1 | tail -1
(cd .devwarp/meshlanes && WARPDEM_CPU_REFERENCE=../cpu_reference.npz WARPDEM_TEST_DEVICE=cuda:0 PYTHONPATH=$PWD:$PYTHONPATH \
  timeout $(cap 60) python3 -m pytest -q -p no:cacheprovider -o addopts="" tests/test_cuda.py > $L/pytest_meshlanes.log 2>&1); echo "meshlanes parity: $(tail -1 $L/pytest_meshlanes.log)"; pack
for beads in ${BEADS:-350000 50000}; do
  B="--device cuda:0 --beads $beads --skip 1000 --steps 3000 --split-reps 20 --cache /tmp/pk --mesh-stream on"
  [ $(left) -lt 40 ] && { echo "skip $beads: time"; continue; }
  timeout $(cap 70) python3 bench/stirring.py $B --json $L/head_$beads.json > $L/head_$beads.log 2>&1
  echo "head $beads: $(grep 'particle-steps/s, ' $L/head_$beads.log | tail -1)"; pack
  [ $(left) -lt 30 ] && { echo "skip meshlanes $beads: time"; continue; }
  (cd .devwarp/meshlanes && PYTHONPATH=$PWD:$PYTHONPATH timeout $(cap 70) python3 bench/stirring.py $B --json $L/meshlanes_$beads.json > $L/meshlanes_$beads.log 2>&1)
  echo "meshlanes $beads: $(grep 'particle-steps/s, ' $L/meshlanes_$beads.log | tail -1)"; pack
done
echo "left $(left) s" | tee -a $L/gpu.txt
pack
