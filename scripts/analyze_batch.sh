#!/usr/bin/env bash
# Analyse every video in a folder with one config: one result file and one plot folder each.
# Usage: scripts/analyze_batch.sh VIDEO_DIR OUT_DIR [CONFIG.toml] [extra granpiv analyze options]
# Videos already analysed (OUT_DIR/NAME.h5 exists) are skipped; an interrupted one resumes.
set -uo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 VIDEO_DIR OUT_DIR [CONFIG.toml] [granpiv analyze options...]" >&2
  exit 2
fi
in_dir=$1 out_dir=$2
shift 2
config=()
if [ $# -gt 0 ] && [ -f "$1" ]; then config=(-c "$1"); shift; fi
mkdir -p "$out_dir"
shopt -s nullglob nocaseglob
videos=("$in_dir"/*.cine "$in_dir"/*.avi "$in_dir"/*.mp4 "$in_dir"/*.h5)
if [ ${#videos[@]} -eq 0 ]; then
  echo "granpiv batch: no videos (.cine .avi .mp4 .h5) in $in_dir" >&2
  exit 1
fi
failed=0
for v in "${videos[@]}"; do
  name=$(basename "${v%.*}")
  res="$out_dir/$name.h5"
  if [ -f "$res" ]; then echo "skip $name (done)"; continue; fi
  echo "== $name"
  if ! granpiv analyze "$v" "${config[@]}" --out "$res" --plots "$out_dir/$name.plots" --resume "$@"; then
    echo "granpiv batch: $name failed" >&2
    failed=$((failed + 1))
  fi
done
echo "${#videos[@]} videos, $failed failed"
[ "$failed" -eq 0 ]
