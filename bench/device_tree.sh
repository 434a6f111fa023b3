#!/usr/bin/env bash
# Each GPU call sends the working tree with the carried paths, 64 MiB in all, and the committed
# results (about 18 MB) leave too little room beside a part of warp (47 and 43 MB) and the
# variant trees. For the GPU calls, take results/ out of the working tree (git keeps every file),
# except the reduced files of the study sweep's finished points (results/NAME.h5 for each point
# NAME of STUDY, default scenarios/study/study_rain.sweep.yaml: `gpu_session.sh study` counts
# them as complete) and any FILE named, and put it back afterwards:
#   bash bench/device_tree.sh slim [FILE ...]
#   bash bench/device_tree.sh restore
# slim refuses while results/ holds changes that are not committed (they would be lost).
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
case ${1:-} in
  slim)
    shift
    if [ -n "$(git status --porcelain -- results)" ]; then
      echo "device_tree.sh: results/ has changes that are not committed; commit them first:" >&2
      git status --short -- results >&2
      exit 1
    fi
    study=${STUDY:-scenarios/study/study_rain.sweep.yaml}
    points=$(python3 -m warpdem.sweep.spec "$study") \
      || { echo "device_tree.sh: cannot list the points of $study (run it with warpdem's environment active: . .venv/bin/activate)" >&2; exit 1; }
    files=("$@")
    for name in $points; do [ -f "results/$name.h5" ] && files+=("results/$name.h5"); done
    keep=$(mktemp -d)
    for f in "${files[@]}"; do
      [ -f "$f" ] || { echo "device_tree.sh: $f: no such file" >&2; rm -rf "$keep"; exit 1; }
      mkdir -p "$keep/$(dirname "$f")" && cp "$f" "$keep/$f"
    done
    git ls-files -z -- results | xargs -0 rm -f
    [ -d "$keep/results" ] && cp -r "$keep/results/." results/
    rm -rf "$keep"
    echo "device_tree.sh: kept ${files[*]:-nothing}"
    echo "device_tree.sh: the working tree travels with $(du -sh --exclude=.git --exclude=.venv --exclude=.devwarp . | cut -f1) (\`restore\` puts results/ back)" ;;
  restore)
    git checkout -- results
    echo "device_tree.sh: results/ restored ($(git ls-files -- results | wc -l) files)" ;;
  *)
    echo "usage: bash bench/device_tree.sh slim [FILE ...] | restore" >&2
    exit 2 ;;
esac
