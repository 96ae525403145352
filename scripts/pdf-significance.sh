#!/usr/bin/env bash
# How many trajectories the scaled energy distribution needs before it can
# tell a Gaussian from a skewed (BHP-like) form (docs/reproduce.md, Figure 5): the
# quick preset's sizes nearest L_c (alpha = 0.9) with 8, 16 and 32
# trajectories, each row the size's skewness (with its jackknife error, and
# the distance from 0 in errors) and chi2/dof against the Gaussian, BHP and
# mirrored BHP, with the bound 1 + 3 sqrt(2/dof) a good fit stays under.
#   scripts/pdf-significance.sh [SIZES] [TRAJECTORIES]   # default 0.94,0.96 and "8 16 32"
# About 25 minutes on 2 cores with the defaults.
set -euo pipefail
cd "$(dirname "$0")/.."
sizes="${1:-0.94,0.96}"
counts="${2:-8 16 32}"
bin=target/release/granwgpu
cargo build --release --quiet
work="${PDF_STUDY_DIR:-$(mktemp -d)}"
echo "trajectories  L_x/L_c  samples  skewness           z_skew  chi2_gauss  chi2_bhp  chi2_bhp_mirrored  bound"
for m in $counts; do
  out="$work/m$m"
  "$bin" reproduce --preset quick --sizes "$sizes" --trajectories "$m" --out "$out" --quiet >"$out.log" 2>&1 \
    || { echo "reproduce failed, see $out.log" >&2; exit 1; }
  awk -F, -v m="$m" 'NR > 1 && $1 == "layered" {
      z = ($6 > 0) ? $5 / $6 : 0; if (z < 0) z = -z
      printf "%12d  %7.3f  %7d  %+.3f ± %.3f  %6.1f  %10.2f  %8.2f  %17.2f  %5.2f\n",
             m, $2, $4, $5, $6, z, $9, $10, $11, 1 + 3 * sqrt(2 / $12)
    }' "$out"/alpha-*/energy-moments.csv
done
echo "(outputs in $work)"
