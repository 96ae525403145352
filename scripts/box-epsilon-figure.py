"""The figure of scripts/box-epsilon-study.sh: <eps> and N sigma_E^2 of the
cube and of the column of the same N against L/L_c, each against its
homogeneous reference, beside the box theory's sums (docs/method.md §10:
the pole over the k_min shear modes, every mode with k lambda <= 1, every
mode the grid resolves), computed for the study's N(L) by
`granwgpu.theory.box` (what `granwgpu theory --box` prints).

    python scripts/box-epsilon-figure.py OUT [FIGURE]     (FIGURE default OUT/epsilon)

Needs the granwgpu package (pip install ./python) and matplotlib; writes
FIGURE.png and FIGURE.svg and prints the table it plots.
"""

import math
import sys
from pathlib import Path

import numpy as np

import granwgpu
from granwgpu import theory

out = Path(sys.argv[1])
stem = Path(sys.argv[2]) if len(sys.argv) > 2 else out / "epsilon"
LC = 5.695097962016520  # first-Sonine L_c at alpha = 0.9 (granwgpu theory)


def box_theory(lengths, cells, particles):
    return theory.box(lengths, cells=cells, particles=particles, alpha=0.9)[0]


def study_geometry(f):
    """The study's cube side, cells per axis and N at L/L_c = f."""
    length = round(f * 5.695081, 4)
    n = math.ceil(length / 0.2)
    return length, n, 5 * n**3


rows = []
sizes = sorted({p.name.split("-", 2)[2] for p in out.glob("o-hom-*")}, key=float)
for f in sizes:
    h = granwgpu.Results.load(out / f"o-hom-{f}").observables
    eh, ehe = h["energy_per_particle"]
    for geo in ["cube", "column"]:
        r = granwgpu.Results.load(out / f"o-{geo}-{f}")
        e, ee = r.observables["energy_per_particle"]
        box = r.setup["domain"]["box"]
        n_particles = r.setup["physics"]["particles"]
        th = box_theory(box["length"], box["cells"], n_particles)
        rows.append(
            {
                "geometry": geo,
                "L/L_c": box["length"][0] / LC,
                "N": n_particles,
                "eps": e / eh - 1,
                "eps_err": math.hypot(ee / eh, e * ehe / eh**2),
                "n_sigma": r.observables["n_sigma_e2"],
                "n_sigma_hom": h["n_sigma_e2"],
                "pole": th["epsilon_critical"],
                "cut": th["epsilon"],
                "lattice": th["epsilon_lattice"],
                "n_var_pole": n_particles * th["sigma2_critical"],
            }
        )

for r in rows:
    print(
        f"{r['geometry']:6} L/L_c = {r['L/L_c']:.3f}, N = {r['N']}: eps = {r['eps']:.2e} +- {r['eps_err']:.1e} "
        f"(pole {r['pole']:.2e}, k lambda <= 1 {r['cut']:.2e}, lattice {r['lattice']:.2e}); "
        f"N sigma_E^2 = {r['n_sigma'][0]:.3f} +- {r['n_sigma'][1]:.3f} (homogeneous {r['n_sigma_hom'][0]:.3f})"
    )

# The theory's lines for the study's N(L) (a cube of 5 per cell in cells of
# about 0.2; the column [n, 1, 1] of the same N).
grid = np.linspace(0.6, 0.97, 24)
cube_lines, column_pole = [], []
for f in grid:
    length, n, big_n = study_geometry(f)
    c = box_theory([length] * 3, [n] * 3, big_n)
    cube_lines.append((c["epsilon_critical"], c["epsilon"], c["epsilon_lattice"]))
    column_pole.append(box_theory([length, 1.0, 1.0], [n, 1, 1], big_n)["epsilon_critical"])
cube_lines = np.array(cube_lines)

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
for geo, colour, dx in [("cube", "C0", -0.004), ("column", "C3", 0.0)]:
    pts = [r for r in rows if r["geometry"] == geo]
    x = [r["L/L_c"] for r in pts]
    a.errorbar(x, [r["eps"] for r in pts], [r["eps_err"] for r in pts], fmt="o", color=colour, capsize=3,
               label=f"{geo}, measured")
    b.errorbar([v + dx for v in x], [r["n_sigma"][0] for r in pts], [r["n_sigma"][1] for r in pts], fmt="o", color=colour,
               capsize=3, label=f"{geo}")
hom = [r for r in rows if r["geometry"] == "cube"]
b.errorbar([r["L/L_c"] + 0.004 for r in hom], [r["n_sigma_hom"][0] for r in hom], [r["n_sigma_hom"][1] for r in hom],
           fmt="s", color="0.4", capsize=3, label="homogeneous, same N")
a.plot(grid, cube_lines[:, 0], "C0:", label="cube: pole (k_min modes)")
a.plot(grid, cube_lines[:, 1], "C0--", label="cube: modes with kλ ≤ 1")
a.plot(grid, cube_lines[:, 2], "C0-", label="cube: every resolved mode")
a.plot(grid, column_pole, "C3:", label="column: pole")
a.axhline(0, color="k", lw=0.5)
a.set_xlabel("L / L_c")
a.set_ylabel("⟨ε⟩ = E / E_h(N) − 1")
a.set_title("α = 0.9: energy excess of a cube and a column of the same N")
a.legend(fontsize=8, loc="center left")
b.set_xlabel("L / L_c")
b.set_ylabel("N σ_E²")
b.set_title("energy fluctuations (the pole adds ≤ 0.005)")
b.legend(fontsize=8)
fig.tight_layout()
for ext in ["png", "svg"]:
    fig.savefig(f"{stem}.{ext}", dpi=120)
print(f"wrote {stem}.png and {stem}.svg")
