#!/usr/bin/env bash
# The HCS of binary mixtures against the Maxwellian theory and the first
# Sonine approximation (docs/method.md §12): T_a/T_b, zeta* and each
# species' a2 over mass ratios, a size ratio of 2, compositions
# and restitution sets, then the time-step and N dependence of one case,
# then hard disks.
# Prints one Markdown row per run; a few minutes on 2 cores.
#   scripts/mixture-study.sh OUT [BINARY]
set -euo pipefail
out=${1:?usage: scripts/mixture-study.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
[ -e "$out" ] && { echo "mixture-study: $out exists: give a new folder" >&2; exit 2; }
mkdir -p "$out"
. "$(dirname "$0")/binary-mixture-scene.sh"
# row NAME MASS DIAMETER FRACTION RESTITUTION [N] [DT] [D]: species a (mass,
# diameter, fraction) among unit species b; RESTITUTION "a-a,a-b,b-b"; D
# the dimension (3, or 2 for disks).
row() {
  local name=$1 mass=$2 diameter=$3 fraction=$4 rest=$5 n=${6:-2000} dt=${7:-0.01} dim=${8:-3}
  binary_mixture_scene "$name" "$mass" "$diameter" "$fraction" "$rest" "$n" "$dt" "$dim" >"$out/$name.toml"
  "$bin" run "$out/$name.toml" --out "$out/$name" >"$out/$name.log" 2>&1
  python3 - "$out/$name/summary.json" "$mass" "$diameter" "$fraction" "$rest" "$n" "$dt" "$dim" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
r = s["results"]
o, th = r["observables"], r["theory"]
t, z = o["temperature_ratio"], o["zeta_star"]
dev = (t["mean"] - th["temperature_ratio"]) / th["temperature_ratio"]
ts = th["temperature_ratio_first_sonine"]
a2 = " / ".join("%.3f ± %.3f (%.3f)" % (k["a2"]["mean"], k["a2"]["stderr"], k["first_sonine_a2"]) for k in r["species"])
print("| %s | %s | %s | %s | %s | %s | %.4f ± %.4f | %.4f | %+.2f %% (%+.1fσ) | %.4f (%+.1fσ) | %.5f ± %.5f | %.5f | %.5f | %s |" % (
    sys.argv[5].replace(",", " / ") + (" (disks)" if sys.argv[8] == "2" else ""), sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[6], sys.argv[7],
    t["mean"], t["stderr"], th["temperature_ratio"], 100 * dev,
    (t["mean"] - th["temperature_ratio"]) / t["stderr"], ts, (t["mean"] - ts) / t["stderr"],
    z["mean"], z["stderr"], th["zeta_star"], th["zeta_star_first_sonine"], a2))
PY
}
echo "| α_aa / α_ab / α_bb | m_a/m_b | σ_a/σ_b | x_a | N | Δs | T_a/T_b | Maxwellian | difference | first Sonine | ζ* | ζ* Maxwellian | ζ* first Sonine | a2_a / a2_b (first Sonine) |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
for m in 0.1 0.5 2 5 10; do row "m$m" "$m" 1 0.5 0.9,0.9,0.9; done
for m in 1 4; do row "s2-m$m" "$m" 2 0.5 0.9,0.9,0.9; done
for x in 0.1 0.9; do row "x$x" 4 1 "$x" 0.9,0.9,0.9; done
for a in 0.95 0.8 0.5; do row "a$a" 4 1 0.5 "$a,$a,$a"; done
row a0.5-m10 10 1 0.5 0.5,0.5,0.5
row setA 2 1.5 0.5 0.9,0.8,0.7
row setB 2 1.5 0.5 0.5,0.7,0.9
row elastic 10 2 0.3 1,1,1
for dt in 0.02 0.005; do row "dt$dt" 4 1 0.5 0.9,0.9,0.9 2000 "$dt"; done
for n in 500 8000; do row "n$n" 4 1 0.5 0.9,0.9,0.9 "$n"; done
for a in 0.9 0.5; do row "disks-a$a" 4 1 0.5 "$a,$a,$a" 2000 0.01 2; done
row disks-s2 4 2 0.5 0.8,0.8,0.8 2000 0.01 2
