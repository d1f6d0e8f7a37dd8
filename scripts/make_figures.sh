#!/usr/bin/env bash
# Regenerate the paper's data figures (Figs. 2-8) into figures/ (or $1).
# Usage: scripts/make_figures.sh [OUT] [--quick] [--only NAMES] [--jobs N]
# Without --quick the paper's sizes are simulated: tens of minutes on 2 cores; data are cached
# in OUT/data, so a second run only re-plots.
set -euo pipefail
cd "$(dirname "$0")/.."
out="figures"
if [[ $# -gt 0 && "$1" != --* ]]; then out="$1"; shift; fi
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
exec granpiv figures --out "$out" "$@"
