#!/usr/bin/env bash
# The fit-shape study of Table 1 (docs/reproduce.md, issue 40): for a finished
# sweep folder, synthetic sweeps made from each shape's fit of it (the truth),
# analysed with each shape's fits, from each window; prints bias/spread, rms
# pull and 1σ coverage of L_c and both amplitudes.
#
#   scripts/fit-shape-study.sh SWEEP_DIR [BINARY] [SWEEPS] [WINDOWS]
#
# SWEEP_DIR is copied (the originals are not touched); BINARY defaults to
# target/release/granwgpu, SWEEPS to 200 (200 bootstrap redraws each),
# WINDOWS to "0.85 0.9".
set -euo pipefail
src=${1:?usage: scripts/fit-shape-study.sh SWEEP_DIR [BINARY] [SWEEPS] [WINDOWS]}
bin=${2:-target/release/granwgpu}
sweeps=${3:-200}
windows=${4:-0.85 0.9}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo "| window | truth | fit | L_c(ε) bias/spread, pull, 1σ | K_ε bias/spread, pull, 1σ | K_σ bias/spread, pull, 1σ |"
echo "|---|---|---|---|---|---|"
for f in $windows; do
  for truth in pole mode pole-plus-constant; do
    for fit in pole mode pole-plus-constant; do
      d="$work/$f-$truth-$fit"
      cp -r "$src" "$d"
      "$bin" sweep table "$d" --fit-from "$f" --fit-shape "$fit" >/dev/null
      "$bin" sweep fit-coverage "$d" --sweeps "$sweeps" --replicates 200 --truth-shape "$truth" >"$d/coverage.txt" 2>&1 \
        || { echo "| $f | $truth | $fit | $(tail -1 "$d/coverage.txt") | | |"; continue; }
      row() { awk -F'|' -v q="$1" '$2 ~ " "q" " { gsub(/ /, "", $5); gsub(/ /, "", $8); gsub(/ /, "", $9); printf "%s, %s, %s", $5, $8, $9 }' "$d/coverage.txt"; }
      echo "| $f | $truth | $fit | $(row critical_length_energy) | $(row lc_nx_a_epsilon) | $(row a_sigma_nx_lc_squared) |"
    done
  done
done
