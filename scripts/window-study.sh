#!/usr/bin/env bash
# The window study of Table 1 (docs/reproduce.md, issue 40): a finished sweep
# folder refitted from four windows with each fit shape; prints one Markdown
# row per window: sizes, then L_c N_x A_ε and (A_σ N_x L_c)² of the pole, the
# whole mode and the pole plus a constant, with their bootstrap errors.
#
#   scripts/window-study.sh SWEEP_DIR [BINARY] [WINDOWS]
#
# SWEEP_DIR is copied (the original is not touched); BINARY defaults to
# target/release/granwgpu, WINDOWS to "0.85 0.9 0.93 0.95".
set -euo pipefail
src=${1:?usage: scripts/window-study.sh SWEEP_DIR [BINARY] [WINDOWS]}
bin=${2:-target/release/granwgpu}
windows=${3:-0.85 0.9 0.93 0.95}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo "| fit from | sizes | K_ε pole | K_ε mode | K_ε pole + C | K_σ pole | K_σ mode | K_σ pole + C |"
echo "|---|---|---|---|---|---|---|---|"
for f in $windows; do
  cells=()
  for shape in pole mode pole-plus-constant; do
    d="$work/$f-$shape"
    cp -r "$src" "$d"
    "$bin" sweep table "$d" --fit-from "$f" --fit-shape "$shape" >/dev/null
    cells+=("$(python3 - "$d" <<'PY'
import glob, json, sys
a = json.load(open(glob.glob(sys.argv[1] + "/alpha-*/analysis.json")[0]))
def cell(k):
    x = a[k]
    if x["fit"] is None:
        return "—"
    flag = " ⚠" if x["flags"] else ""
    return "%.2f ± %.2f%s" % (x["amplitude"]["mean"], x["amplitude"]["stderr"], flag)
print("%d|%s|%s" % (len(a["energy_fit"]["ratios"]), cell("energy_fit"), cell("fluctuation_fit")))
PY
)")
  done
  IFS='|' read -r n e1 s1 <<<"${cells[0]}"
  IFS='|' read -r _ e2 s2 <<<"${cells[1]}"
  IFS='|' read -r _ e3 s3 <<<"${cells[2]}"
  echo "| $f | $n | $e1 | $e2 | $e3 | $s1 | $s2 | $s3 |"
done
