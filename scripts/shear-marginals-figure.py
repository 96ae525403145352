"""The figure of scripts/shear-marginals.sh: the y (gradient) marginal of
the steady USF, c_y/sqrt(T), at two alphas, on a log axis against x^2/P
(so that the Gaussian of the same variance is a straight line), with
linear Grad's marginal and the Gram-Charlier form beside the data.

    python3 scripts/shear-marginals-figure.py A.csv B.csv FIGURE.svg

A.csv, B.csv: two runs' velocity_pdf.csv. Plain SVG, no plotting library.
"""

import csv
import math
import sys

W, H, L, R, T, B = 800, 430, 70, 290, 20, 50
colours = ["#1f77b4", "#d62728"]


def load(path):
    rows = [r for r in csv.DictReader(open(path)) if r["axis"] == "y"]
    pts = [(float(r["x"]), float(r["density"]), float(r["stderr"]), float(r["counts"])) for r in rows]
    # The variance from the histogram itself (its width-0.1 bins).
    var = sum(x * x * d * 0.1 for x, d, _, _ in pts) / sum(d * 0.1 for _, d, _, _ in pts)
    curves = {k: [(float(r["x"]), float(r[k])) for r in rows] for k in ["gaussian", "grad", "gram_charlier"]}
    return pts, var, curves


runs = [load(sys.argv[1]), load(sys.argv[2])]
labels = [f"alpha = {a}" for a in ["0.8", "0.5"]]
u1 = 25.0  # x^2 / P up to 25 (5 standard deviations)
y0, y1 = -5.0, 0.0  # log10 of density * sqrt(2 pi P)


def px(u):
    return L + u / u1 * (W - L - R)


def py(y):
    return H - B - (y - y0) / (y1 - y0) * (H - T - B)


svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">']
svg.append(f'<rect x="{L}" y="{T}" width="{W - L - R}" height="{H - T - B}" fill="none" stroke="black"/>')
for u in range(0, int(u1) + 1, 5):
    svg.append(f'<line x1="{px(u)}" y1="{H - B}" x2="{px(u)}" y2="{H - B + 5}" stroke="black"/>')
    svg.append(f'<text x="{px(u)}" y="{H - B + 18}" text-anchor="middle">{u}</text>')
for e in range(int(y0), int(y1) + 1):
    svg.append(f'<line x1="{L - 5}" y1="{py(e)}" x2="{L}" y2="{py(e)}" stroke="black"/>')
    svg.append(f'<text x="{L - 8}" y="{py(e) + 4}" text-anchor="end">10^{e}</text>')
svg.append(f'<text x="{(L + W - R) / 2}" y="{H - 12}" text-anchor="middle">c_y^2 / (P_yy T)</text>')
svg.append(
    f'<text x="16" y="{(T + H - B) / 2}" transform="rotate(-90 16 {(T + H - B) / 2})" '
    f'text-anchor="middle">density x sqrt(2 pi P_yy) (Gaussian: exp(-u/2))</text>'
)
# The Gaussian of the same variance: log10 e^{-u/2}.
u_end = min(u1, -2 * y0 * math.log(10))
svg.append(f'<line x1="{px(0)}" y1="{py(0)}" x2="{px(u_end)}" y2="{py(-u_end / 2 / math.log(10))}" stroke="gray" stroke-dasharray="5,4"/>')
for (pts, var, curves), colour, label in zip(runs, colours, labels):
    norm = math.sqrt(2 * math.pi * var)
    for key, dash in [("grad", "2,3"), ("gram_charlier", "8,3")]:
        path = []
        for x, f in curves[key]:
            u = x * x / var
            if x >= 0 and u <= u1 and f > 0:
                y = math.log10(f * norm)
                if y >= y0:
                    path.append(f"{px(u):.1f},{py(y):.1f}")
        if len(path) > 1:
            svg.append(f'<polyline points="{" ".join(path)}" fill="none" stroke="{colour}" stroke-dasharray="{dash}"/>')
    for x, d, e, c in pts:
        u = x * x / var
        if c < 20 or u > u1 or d <= 0:
            continue
        y = math.log10(d * norm)
        lo, hi = math.log10(max(d - e, d * 1e-3) * norm), math.log10((d + e) * norm)
        shape = "circle" if x >= 0 else "rect"
        if shape == "circle":
            svg.append(f'<circle cx="{px(u):.1f}" cy="{py(y):.1f}" r="2.2" fill="{colour}"/>')
        else:
            svg.append(f'<rect x="{px(u) - 2:.1f}" y="{py(y) - 2:.1f}" width="4" height="4" fill="none" stroke="{colour}"/>')
        svg.append(f'<line x1="{px(u):.1f}" y1="{py(hi):.1f}" x2="{px(u):.1f}" y2="{py(lo):.1f}" stroke="{colour}"/>')
legend = [
    ("gray", "5,4", "Gaussian of the same variance"),
    ("black", "2,3", "linear Grad (where positive)"),
    ("black", "8,3", "Gram-Charlier, measured K_y"),
]
x = W - R + 10
for k, (colour, dash, text) in enumerate(legend):
    y = T + 20 + 18 * k
    svg.append(f'<line x1="{x}" y1="{y}" x2="{x + 24}" y2="{y}" stroke="{colour}" stroke-dasharray="{dash}"/>')
    svg.append(f'<text x="{x + 28}" y="{y + 4}" font-size="10">{text}</text>')
for k, (colour, label) in enumerate(zip(colours, labels)):
    y = T + 90 + 18 * k
    svg.append(f'<circle cx="{x + 12}" cy="{y}" r="3" fill="{colour}"/>')
    svg.append(f'<text x="{x + 28}" y="{y + 4}" font-size="10">{label} (dots c_y &gt; 0, squares &lt; 0)</text>')
svg.append("</svg>")
open(sys.argv[3], "w").write("\n".join(svg) + "\n")
