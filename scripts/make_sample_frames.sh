#!/usr/bin/env bash
# Regenerate sample_frames/ exactly (MD collision -> 80 PNG frames + granpiv.toml + truth.h5).
# Usage: scripts/make_sample_frames.sh [--check]   (--check: rebuild in a temp dir, compare sha256)
set -euo pipefail
cd "$(dirname "$0")/.."
export NUMBA_NUM_THREADS=1 OMP_NUM_THREADS=1
exec python scripts/make_sample_frames.py "$@"
