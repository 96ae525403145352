#!/usr/bin/env bash
# The HCS of hard disks against first Sonine in d = 2 (docs/method.md §11):
# T, zeta* and a2 at five alpha, then their time-step and N dependence at
# alpha = 0.8. Prints one Markdown row per run; about 2 minutes on 2 cores.
#   scripts/disks-hcs-study.sh OUT [BINARY]
set -euo pipefail
out=${1:?usage: scripts/disks-hcs-study.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
[ -e "$out" ] && { echo "disks-hcs-study: $out exists: give a new folder" >&2; exit 2; }
mkdir -p "$out"
row() {
  local name=$1; shift
  "$bin" run scenes/disks-hcs.toml --out "$out/$name" "$@" >"$out/$name.log" 2>&1
  "$bin" theory --dimension 2 --alpha "$(grep -o 'system.alpha=[0-9.]*' <<<"$*" | cut -d= -f2)" --json >"$out/$name.theory.json"
  python3 - "$out/$name/summary.json" "$out/$name.theory.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
th = json.load(open(sys.argv[2]))[0]
o, st = s["results"]["observables"], s["setup"]
f = lambda k: "%.5f ± %.5f" % (o[k]["mean"], o[k]["stderr"])
print("| %s | %g | %d | %s | %s | %.5f | %s | %.5f |" % (
    st["physics"]["alpha"], st["dynamics"]["time_step"], st["physics"]["particles"],
    f("temperature"), f("zeta_star"), th["zeta_star"], f("a2"), th["a2"]))
PY
}
echo "| α | Δs | N | T | ζ* | ζ* theory | a2 | a2 theory |"
echo "|---|---|---|---|---|---|---|---|"
for a in 0.95 0.9 0.8 0.7 0.5; do row "a$a" --set system.alpha=$a; done
for dt in 0.02 0.005; do row "dt$dt" --set system.alpha=0.8 --set dynamics.time_step=$dt; done
for n in 200 500 8000; do row "n$n" --set system.alpha=0.8 --set geometry.particles=$n; done
