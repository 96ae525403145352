#!/usr/bin/env bash
# <eps> and N sigma_E^2 of a cube and of a column of the same N and L/L_c,
# each against a homogeneous reference of that N (alpha = 0.9, cells of
# about 0.2, 5 particles per cell in the cube, 8 trajectories, 60 time
# units sampled), beside the box theory's three sums (docs/method.md §10).
#   scripts/box-epsilon-study.sh OUT [L/L_c ...]     (default 0.70 0.80 0.88; ~10 min on 2 cores)
# and, with the Python package and matplotlib, the figure OUT/epsilon.png
# (scripts/box-epsilon-figure.py).
set -euo pipefail
out=$1; shift
sizes=${*:-0.70 0.80 0.88}
bin=${GRANWGPU:-target/release/granwgpu}
mkdir -p "$out"
for f in $sizes; do
  python3 - "$out" "$f" <<'PY'
import math, sys
out, fs = sys.argv[1], sys.argv[2]
f = float(fs)
lc = 5.695081   # first-Sonine L_c at alpha = 0.9
L = round(f * lc, 4); n = math.ceil(L / 0.2); N = n**3 * 5
common = "[dynamics]\nrepresentation = \"steady\"\ntime_step = 0.01\n[run]\ntrajectories = 8\ncheckpoint_seconds = 0\nsample = { time = 60.0 }\n"
geo = {
  "cube": f"kind = \"box\"\ncells = [{n}, {n}, {n}]\nlengths = [{L}, {L}, {L}]\nparticles_per_cell = 5",
  "column": f"kind = \"box\"\ncells = [{n}, 1, 1]\nlengths = [{L}, 1.0, 1.0]\nparticles = {N}",
  "hom": f"kind = \"homogeneous\"\nparticles = {N}",
}
for name, g in geo.items():
    eq = "10.0" if name == "hom" else "20.0"
    seed = 22 if name == "hom" else 21
    text = f"version = 1\nname = \"{name}-{fs}\"\n[system]\nalpha = 0.9\n[geometry]\n{g}\n{common}seed = {seed}\nequilibrate = {{ time = {eq} }}\n[observe]\nevery = 20\nmoments = false\n"
    open(f"{out}/{name}-{fs}.toml", "w").write(text)
PY
  for g in hom cube column; do
    [ -e "$out/o-$g-$f/summary.json" ] || "$bin" run "$out/$g-$f.toml" --out "$out/o-$g-$f" --quiet > "$out/$g-$f.txt" 2>&1
  done
done
python3 - "$out" "$bin" $sizes <<'PY'
import json, math, subprocess, sys
out, bin = sys.argv[1], sys.argv[2]
for f in sys.argv[3:]:
    h = json.load(open(f"{out}/o-hom-{f}/summary.json"))["results"]["observables"]
    eh, ehe = h["energy_per_particle"]["mean"], h["energy_per_particle"]["stderr"]
    for geo in ["cube", "column"]:
        r = json.load(open(f"{out}/o-{geo}-{f}/summary.json"))
        o = r["results"]["observables"]; e, ee = o["energy_per_particle"]["mean"], o["energy_per_particle"]["stderr"]
        eps = e / eh - 1; err = math.sqrt((ee / eh) ** 2 + (e * ehe / eh**2) ** 2)
        st = r["setup"]; g = st["domain"]["box"]; N = st["physics"]["particles"]
        th = json.loads(subprocess.run([bin, "theory", "--alpha", "0.9", "--box", ",".join(map(str, g["length"])), "--cells", ",".join(map(str, g["cells"])), "--particles", str(N), "--json"], capture_output=True, text=True, check=True).stdout)[0]
        ns, hs = o["n_sigma_e2"], h["n_sigma_e2"]
        print(f"{geo:6} L/L_c = {f}, N = {N}: eps = {eps:.2e} +- {err:.1e} (theory: pole {th['epsilon_critical']:.2e}, k lambda <= 1 {th['epsilon']:.2e}, lattice {th['epsilon_lattice']:.2e}); "
              f"N sigma_E^2 = {ns['mean']:.3f} +- {ns['stderr']:.3f} (homogeneous {hs['mean']:.3f} +- {hs['stderr']:.3f})")
PY
# The figure, where the Python package and matplotlib are installed.
if python3 -c "import granwgpu, matplotlib" 2>/dev/null; then
  GRANWGPU="$bin" python3 "$(dirname "$0")/box-epsilon-figure.py" "$out" > /dev/null && echo "wrote $out/epsilon.png"
fi
