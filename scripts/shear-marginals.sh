#!/usr/bin/env bash
# The velocity marginals of the steady USF (docs/method.md §13): the
# histograms of c_a/sqrt(T) per axis (observe.velocity_pdf) at alpha =
# 0.9, 0.8, 0.5 (spheres) and 0.7 (disks), each started at linear Grad's a*,
# and at alpha = 0.5 the time-step and N dependence. Prints per run and
# axis <x^2>, K, the tail share P(|x| > 3) measured and from the Gaussian
# of the same variance, linear Grad's marginal and the Gram-Charlier form
# with the measured K, and the chi2 per bin against each; then draws the
# y marginals at alpha = 0.8 and 0.5 over the Gaussian (docs/shear-marginals.svg).
#
#   scripts/shear-marginals.sh OUT [BINARY]     # ~1 min on 2 cores
set -euo pipefail
out=${1:?usage: scripts/shear-marginals.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
mkdir -p "$out"
row() {
  local tag=$1; shift
  "$bin" run scenes/shear-homogeneous.toml --quiet --out "$out/$tag" --set observe.velocity_pdf=true "$@" >"$out/$tag.log" 2>&1
  python3 - "$out/$tag/summary.json" "$tag" <<'PY'
import json, sys
v = json.load(open(sys.argv[1]))["results"]["velocity_pdf"]
e = lambda o, k=4: f"{o['mean']:.{k}f}±{o['stderr']:.{k}f}"
for m in v["axes"]:
    print(f"{sys.argv[2]:14} {m['axis']} {e(m['variance'])} {e(m['cumulant'])} tail {e(m['tail'], 5)}"
          f" {m['tail_gaussian']:.5f} {m['tail_grad']:.5f} {m['tail_gram_charlier']:.5f}"
          f" chi2 {m['gaussian_distance']['chi2_per_dof']:.1f} {m['grad_distance']['chi2_per_dof']:.1f}"
          f" {m['gram_charlier_distance']['chi2_per_dof']:.1f} ({m['gaussian_distance']['dof']} bins)")
PY
}
grad() { "$bin" theory --shear --alpha "$1" --dimension "$2" --json | python3 -c 'import json,sys; print(json.load(sys.stdin)[0]["reduced_rate"])'; }
echo "run            axis <x^2> K tail(measured Gaussian Grad Gram-Charlier) chi2(Gaussian Grad Gram-Charlier)"
for a in 0.9 0.8 0.5; do
  row "a$a" --set system.alpha=$a --set "dynamics.shear={reduced_rate=$(grad $a 3)}"
done
row "disks-a0.7" --set system.dimension=2 --set system.alpha=0.7 --set "dynamics.shear={reduced_rate=$(grad 0.7 2)}"
r=$(grad 0.5 3)
for dt in 0.005 0.02; do
  row "a0.5-dt$dt" --set system.alpha=0.5 --set "dynamics.shear={reduced_rate=$r}" --set dynamics.time_step=$dt
done
for n in 500 8000; do
  row "a0.5-N$n" --set system.alpha=0.5 --set "dynamics.shear={reduced_rate=$r}" --set geometry.particles=$n
done
python3 scripts/shear-marginals-figure.py "$out/a0.8/velocity_pdf.csv" "$out/a0.5/velocity_pdf.csv" "$out/shear-marginals.svg"
echo "wrote $out/shear-marginals.svg"
