#!/usr/bin/env bash
# The Lees–Edwards box validation of docs/method.md §13.
#  A. A box too small for the instability against the one-cell steady
#     state: alpha = 0.9, 0.7, 0.5 in a cube of side 0.8 (4^3 cells of 0.2,
#     20 a cell, N = 1280), and at alpha = 0.7 the cell size (2^3 cells of
#     160 and 6^3 of 6: N = 1280 and 1296) and time step (0.005, 0.02)
#     dependence; 8 trajectories each. One row per run:
#     a*, eta*, P*_xx, P*_yy, P*_zz, P*_xy, zeta/nu0, the balance and the
#     flow's energy share (1/N_c = 0.05 for independent particles).
#  B. The instability: quasi-2D strips at alpha = 0.5, 4 cells of 0.2
#     across, L long along y (the velocity gradient) for L = 2, 5, 10,
#     20, 40, 80, and L = 80 along x (the flow), each run for t = 200 from the
#     homogeneous state: the flow's energy share late in the run (mean
#     over t > 100) and its largest, and the density variance. The longest
#     y strip's mean flow profile u_x(y) (from its fields' VTK) at five
#     times goes to OUT/shear-bands.svg.
#
#   scripts/shear-box-study.sh OUT [BINARY]     # ~6 min on 2 cores
set -euo pipefail
out=${1:?usage: scripts/shear-box-study.sh OUT [BINARY]}
bin=${2:-target/release/granwgpu}
mkdir -p "$out"
grad() { "$bin" theory --shear --alpha "$1" --json | python3 -c 'import json,sys; print(json.load(sys.stdin)[0]["reduced_rate"])'; }
scene() { # alpha cells lengths trajectories equilibrate sample fields_every [per-cell]
  cat <<TOML
version = 1
name = "shear-box-study"
[system]
alpha = $1
[geometry]
kind = "box"
cells = $2
lengths = $3
particles_per_cell = ${8:-20}
[dynamics]
representation = "cooling"
time_step = DT
shear = { reduced_rate = $(grad "$1") }
[run]
trajectories = $4
seed = 5
equilibrate = $5
sample = $6
[observe]
every = 50
fields_every = $7
TOML
}
names=(reduced_shear_rate reduced_viscosity pressure_xx pressure_yy pressure_zz pressure_xy shear_cooling_rate shear_energy_balance flow_energy_fraction)
row() { # tag scene-text dt
  local tag=$1 text=$2 dt=$3
  echo "${text//DT/$dt}" >"$out/$tag.toml"
  "$bin" run "$out/$tag.toml" --quiet --out "$out/$tag" >"$out/$tag.log" 2>&1
  python3 - "$out/$tag/summary.json" "$tag" "${names[@]}" <<'PY'
import json, sys
obs = json.load(open(sys.argv[1]))["results"]["observables"]
cells = []
for n in sys.argv[3:]:
    o = obs.get(n)
    cells.append("-" if o is None else f"{o['mean']:.4f}±{o['stderr']:.4f}")
print(sys.argv[2].ljust(16), " ".join(c.rjust(16) for c in cells))
PY
}
echo "A. run           ${names[*]}"
small="{ collisions_per_particle = 50 }"
long="{ collisions_per_particle = 300 }"
for a in 0.9 0.7 0.5; do
  row "box-a$a" "$(scene $a '[4, 4, 4]' '[0.8, 0.8, 0.8]' 8 "$small" "$long" 0)" 0.01
done
row "box-a0.7-2cells" "$(scene 0.7 '[2, 2, 2]' '[0.8, 0.8, 0.8]' 8 "$small" "$long" 0 160)" 0.01
row "box-a0.7-6cells" "$(scene 0.7 '[6, 6, 6]' '[0.8, 0.8, 0.8]' 8 "$small" "$long" 0 6)" 0.01
for dt in 0.005 0.02; do
  row "box-a0.7-dt$dt" "$(scene 0.7 '[4, 4, 4]' '[0.8, 0.8, 0.8]' 8 "$small" "$long" 0)" $dt
done
echo "B. strip          L/lambda  flow share (t > 100)  largest  density variance  a*"
strip() { # tag cells lengths length
  local tag=$1
  local text
  text=$(scene 0.5 "$2" "$3" 2 "{ steps = 0 }" "{ steps = 20000 }" 40)
  echo "${text//DT/0.01}" >"$out/$tag.toml"
  "$bin" run "$out/$tag.toml" --quiet --out "$out/$tag" >"$out/$tag.log" 2>&1
  python3 - "$out/$tag" "$tag" "$4" <<'PY'
import csv, json, sys, math
d, tag, length = sys.argv[1], sys.argv[2], float(sys.argv[3])
rows = list(csv.DictReader(open(f"{d}/grid.csv")))
late = [float(r["flow_fraction"]) for r in rows if float(r["time"]) > 100]
allf = [float(r["flow_fraction"]) for r in rows]
obs = json.load(open(f"{d}/summary.json"))["results"]["observables"]
lam = 1 / (math.sqrt(2) * math.pi)
dv, a = obs["density_variance"], obs["reduced_shear_rate"]
print(f"{tag:<18} {length / lam:6.0f}  {sum(late) / len(late):10.4f}  {max(allf):16.4f}  "
      f"{dv['mean']:.4f}±{dv['stderr']:.4f}  {a['mean']:.4f}±{a['stderr']:.4f}")
PY
}
for l in 2 5 10 20 40 80; do
  strip "strip-y$l" "[4, $((l * 5)), 1]" "[0.8, $l.0, 0.2]" $l
done
strip "strip-x80" "[400, 4, 1]" "[80.0, 0.8, 0.2]" 80
python3 - "$out/strip-y80/fields" "$out/shear-bands.svg" <<'PY'
# u_x(y), the flow relative to a y, averaged along x, at five times.
import glob, re, sys
files = sorted(glob.glob(f"{sys.argv[1]}/fields_*.vti"))
pick = [files[int(k * (len(files) - 1) / 4)] for k in range(5)]
curves = []
for f in pick:
    text = open(f).read()
    nx, ny = (int(v) for v in re.search(r'WholeExtent="0 (\d+) 0 (\d+)', text).groups())
    dy = float(re.search(r'Spacing="[^ ]+ ([^ ]+)', text).group(1))
    flow = re.search(r'Name="flow"[^>]*>([^<]*)<', text).group(1).split()
    ux = [float(v) for v in flow[0::3]]
    prof = [sum(ux[j * nx:(j + 1) * nx]) / nx for j in range(ny)]
    step = int(re.search(r"fields_(\d+)", f).group(1))
    curves.append((step, [(j + 0.5) * dy for j in range(ny)], prof))
w, h, m = 640, 400, 50
ly = curves[0][1][-1] + curves[0][1][0]
top = max(max(abs(v) for v in c[2]) for c in curves) or 1.0
sx = lambda y: m + (w - 2 * m) * y / ly
sy = lambda u: h / 2 - (h / 2 - m) * u / top
colours = ["#999999", "#1b9e77", "#d95f02", "#7570b3", "#e7298a"]
svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
       f'<rect width="{w}" height="{h}" fill="white"/>',
       f'<line x1="{m}" y1="{h/2}" x2="{w-m}" y2="{h/2}" stroke="black"/>',
       f'<line x1="{m}" y1="{m}" x2="{m}" y2="{h-m}" stroke="black"/>',
       f'<text x="{w/2}" y="{h-12}" text-anchor="middle">y (L_y = {ly:g})</text>',
       f'<text x="12" y="{m-20}">u_x − a(y − L_y/2), peak {top:.3f}; Lees–Edwards strip at alpha = 0.5</text>']
for (step, ys, prof), col in zip(curves, colours):
    pts = " ".join(f"{sx(y):.1f},{sy(u):.1f}" for y, u in zip(ys, prof))
    svg.append(f'<polyline fill="none" stroke="{col}" stroke-width="1.5" points="{pts}"/>')
    svg.append(f'<text x="{w-m-80}" y="{m + 16 * curves.index((step, ys, prof))}" fill="{col}">t = {step * 0.01:g}</text>')
svg.append("</svg>")
open(sys.argv[2], "w").write("\n".join(svg))
print(f"wrote {sys.argv[2]}")
PY
