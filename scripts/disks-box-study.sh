#!/usr/bin/env bash
# The shear modes of hard disks in a planar box at 1.5 L_c(d = 2)
# (scenes/disks-shear-growth.toml, alpha = 0.9): the k_min shear powers'
# growth rates against linear theory, then their time-step and cell-size
# dependence, 64 trajectories each (the time step with two seeds). Prints
# one Markdown row per run; about 25 minutes on 2 cores beside a sweep.
#   scripts/disks-box-study.sh OUT [BINARY]
set -euo pipefail
out=${1:?usage: scripts/disks-box-study.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
[ -e "$out" ] && { echo "disks-box-study: $out exists: give a new folder" >&2; exit 2; }
mkdir -p "$out"
row() {
  local name=$1; shift
  "$bin" run scenes/disks-shear-growth.toml --out "$out/$name" --set run.trajectories=64 "$@" >"$out/$name.log" 2>&1
  python3 - "$out/$name/summary.json" <<'PY'
import json, math, sys
s = json.load(open(sys.argv[1]))
st, modes = s["setup"], s["results"]["grid_modes"]
shear = [m for m in modes if m["kind"] == "transverse" and m["n"] == 1]
r = [m["growth_rate"] for m in shear]
mean = sum(x["mean"] for x in r) / len(r)
err = math.sqrt(sum(x["stderr"] ** 2 for x in r)) / len(r)
g = st["domain"]["box"]
width = g["width"][0] / 0.3535533905932738
print("| %g | %d × %d | %.2f λ | %d | %s | %.4f ± %.4f | %.4f |" % (
    st["dynamics"]["time_step"], g["cells"][0], g["cells"][1], width, st["physics"]["particles"],
    ", ".join("%.4f ± %.4f" % (x["mean"], x["stderr"]) for x in r), mean, err, shear[0]["theory_growth_rate"]))
PY
}
echo "| Δs | cells | cell side | N | x1 u_y, y1 u_x rates | mean | theory |"
echo "|---|---|---|---|---|---|---|"
row base
row dt0.005 --set dynamics.time_step=0.005 --set 'run.equilibrate={ steps = 2000 }' --set 'run.sample={ steps = 5000 }' --set observe.every=50
row cells60 --set 'geometry.cells=[60, 60]' --set geometry.particles_per_cell=9
row cells27 --set 'geometry.cells=[27, 27]' --set geometry.particles_per_cell=44
# The time step again, with another seed.
row base-seed4 --set run.seed=4
row dt0.005-seed4 --set run.seed=4 --set dynamics.time_step=0.005 --set 'run.equilibrate={ steps = 2000 }' --set 'run.sample={ steps = 5000 }' --set observe.every=50
