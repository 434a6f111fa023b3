#!/usr/bin/env bash
# Run the study scenarios on the GPU machine within a wall-clock budget, resuming from the
# checkpoints a previous call left in $WORK (same warm machine), then analyse the finished runs
# on cuda:0 and write their reduced results (no snapshots) to $OUT/results/.
#   DEADLINE=540 [ANALYSIS_RESERVE=60] [ANALYZE=0] bash scenarios/study/run_gpu.sh study_E5MPa_h3.9L study_E50MPa_h3.9L ...
# Run after `source .devwarp/warp-env ...` (../shared/device/README.md).
set -u
OUT=${OUT:-/tmp/out}
WORK=${WORK:-/tmp/study}
mkdir -p "$OUT/results" "$WORK"
export PYTHONUNBUFFERED=1
end=$(( $(date +%s) + ${DEADLINE:-540} ))
left() { echo $(( end - $(date +%s) )); }
for name in "$@"; do
  out="$WORK/$name.h5"
  [ -f "$out.done" ] && continue
  t=$(( $(left) - ${ANALYSIS_RESERVE:-60} ))
  [ "$t" -lt 30 ] && { echo "study: no time left for $name"; break; }
  resume=""; [ -f "$out.ckpt" ] && resume="--resume"
  echo "study: $name ($t s left for it) $resume"
  # --max-wall pauses with a fresh checkpoint (exit 3); the timeout is only a backstop
  if timeout --signal=INT $(( t + 30 )) python3 -m warpdem run "scenarios/study/$name.yaml" -o "$out" --device cuda:0 $resume \
      --max-wall "$t" >> "$WORK/$name.log" 2>&1; then
    touch "$out.done"
  fi
  tail -5 "$WORK/$name.log"
  cp "$WORK/$name.log" "$OUT/results/$name.log"
done
for name in "$@"; do
  out="$WORK/$name.h5"
  [ -f "$out.done" ] || continue
  [ -f "$OUT/results/$name.h5" ] && continue
  [ "$(left)" -lt 20 ] && break
  # ANALYZE=0: the drag only (the fields of the deep stiff run are the ones Figs. 5-7 need)
  [ "${ANALYZE:-1}" = 0 ] || for w in first-half-turn stationary; do
    timeout $(( $(left) > 5 ? $(left) - 5 : 1 )) python3 -m warpdem analyze "$out" --window $w --device cuda:0 2>&1 | tail -2
  done
  python3 -m warpdem reduce "$out" "$OUT/results/$name.h5" \
    && python3 -m warpdem info "$OUT/results/$name.h5" | head -30
done
# unfinished runs: their time series so far (resumable later from $WORK on a warm machine)
for name in "$@"; do
  out="$WORK/$name.h5"
  [ -f "$out.done" ] || [ ! -f "$out" ] || python3 -m warpdem reduce "$out" "$OUT/results/partial_$name.h5" 2>&1 | tail -1
done
ls -la "$OUT/results"
