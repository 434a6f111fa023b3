#!/usr/bin/env bash
# GPU-machine work in parts, each with its own time limit (seconds, env vars), logs in $OUT:
#   parity    CPU/CUDA parity and graph tests (tests/test_cuda.py; the CPU side comes from
#             .devwarp/cpu_reference.npz, written here by `python tests/cpu_reference.py ...`,
#             because the GPU machine's packed warp has no CPU backend)
#   bench     the stirring benchmark against the naive step, 50k / 350k / 1M beads (issue 5)
#   skins     the benchmark at 350k beads for Verlet skins 0.2, 0.1, 0.05 d
#   stirdeep  the README's stirring job on cuda:0, and the same rotation resumed from the
#             settled bed in .devwarp/sd_resume/ (compare with the CPU resuming it)
#   ensemble  the stirring of .devwarp/sd_resume/ resumed on cuda:0 with one bead displaced by
#             1e-9 d, seeds $SEEDS (default 1-4) side by side (bench/chaos_spread.py): the GPU's spread of the drag, against
#             the CPU's in bench/RESULTS.md (issue 5's "same mean drag")
#   suite     the engine tests on cuda:0
#   study     a study sweep (default scenarios/study/study_rain.sweep.yaml) on cuda:0 for STUDY_WALL s, resumed
#             by the next call on the warm machine; complete points analysed and reduced into $OUT, every
#             point's log with the calls' record in $OUT/study_logs.tgz; a point's reduced file in
#             results/ (kept by `device_tree.sh slim`) marks it complete (not run, not returned again)
#   pack      the checkpoints of the study's paused points packed into $OUT/travel with their outputs
#             reduced (analyses and time series travel, snapshots not), 7 files a call (alone in its
#             call; PACK_FROM=N, as it prints, for the rest)
#   unpack    packed checkpoints and reduced outputs carried in .devwarp/travel (over several calls)
#             into /tmp/study
#   variants  the stirring benchmark and the CUDA tests of this tree ("head") and of each variant tree in
#             VARIANTS ("TAG:DIR ...", git archives of variant branches or of an earlier commit, the
#             baseline, in .devwarp/; each runs its own engine from inside its folder), same card and
#             packings: VARIANT_ROUNDS (default 2) rounds at VARIANT_BEADS (default 350000) beads, the
#             tests, then one round at VARIANT_BIG (default 1000000), in that order until DEADLINE seconds (default 300) are
#             spent; logs and JSON in $OUT/variants.tgz, packed after each run (DEV=cpu: its plumbing here)
#   profile   Nsight Compute on the step's kernels at 350k beads (after `skins` built the packing):
#             occupancy, registers, memory throughput and warp stall reasons, text in $OUT/ncu.txt
#   bash bench/gpu_session.sh parity bench stirdeep ensemble suite
# Run after `source .devwarp/warp-env ...` (../shared/device/README.md).
set -u
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee "$OUT/gpu.txt"
git log -1 --format='commit %H %cd' 2>/dev/null | tee -a "$OUT/gpu.txt"
# the run's own dependencies that the machine lacks (pydantic, tqdm, trimesh: bench/device_wheels.sh)
[ -d .devwarp/wheels/run ] && python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .devwarp/wheels/run/*.whl 2>&1 | tail -1
for part in "$@"; do
  echo "== $part"
  case $part in
    parity)
      WARPDEM_CPU_REFERENCE=${WARPDEM_CPU_REFERENCE:-.devwarp/cpu_reference.npz} WARPDEM_TEST_DEVICE=cuda:0 \
        timeout ${PARITY_SECONDS:-100} python3 -m pytest -q -p no:cacheprovider tests/test_cuda.py 2>&1 | tee "$OUT/pytest_cuda_parity.log" | tail -5 ;;
    bench)
      timeout ${BENCH_SECONDS:-300} python3 bench/stirring.py --device cuda:0 --beads ${BENCH_BEADS:-50000,350000,1000000} \
        --steps ${BENCH_STEPS:-10000} --cache /tmp/warpdem-packings --json "$OUT/stirring.json" --skins ${BENCH_SKINS:-0.2} \
        --mesh-stream ${BENCH_MESH_STREAM:-both} --naive .devwarp/naive_step.py 2>&1 | tee "$OUT/stirring.log" | tail -25 ;;
    skins)
      timeout ${SKINS_SECONDS:-150} python3 bench/stirring.py --device cuda:0 --beads 350000 --skins 0.2,0.1,0.05 \
        --steps ${BENCH_STEPS:-10000} --cache /tmp/warpdem-packings --json "$OUT/stirring_skins.json" 2>&1 | tee "$OUT/stirring_skins.log" | tail -12 ;;
    stirdeep)
      timeout ${RUN_SECONDS:-120} python3 -m warpdem run scenarios/small/stir_deep.yaml -o "$OUT/stir_deep_gpu.h5" \
        --device cuda:0 2>&1 | tee "$OUT/stir_deep_gpu.log" | tail -3
      if [ -d .devwarp/sd_resume ]; then
        rm -rf /tmp/sd_resume && cp -r .devwarp/sd_resume /tmp/sd_resume && chmod -R u+w /tmp/sd_resume
        timeout ${RUN_SECONDS:-120} python3 -m warpdem run scenarios/small/stir_deep.yaml -o /tmp/sd_resume/stir_deep_gpu.h5 --resume \
          --device cuda:0 2>&1 | tee "$OUT/stir_deep_resumed_gpu.log" | tail -3
        cp /tmp/sd_resume/stir_deep_gpu.h5 "$OUT/stir_deep_resumed_gpu.h5"
      fi ;;
    ensemble)
      # the seeds run side by side: a 4,888-bead run leaves the card mostly idle
      for seed in ${SEEDS:-1 2 3 4}; do
        timeout ${RUN_SECONDS:-120} python3 bench/chaos_spread.py scenarios/small/stir_deep.yaml .devwarp/sd_resume --seed $seed \
          --device cuda:0 2>"$OUT/chaos_gpu_$seed.err" > "$OUT/chaos_gpu_$seed.json" &
      done
      wait
      cat "$OUT"/chaos_gpu_*.json | tee -a "$OUT/chaos_gpu.jsonl" ;;
    suite)
      WARPDEM_TEST_DEVICE=cuda:0 timeout ${SUITE_SECONDS:-100} python3 -m pytest -q -p no:cacheprovider \
        tests/test_contact_law.py tests/test_precision.py tests/test_incline.py tests/test_packing.py tests/test_impacts.py \
        tests/test_stiffen.py tests/test_mesh_contacts.py tests/test_step_paths.py 2>&1 | tee "$OUT/pytest_cuda_suite.log" | tail -8 ;;
    variants)
      V=/tmp/variants; mkdir -p $V
      vend=$(( $(date +%s) + ${DEADLINE:-300} ))
      vcap() { l=$(( vend - $(date +%s) - 10 )); [ $l -lt $1 ] && echo $l || echo $1; }
      vpack() { tar -czf "$OUT/variants.tgz" -C $V . ; }
      trees="head:. ${VARIANTS:-}"
      vbench() {  # vbench TAG DIR BEADS ROUND
        [ $(( vend - $(date +%s) )) -lt 30 ] && { echo "skip $1 $3: time"; return; }
        (cd "$2" && PYTHONPATH=$PWD:${PYTHONPATH:-} timeout $(vcap 120) python3 bench/stirring.py --device ${DEV:-cuda:0} --beads $3 \
          --skip 1000 --steps 3000 --split-reps 20 --cache /tmp/pk --mesh-stream on --json $V/$1$4_$3.json > $V/$1$4_$3.log 2>&1)
        echo "$1$4 $3: $(grep 'particle-steps/s, ' $V/$1$4_$3.log | tail -1)"; vpack
      }
      vtests() {
        for tt in $trees; do
          tag=${tt%%:*}; dir=${tt#*:}
          [ $(( vend - $(date +%s) )) -lt 30 ] && { echo "skip $tag tests: time"; continue; }
          (cd "$dir" && WARPDEM_CPU_REFERENCE=$OLDPWD/.devwarp/cpu_reference.npz WARPDEM_TEST_DEVICE=${DEV:-cuda:0} PYTHONPATH=$PWD:${PYTHONPATH:-} \
            timeout $(vcap 60) python3 -m pytest -q -p no:cacheprovider -o addopts="" tests/test_cuda.py tests/test_balanced_walk.py \
            tests/test_step_paths.py > $V/pytest_$tag.log 2>&1)
          echo "$tag tests: $(tail -1 $V/pytest_$tag.log)"; vpack
        done
      }
      for r in $(seq 1 ${VARIANT_ROUNDS:-2}); do
        for tt in $trees; do vbench ${tt%%:*} "${tt#*:}" ${VARIANT_BEADS:-350000} $r; done
      done
      vtests
      for tt in $trees; do vbench ${tt%%:*} "${tt#*:}" ${VARIANT_BIG:-1000000} 1; done
      echo "variants: $(( vend - $(date +%s) )) s left of DEADLINE" ;;
    profile)
      NCU=$(command -v ncu || ls /opt/nvidia/nsight-compute/*/ncu 2>/dev/null | head -1)
      timeout ${PROFILE_SECONDS:-150} "$NCU" --clock-control none --target-processes all \
        --kernel-name regex:"${PROFILE_KERNELS:-particle_forces|mesh_forces|integrate_begin|integrate_end}" \
        --launch-skip ${PROFILE_SKIP:-8} --launch-count ${PROFILE_COUNT:-8} \
        --section SpeedOfLight --section Occupancy --section LaunchStats --section WarpStateStats \
        --section MemoryWorkloadAnalysis --section SchedulerStats \
        python3 bench/stirring.py --device cuda:0 --beads ${PROFILE_BEADS:-350000} --steps 200 --skip 100 --split-reps 4 \
        --cache /tmp/warpdem-packings > "$OUT/ncu.txt" 2>&1
      grep -E "particle_forces|mesh_forces|integrate_|Duration|Registers Per|Achieved Occupancy|Theoretical Occupancy|Memory Throughput|DRAM Throughput|Compute \(SM\)|Block Limit" "$OUT/ncu.txt" | head -80 ;;
    study)
      # a study sweep (STUDY, default issue 20's scenarios/study/study_rain.sweep.yaml) on cuda:0, into
      # /tmp/study (kept while the machine stays warm: the next call resumes it), paused after
      # STUDY_WALL seconds; the points completed are analysed and reduced into $OUT (what comes back).
      # Dask and pandas for the sweep: .devwarp/wheels/sweep (bench/device_wheels.sh), carried
      python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .devwarp/wheels/sweep/*.whl 2>&1 | tail -1
      study=${STUDY:-scenarios/study/study_rain.sweep.yaml}
      # points finished on an earlier machine (their reduced files results/NAME.h5, which
      # `device_tree.sh slim` keeps) count as complete in a fresh /tmp/study, so that the sweep
      # goes on with the next point instead of running a finished one again
      mkdir -p /tmp/study
      for name in $(python3 -m warpdem.sweep.spec "$study"); do
        [ -f "results/$name.h5" ] && [ ! -f "/tmp/study/$name.h5" ] || continue
        python3 -m warpdem info "results/$name.h5" 2>/dev/null | grep -q "status: complete" \
          && cp "results/$name.h5" /tmp/study/ && echo "study: $name complete (results/$name.h5)"
      done
      # STUDY_RESUME_ONLY=1 on a machine's last call: finish the paused points, start no other
      timeout $(( ${STUDY_WALL:-420} + 60 )) python3 -m warpdem sweep "$study" -o /tmp/study --device cuda:0 \
        --max-wall ${STUDY_WALL:-420} ${STUDY_RESUME_ONLY:+--resume-only} 2>&1 | tee -a "$OUT/study.log" | tail -8
      for h5 in /tmp/study/*.h5; do
        name=$(basename "$h5" .h5)
        [ -f "$OUT/$name.h5" ] || [ -f "results/$name.h5" ] && continue
        if python3 -m warpdem info "$h5" 2>/dev/null | grep -q "status: complete"; then
          for w in first-half-turn stationary; do python3 -m warpdem analyze "$h5" --window $w --device cuda:0 > /dev/null 2>&1; done
          python3 -m warpdem reduce "$h5" "$OUT/$name.h5" && cp "/tmp/study/$name.log" "$OUT/" 2>/dev/null
        fi
      done
      # every point's log, the calls' record and the table, in one file (at most 8 come back)
      (cd /tmp/study && tar -czf "$OUT/study_logs.tgz" $(ls *.log calls.jsonl table.md 2>/dev/null)) ;;
    pack)
      # the checkpoints of the points paused in /tmp/study, packed (warpdem checkpoint pack) into
      # /tmp/pack of the machine, with each output reduced (its analyses and time series, no
      # snapshots: the first-half-turn window analysed first when the point has passed it, since
      # its snapshots stay behind); the manifests, with PACK_FROM=0 (the default) the reduced
      # outputs, and the parts from PACK_FROM on go into $OUT/travel, 7 files at most beside
      # gpu.txt and 64 MiB in all: run it alone in its call, and again with PACK_FROM=N (the next part) while parts are left
      # (part numbers count within a point: with one GPU worker, one point is paused at a time)
      for ck in /tmp/study/*.h5.ckpt; do
        [ -f "$ck" ] || continue
        name=$(basename "$ck" .h5.ckpt)
        h5=/tmp/study/$name.h5
        python3 -m warpdem info "$h5" 2>/dev/null | grep -q "status: complete" && continue
        [ -f "/tmp/pack/$name.h5.ckpt.travel.json" ] || python3 -m warpdem checkpoint pack "$ck" /tmp/pack --part-mib ${PART_MIB:-15.9}
        if [ -f "$h5" ] && [ ! -f "/tmp/pack/$name.h5" ]; then
          python3 -m warpdem analyze "$h5" --window first-half-turn --device cuda:0 > "/tmp/pack/$name.analyze.log" 2>&1 \
            || { echo "pack: $name: the first-half-turn analysis failed (a point before its first half turn has none):"; tail -3 "/tmp/pack/$name.analyze.log"; }
          python3 -m warpdem reduce "$h5" "/tmp/pack/$name.h5"
        fi
      done
      mkdir -p "$OUT/travel"
      from=${PACK_FROM:-0}
      sent=0
      room=7
      for f in /tmp/pack/*.travel.json; do [ -f "$f" ] && cp "$f" "$OUT/travel/" && room=$((room - 1)); done
      if [ "$from" = 0 ]; then
        for f in /tmp/pack/*.h5; do [ -f "$f" ] && cp "$f" "$OUT/travel/" && room=$((room - 1)); done
      fi
      # what comes back: 8 files, 64 MiB together; the parts sent are consecutive, so that
      # PACK_FROM=last+1 takes up the rest
      for f in /tmp/pack/*.part-*; do
        [ -f "$f" ] || continue
        k=$((10#${f##*.part-})); [ $k -lt $from ] && continue
        used=$(du -sb "$OUT" | cut -f1); size=$(stat -c %s "$f")
        { [ $sent -ge $room ] || [ $((used + size)) -gt $((64 * 1048576 - 65536)) ]; } && break
        sent=$((sent + 1)); cp "$f" "$OUT/travel/"; last=$k
      done
      ls -la "$OUT/travel"
      total=$(ls /tmp/pack/*.part-* 2>/dev/null | wc -l)
      more=""; [ -n "${last:-}" ] && [ $((last + 1)) -lt $total ] && more=" (the rest: PACK_FROM=$((last + 1)))"
      echo "pack: parts in /tmp/pack: $total, sent $sent from $from$more" ;;
    unpack)
      # packed checkpoints carried in .devwarp/travel, over as many calls as their size needs (each
      # call's parts are kept in /tmp/travel); one whose parts are all there becomes
      # /tmp/study/NAME.h5.ckpt, which the next `study` resumes, onto the reduced output that
      # came with it (its analyses kept) or else an output rebuilt from the checkpoint
      mkdir -p /tmp/travel /tmp/study
      cp .devwarp/travel/* /tmp/travel/ 2>/dev/null
      for m in /tmp/travel/*.travel.json; do
        [ -f "$m" ] || continue
        ck=/tmp/study/$(basename "$m" .travel.json)
        [ -f "$ck" ] && { echo "unpack: $ck is there"; continue; }
        python3 -m warpdem checkpoint unpack "$m" "$ck" || { echo "unpack: $(basename "$m"): not all parts yet (carry the rest)"; continue; }
        out=/tmp/travel/$(basename "$ck" .ckpt)
        [ -f "$out" ] && [ ! -f "${ck%.ckpt}" ] && cp "$out" "${ck%.ckpt}" && echo "unpack: $(basename "$out"): the reduced output, its analyses kept"
      done ;;
    *) echo "gpu_session.sh: unknown part $part (parity bench skins stirdeep ensemble suite variants profile study pack unpack)" ;;
  esac
done
