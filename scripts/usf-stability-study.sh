#!/usr/bin/env bash
# The linear stability of USF against the sheared box (docs/method.md §13):
# the moment model's critical lengths (scripts/usf-stability.py) and, at
# alpha = 0.5, Lees-Edwards strips 0.8 x 0.8 across (4 x 4 cells of 0.2,
# 20 a cell) long along the vorticity direction z (L_z = 2, 3, 4, 5, 8, 20)
# and, as long as the longest, along the gradient y; each sheared at
# linear Grad's a* from T0 = 0.5 for t = 100, 4 trajectories. Prints per
# strip the density variance (1/N_c = 0.05 for independent particles),
# the longest density mode's power S (about 1 without correlations), the
# flow's energy share, the mean a* and the early growth rate of that mode's
# power, d ln S/dt (the model's 2 Re lambda); then the L_z = 8 strip's density
# profile n(z) (averaged over x and y, from its fields' VTK) at five times
# goes to OUT/shear-clusters.svg (late on the sheets are denser than the
# cells resolve: only the onset is the dilute gas's).
#
#   scripts/usf-stability-study.sh OUT [BINARY] [PYTHON]     # ~5 min on 2 cores
set -euo pipefail
out=${1:?usage: scripts/usf-stability-study.sh OUT [BINARY] [PYTHON]}
bin=${2:-target/release/granwgpu}
py=${3:-target/py/bin/python}
mkdir -p "$out"
"$py" scripts/usf-stability.py --alpha 0.9 0.7 0.5 | tee "$out/model.txt"
strip() { # tag cells lengths [fields_every]
  cat >"$out/$1.toml" <<TOML
version = 1
name = "usf-strip-$1"
[system]
alpha = 0.5
[geometry]
kind = "box"
cells = $2
lengths = $3
particles_per_cell = 20
[dynamics]
representation = "cooling"
time_step = 0.01
shear = { reduced_rate = 0.812 }
[run]
trajectories = 4
seed = 5
equilibrate = { steps = 0 }
sample = { steps = 10000 }
[observe]
every = 50
modes = 1
fields_every = ${4:-0}
TOML
  "$bin" run "$out/$1.toml" --quiet --out "$out/$1" >"$out/$1.log" 2>&1
  python3 - "$out/$1/summary.json" "$1" "$out/$1/grid.csv" <<'PY'
import csv, json, math, sys
r = json.load(open(sys.argv[1]))["results"]
obs = r["observables"]
e = lambda n, k=4: f"{obs[n]['mean']:.{k}f}±{obs[n]['stderr']:.{k}f}"
axis = "z" if "z" in sys.argv[2] else "y"
s = [m for m in r["grid_modes"] if m["mode"] == f"{axis}1" and m["field"] == "density"][0]
# The early growth d ln S/dt of the longest density mode (ensemble mean):
# a line through ln S from its first passage above `lo` to S_max/`hi`,
# for three windows (their spread is the fit's uncertainty).
series = [(float(x["time"]), float(x[f"{axis}1_density"])) for x in csv.DictReader(open(sys.argv[3]))]
smax = max(v for _, v in series)
def slope(lo, hi):
    pts, on = [], False
    for t, v in series:
        on = on or v > lo
        if on and v > smax / hi:
            break
        if on:
            pts.append((t, math.log(v)))
    if len(pts) < 3:
        return None
    mt, ml = sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts)
    return sum((p[0] - mt) * (p[1] - ml) for p in pts) / sum((p[0] - mt) ** 2 for p in pts)
rates = [x for x in (slope(5, 10), slope(3, 20), slope(10, 5)) if x is not None]
growth = f"{rates[0]:.3f} ({min(rates):.3f}-{max(rates):.3f})" if rates else "-"
print(f"{sys.argv[2]:8} density variance {e('density_variance')}  S_{axis}1 {s['power']['mean']:.3g}±{s['power']['stderr']:.2g}"
      f"  flow share {e('flow_energy_fraction')}  a* {e('reduced_shear_rate')}  d ln S/dt {growth}")
PY
}
for l in 2 3 4 5 8 20; do
  strip "z$l" "[4, 4, $((l * 5))]" "[0.8, 0.8, $l.0]" "$([ "$l" = 8 ] && echo 10 || echo 0)"
done
strip "y20" "[4, 100, 4]" "[0.8, 20.0, 0.8]"
# The model's growth of each strip's longest mode at the homogeneous strip's T.
t_s=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["results"]["observables"]["temperature"]["mean"])' "$out/z2/summary.json")
"$py" scripts/usf-stability.py --alpha 0.5 --rates 2,3,4,5,8,20 --temperature "$t_s"
python3 - "$out/z8/fields" "$out/shear-clusters.svg" <<'PY'
# n(z)/n, the density averaged over x and y, at five times (the snapshots
# nearest t = 0, 10, 15, 20 and the last).
import glob, re, sys
files = sorted(glob.glob(f"{sys.argv[1]}/fields_*.vti"))
at = lambda f: int(re.search(r"fields_(\d+)", f).group(1)) * 0.01
pick = [min(files, key=lambda f: abs(at(f) - t)) for t in (0, 10, 15, 20)] + [files[-1]]
curves = []
for f in pick:
    text = open(f).read()
    nx, ny, nz = (int(v) for v in re.search(r'WholeExtent="0 (\d+) 0 (\d+) 0 (\d+)', text).groups())
    dz = float(re.search(r'Spacing="[^ ]+ [^ ]+ ([^ "]+)', text).group(1))
    dens = [float(v) for v in re.search(r'Name="density"[^>]*>([^<]*)<', text).group(1).split()]
    prof = [sum(dens[k * nx * ny:(k + 1) * nx * ny]) / (nx * ny) for k in range(nz)]
    step = int(re.search(r"fields_(\d+)", f).group(1))
    curves.append((step, [(k + 0.5) * dz for k in range(nz)], prof))
w, h, m = 640, 400, 50
lz = curves[0][1][-1] + curves[0][1][0]
top = max(max(c[2]) for c in curves)
sx = lambda z: m + (w - 2 * m) * z / lz
sy = lambda n: h - m - (h - 2 * m) * n / top
colours = ["#999999", "#1b9e77", "#d95f02", "#7570b3", "#e7298a"]
svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
       f'<rect width="{w}" height="{h}" fill="white"/>',
       f'<line x1="{m}" y1="{h-m}" x2="{w-m}" y2="{h-m}" stroke="black"/>',
       f'<line x1="{m}" y1="{m}" x2="{m}" y2="{h-m}" stroke="black"/>',
       f'<line x1="{m}" y1="{sy(1.0):.1f}" x2="{w-m}" y2="{sy(1.0):.1f}" stroke="black" stroke-dasharray="3,3"/>',
       f'<text x="{w/2}" y="{h-12}" text-anchor="middle">z, the vorticity direction (L_z = {lz:g} = 36 mean free paths)</text>',
       f'<text x="12" y="{m-20}">density n(z)/n (peak {top:.1f}; dashed: 1) in a Lees-Edwards strip at alpha = 0.5</text>']
for k, ((step, zs, prof), col) in enumerate(zip(curves, colours)):
    pts = " ".join(f"{sx(z):.1f},{sy(n):.1f}" for z, n in zip(zs, prof))
    svg.append(f'<polyline fill="none" stroke="{col}" stroke-width="1.5" points="{pts}"/>')
    svg.append(f'<text x="{w-m-80}" y="{m + 16 * k}" fill="{col}">t = {step * 0.01:g}</text>')
svg.append("</svg>")
open(sys.argv[2], "w").write("\n".join(svg))
print(f"wrote {sys.argv[2]}")
PY
