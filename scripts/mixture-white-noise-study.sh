#!/usr/bin/env bash
# Binary mixtures under the white-noise thermostat (equal force variance)
# against the Maxwellian steady state and the first Sonine approximation
# (docs/method.md §12): the mixture's T, T_a/T_b, zeta* and each species'
# a2 over masses, sizes, α and ξ², then the time-step and N dependence of
# the first case, then hard disks. Prints one Markdown row per run; about 30 s on 2 cores.
#   scripts/mixture-white-noise-study.sh OUT [BINARY]
set -euo pipefail
out=${1:?usage: scripts/mixture-white-noise-study.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
[ -e "$out" ] && { echo "mixture-white-noise-study: $out exists: give a new folder" >&2; exit 2; }
mkdir -p "$out"
. "$(dirname "$0")/binary-mixture-scene.sh"
# row NAME MASS DIAMETER FRACTION RESTITUTION STRENGTH [N] [DT] [D]: species
# a (mass, diameter, fraction) among unit species b; RESTITUTION
# "a-a,a-b,b-b"; D the dimension (3, or 2 for disks).
row() {
  local name=$1 mass=$2 diameter=$3 fraction=$4 rest=$5 xi2=$6 n=${7:-2000} dt=${8:-0.01} dim=${9:-3}
  local dynamics
  printf -v dynamics 'representation = "cooling"\nthermostat = { kind = "white-noise", strength = %s }\n' "$xi2"
  binary_mixture_scene "$name" "$mass" "$diameter" "$fraction" "$rest" "$n" "$dt" "$dim" "$dynamics" >"$out/$name.toml"
  "$bin" run "$out/$name.toml" --out "$out/$name" >"$out/$name.log" 2>&1
  python3 - "$out/$name/summary.json" "$mass" "$diameter" "$fraction" "$rest" "$xi2" "$n" "$dt" "$dim" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
r = s["results"]
o, th = r["observables"], r["theory"]
t, q, z = o["temperature"], o["temperature_ratio"], o["zeta_star"]
def pull(e, v):
    return (e["mean"] - v) / e["stderr"]
a2 = " / ".join("%.4f ± %.4f (%.4f)" % (k["a2"]["mean"], k["a2"]["stderr"], k["first_sonine_a2"]) for k in r["species"])
print("| %s | %s | %s | %s | %s | %s | %s | %.5f ± %.5f | %.5f (%+.1fσ) | %.5f (%+.1fσ) | %.4f ± %.4f | %.4f (%+.1fσ) | %.4f (%+.1fσ) | %.4f ± %.4f | %.4f | %s |" % (
    sys.argv[5].replace(",", " / ") + (" (disks)" if sys.argv[9] == "2" else ""), sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[6], sys.argv[7], sys.argv[8],
    t["mean"], t["stderr"], th["temperature"], pull(t, th["temperature"]),
    th["temperature_first_sonine"], pull(t, th["temperature_first_sonine"]),
    q["mean"], q["stderr"], th["temperature_ratio"], pull(q, th["temperature_ratio"]),
    th["temperature_ratio_first_sonine"], pull(q, th["temperature_ratio_first_sonine"]),
    z["mean"], z["stderr"], th["zeta_star_first_sonine"], a2))
PY
}
echo "| α_aa / α_ab / α_bb | m_a/m_b | σ_a/σ_b | x_a | ξ² | N | Δs | T | Maxwellian | first Sonine | T_a/T_b | Maxwellian | first Sonine | ζ* | first Sonine | a2_a / a2_b (first Sonine) |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
row base 4 1 0.5 0.8,0.8,0.8 0.3
row xi1 4 1 0.5 0.8,0.8,0.8 1.0
for m in 0.25 10; do row "m$m" "$m" 1 0.5 0.8,0.8,0.8 0.3; done
row s2 4 2 0.5 0.8,0.8,0.8 0.3
row x0.1 4 1 0.1 0.8,0.8,0.8 0.3
for a in 0.9 0.5; do row "a$a" 4 1 0.5 "$a,$a,$a" 0.3; done
row a0.9-m10 10 1 0.5 0.9,0.9,0.9 0.3
row a0.5-s2 2 2 0.3 0.5,0.5,0.5 0.3
row setA 2 1.5 0.5 0.9,0.8,0.7 0.3
row setB 2 1.5 0.5 0.5,0.7,0.9 0.3
for dt in 0.02 0.005; do row "dt$dt" 4 1 0.5 0.8,0.8,0.8 0.3 2000 "$dt"; done
for n in 500 8000; do row "n$n" 4 1 0.5 0.8,0.8,0.8 0.3 "$n"; done
for a in 0.8 0.5; do row "disks-a$a" 4 1 0.5 "$a,$a,$a" 0.3 2000 0.01 2; done
row disks-s2 4 2 0.5 0.8,0.8,0.8 0.3 2000 0.01 2
