#!/usr/bin/env bash
# Hard disks under the white-noise thermostat (docs/method.md §9, §11): the
# steady T and a2 against the d = 2 first Sonine (van Noije and Ernst's
# heated case), at α = 0.9, 0.8, 0.5 with ξ² set for T = 1/2 (N = 2000,
# 16 trajectories, 1000 collisions per particle sampled, as effects.md's
# sphere table), then Δs = 0.005 and 0.02 at α = 0.5 and, where a Vulkan
# adapter exists (lavapipe will do), the GPU engine at α = 0.8. Prints one
# Markdown row per run; about 2 minutes on 2 cores.
#   scripts/disks-white-noise-study.sh OUT [BINARY]
set -euo pipefail
out=${1:?usage: scripts/disks-white-noise-study.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
[ -e "$out" ] && { echo "disks-white-noise-study: $out exists: give a new folder" >&2; exit 2; }
mkdir -p "$out"
# row NAME ALPHA [DT] [BACKEND]
row() {
  local name=$1 alpha=$2 dt=${3:-0.01} backend=${4:-cpu}
  # ξ² = √2 ζ*_wn T^{3/2}/(1 − 1/N) at T = 1/2, N = 2000.
  local xi2
  xi2=$("$bin" theory --dimension 2 --alpha "$alpha" --json | python3 -c \
    "import json,sys; z=json.load(sys.stdin)[0]['zeta_star_white_noise']; print(repr(2**0.5*z*0.5**1.5/(1-1/2000)))")
  cat >"$out/$name.toml" <<TOML
version = 1
name = "$name"
[system]
dimension = 2
alpha = $alpha
[geometry]
kind = "homogeneous"
particles = 2000
[dynamics]
representation = "cooling"
time_step = $dt
thermostat = { kind = "white-noise", strength = $xi2 }
[run]
trajectories = 16
seed = 7
equilibrate = { collisions_per_particle = 50 }
sample = { collisions_per_particle = 1000 }
TOML
  "$bin" run "$out/$name.toml" --backend "$backend" --quiet --out "$out/$name" >"$out/$name.log" 2>&1
  python3 - "$out/$name/summary.json" "$alpha" "$dt" "$backend" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))["results"]
o, th = r["observables"], r["theory"]
t, a = o["temperature"], o["a2"]
print("| %s | %s | %s | %.5f ± %.5f | %.5f (%+.1fσ) | %.5f ± %.5f | %.5f (%+.1fσ) |" % (
    sys.argv[2], sys.argv[3], sys.argv[4], t["mean"], t["stderr"], th["temperature"],
    (t["mean"] - th["temperature"]) / t["stderr"], a["mean"], a["stderr"], th["a2"],
    (a["mean"] - th["a2"]) / a["stderr"]))
PY
}
echo "| α | Δs | engine | T | theory | a2 | first Sonine (heated) |"
echo "|---|---|---|---|---|---|---|"
for a in 0.9 0.8 0.5; do row "a$a" "$a"; done
for dt in 0.005 0.02; do row "a0.5-dt$dt" 0.5 "$dt"; done
if "$bin" devices 2>/dev/null | grep -qi vulkan; then row gpu-a0.8 0.8 0.01 vulkan; fi
