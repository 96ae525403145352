#!/usr/bin/env bash
# The uniform-shear validation table of docs/method.md §13: the steady USF
# at alpha = 0.95, 0.9, 0.8, 0.7, 0.5 (spheres; 0.9 and 0.7 disks), each
# started at linear Grad's steady a* (so near its steady temperature), and
# at alpha = 0.8 the time-step and N dependence. Prints one row per run:
# a*, eta*, P*_xx, P*_yy, P*_zz, P*_xy, zeta/nu0, the energy balance, a2
# and the marginals' cumulants K_x, K_y, K_z,
# each mean +- error (jackknife over the trajectories).
#
#   scripts/shear-validation.sh OUT [BINARY]     # ~3 min on 2 cores
set -euo pipefail
out=${1:?usage: scripts/shear-validation.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
mkdir -p "$out"
names=(reduced_shear_rate reduced_viscosity pressure_xx pressure_yy pressure_zz pressure_xy shear_cooling_rate shear_energy_balance a2 cumulant_x cumulant_y cumulant_z)
row() {
  local tag=$1; shift
  "$bin" run scenes/shear-homogeneous.toml --quiet --out "$out/$tag" "$@" >"$out/$tag.log" 2>&1
  python3 - "$out/$tag/summary.json" "$tag" "${names[@]}" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
obs = s["results"]["observables"]
cells = []
for n in sys.argv[3:]:
    o = obs.get(n)
    cells.append("-" if o is None else f"{o['mean']:.4f}±{o['stderr']:.4f}")
print(sys.argv[2].ljust(22), " ".join(c.rjust(16) for c in cells))
PY
}
grad() { "$bin" theory --shear --alpha "$1" --dimension "$2" --json | python3 -c 'import json,sys; print(json.load(sys.stdin)[0]["reduced_rate"])'; }
echo "run                    ${names[*]}"
for a in 0.95 0.9 0.8 0.7 0.5; do
  row "a$a" --set system.alpha=$a --set "dynamics.shear={reduced_rate=$(grad $a 3)}"
done
for a in 0.9 0.7; do
  row "disks-a$a" --set system.dimension=2 --set system.alpha=$a --set "dynamics.shear={reduced_rate=$(grad $a 2)}"
done
r=$(grad 0.8 3)
for dt in 0.005 0.02 0.04; do
  row "a0.8-dt$dt" --set system.alpha=0.8 --set "dynamics.shear={reduced_rate=$r}" --set dynamics.time_step=$dt
done
for n in 500 8000; do
  row "a0.8-N$n" --set system.alpha=0.8 --set "dynamics.shear={reduced_rate=$r}" --set geometry.particles=$n
done
