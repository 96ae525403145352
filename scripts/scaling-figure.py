"""The figure of scripts/scaling-sweep.sh: particle-steps/s against N (per
trajectory) for the box and the column, one and two threads, on log axes,
with the last-level cache's edge (where a trajectory's state outgrows it)
and the traffic model's roofline for the box (the probe's bandwidth over
the model's bytes per particle-step).

    python3 scripts/scaling-figure.py SWEEP.csv FIGURE.svg LLC_BYTES ROOF_1 ROOF_2

ROOF_1, ROOF_2: the box's roofline in particle-steps/s on one and two
threads (probe bandwidth / modelled bytes, `granwgpu bench --roofline`).
Plain SVG, no plotting library needed.
"""

import csv
import math
import sys

rows = list(csv.DictReader(open(sys.argv[1])))
out, llc = sys.argv[2], float(sys.argv[3])
roofs = [float(sys.argv[4]), float(sys.argv[5])]
W, H, L, R, T, B = 640, 420, 70, 150, 20, 50
xs = [math.log10(float(r["particles"])) for r in rows]
ys = [math.log10(float(r["particle_steps_per_second"])) for r in rows] + [math.log10(v) for v in roofs]
x0, x1 = math.floor(min(xs)), math.ceil(max(xs))
y0, y1 = math.floor(min(ys) * 2) / 2, math.ceil(max(ys) * 2) / 2


def px(x):
    return L + (x - x0) / (x1 - x0) * (W - L - R)


def py(y):
    return H - B - (y - y0) / (y1 - y0) * (H - T - B)


svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">']
svg.append(f'<rect x="{L}" y="{T}" width="{W - L - R}" height="{H - T - B}" fill="none" stroke="black"/>')
for e in range(x0, x1 + 1):
    svg.append(f'<line x1="{px(e)}" y1="{H - B}" x2="{px(e)}" y2="{H - B + 5}" stroke="black"/>')
    svg.append(f'<text x="{px(e)}" y="{H - B + 18}" text-anchor="middle">10^{e}</text>')
e = y0
while e <= y1 + 1e-9:
    svg.append(f'<line x1="{L - 5}" y1="{py(e)}" x2="{L}" y2="{py(e)}" stroke="black"/>')
    label = f"10^{e:g}" if float(e).is_integer() else ""
    svg.append(f'<text x="{L - 8}" y="{py(e) + 4}" text-anchor="end">{label}</text>')
    e += 0.5
svg.append(f'<text x="{(L + W - R) / 2}" y="{H - 12}" text-anchor="middle">particles per trajectory N</text>')
svg.append(
    f'<text x="16" y="{(T + H - B) / 2}" transform="rotate(-90 16 {(T + H - B) / 2})" text-anchor="middle">particle-steps/s</text>'
)
colours = {("box3d", "1"): "#1f77b4", ("box3d", "2"): "#6baed6", ("column", "1"): "#d62728", ("column", "2"): "#fc9272"}
legend_y = T + 10
for (w, th), colour in colours.items():
    pts = sorted((float(r["particles"]), float(r["particle_steps_per_second"])) for r in rows if r["workload"] == w and r["threads"] == th)
    if not pts:
        continue
    path = " ".join(f"{px(math.log10(n)):.1f},{py(math.log10(v)):.1f}" for n, v in pts)
    svg.append(f'<polyline points="{path}" fill="none" stroke="{colour}" stroke-width="2"/>')
    for n, v in pts:
        svg.append(f'<circle cx="{px(math.log10(n)):.1f}" cy="{py(math.log10(v)):.1f}" r="3" fill="{colour}"/>')
    svg.append(f'<line x1="{W - R + 10}" y1="{legend_y}" x2="{W - R + 30}" y2="{legend_y}" stroke="{colour}" stroke-width="2"/>')
    svg.append(f'<text x="{W - R + 35}" y="{legend_y + 4}">{w}, {th} thread{"s" if th == "2" else ""}</text>')
    legend_y += 18
for th, roof in zip(["1", "2"], roofs):
    y = py(math.log10(roof))
    svg.append(f'<line x1="{L}" y1="{y:.1f}" x2="{W - R}" y2="{y:.1f}" stroke="{colours[("box3d", th)]}" stroke-dasharray="6,4"/>')
    svg.append(f'<text x="{W - R + 4}" y="{y + 4:.1f}" font-size="10">box roofline, {th}</text>')
# The cache's edge: the box's state (about 100 B per particle) equals the last-level cache.
edge = math.log10(llc / 100.0)
if x0 <= edge <= x1:
    svg.append(f'<line x1="{px(edge):.1f}" y1="{T}" x2="{px(edge):.1f}" y2="{H - B}" stroke="gray" stroke-dasharray="2,3"/>')
    svg.append(f'<text x="{px(edge) + 4:.1f}" y="{H - B - 8}" fill="gray" font-size="10">box state = last-level cache</text>')
svg.append("</svg>")
open(out, "w").write("\n".join(svg) + "\n")
for r in rows:
    print(r["workload"], r["threads"], r["particles"], r["particle_steps_per_second"], r["peak_rss_kib"])
