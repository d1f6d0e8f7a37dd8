#!/usr/bin/env bash
# Analyse every video in a folder with one config: a thin wrapper of `granpiv batch`.
# Usage: scripts/analyze_batch.sh VIDEO_DIR OUT_DIR [CONFIG.toml] [granpiv batch options...]
# VIDEO_DIR holds video files (.cine .avi .mp4 .mov .mkv .h5) and/or folders of images (each
# folder is one video); result files in it are never taken for videos.  OUT_DIR gets
# NAME.result.h5 and NAME.plots/ per video, summary.csv, summary.json and index.html.
# A rerun reuses finished results with the same input and settings and resumes interrupted
# ones.  Options such as --jobs 2, --scheduler local, --px-per-cm 12.5 are passed on.
set -uo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 VIDEO_DIR OUT_DIR [CONFIG.toml] [granpiv batch options...]" >&2
  exit 2
fi
in_dir=$1 out_dir=$2
shift 2
config=()
if [ $# -gt 0 ] && [ -f "$1" ]; then config=(-c "$1"); shift; fi
mkdir -p "$out_dir" || exit 1
exec granpiv batch "$in_dir" --out "$out_dir" "${config[@]}" "$@"
