"""The linear stability of uniform shear flow in a moment model
(docs/method.md §13, "The linear stability of USF").

The model: the exact balance equations of the density n, the flow u, the
pressure tensor P_ij and the third moments Q_ijk of a gas of spheres
(m = 1), closed by the anisotropic Gaussian fourth moment
R_ijkl = (P_ij P_kl + P_ik P_jl + P_il P_jk)/n, with linear Grad's
collisional moment of P, -nu0 [beta (P_ij - p delta_ij) + zeta* p delta_ij],
and a single relaxation -nu0 nu_kappa* Q_ijk of the third moments (the
first-Sonine heat-flux frequency, which gives the elastic Prandtl number
2/3). Linearised about the homogeneous USF (u_x = a y, linear Grad's steady
stresses) for perturbations exp(i k e.r + lambda t) with e in the y-z plane
(perturbations with k_x != 0 are tilted by the shear and are not normal
modes), over the symmetric components (1 + 3 + 6 + 10 = 20 unknowns).

    target/py/bin/python scripts/usf-stability.py [--alpha A ...] [--json]
    target/py/bin/python scripts/usf-stability.py --alpha A --rates L,L,... --temperature T

The second form prints, for a box of lengths L (in l0) along z and along y,
the model's 2 Re lambda of its longest mode k = 2 pi/L at the gas's
temperature T (nu0 = (16/5) sqrt(pi T)): the growth rate of that density
mode's power, what scripts/usf-stability-study.sh measures.

Prints, per alpha, the largest growth rate over wavenumbers along the
gradient (y) and the vorticity direction (z), the critical wavelength
L_c = 2 pi / k_c where it crosses zero, in mean free paths
lambda = 1/(sqrt(2) pi n sigma^2) and in l0 = 1/(n sigma^2), and the fastest
mode's make-up. Checks first that the elastic limit gives the Navier-Stokes
modes of the model (shear nu k^2 with nu = p/(n nu0), heat (2/5)(kappa/n) k^2
with kappa = (15/4) p/nu0, sound sqrt(5T/3)).
"""

import itertools
import json
import math
import sys

import numpy as np

PI = math.pi


def grad_state(alpha):
    """Linear Grad's steady USF of spheres at alpha (docs/method.md §13)."""
    zeta = 5.0 * (1.0 - alpha**2) / 12.0
    beta = (3.0 - alpha) * (1.0 + alpha) / 4.0
    nu_kappa = (1.0 + alpha) / 3.0 * (1.0 + 33.0 * (1.0 - alpha) / 16.0)
    if alpha < 1.0:
        astar = beta * math.sqrt(3.0 * zeta / (2.0 * (beta - zeta)))
    else:
        astar = 0.0
    pyy = 1.0 - zeta / beta
    pxy = -astar * pyy / beta
    pxx = 3.0 - 2.0 * pyy
    return dict(zeta=zeta, beta=beta, nu_kappa=nu_kappa, astar=astar, pxx=pxx, pyy=pyy, pxy=pxy)


# The unknowns: n, u (3), P (3x3), Q (3x3x3) as one flat vector of 40.
def unpack(x):
    return x[0], x[1:4], x[4:13].reshape(3, 3), x[13:40].reshape(3, 3, 3)


def pack(n, u, p, q):
    return np.concatenate([[n], u, p.ravel(), q.ravel()])


def rhs(x, g, model):
    """d/dt of the unknowns x given their gradients g[l] (l = x, y, z)."""
    n, u, P, Q = unpack(x)
    Gn = np.array([unpack(g[l])[0] for l in range(3)])
    Gu = np.array([unpack(g[l])[1] for l in range(3)])  # Gu[l, i] = d_l u_i
    GP = np.array([unpack(g[l])[2] for l in range(3)])  # GP[l, i, j]
    GQ = np.array([unpack(g[l])[3] for l in range(3)])
    d = np.eye(3)
    T = np.trace(P) / (3.0 * n)
    p = n * T
    nu0 = model["c_nu"] * n * np.sqrt(T)
    div = np.trace(Gu)
    dn = -(u @ Gn) - n * div
    du = -(u @ Gu) - np.einsum("lli->i", GP) / n
    C2 = -nu0 * (model["beta"] * (P - p * d) + model["zeta"] * p * d)
    dP = (
        -np.einsum("l,lij->ij", u, GP)
        - P * div
        - np.einsum("il,lj->ij", P, Gu)
        - np.einsum("jl,li->ij", P, Gu)
        - np.einsum("lijl->ij", GQ)
        + C2
    )
    # d_l R_ijkl with R_ijkl = (P_ij P_kl + P_ik P_jl + P_il P_jk)/n.
    # The product rule for each pairing (ij)(kl), (ik)(jl), (il)(jk).
    dR = (
        np.einsum("lij,kl->ijk", GP, P) + np.einsum("ij,lkl->ijk", P, GP)
        + np.einsum("lik,jl->ijk", GP, P) + np.einsum("ik,ljl->ijk", P, GP)
        + np.einsum("lil,jk->ijk", GP, P) + np.einsum("il,ljk->ijk", P, GP)
    ) / n - (
        np.einsum("ij,kl,l->ijk", P, P, Gn) + np.einsum("ik,jl,l->ijk", P, P, Gn) + np.einsum("il,jk,l->ijk", P, P, Gn)
    ) / n**2
    divP = np.einsum("lli->i", GP)  # d_l P_li
    dQ = (
        -np.einsum("l,lijk->ijk", u, GQ)
        - Q * div
        - np.einsum("ljk,li->ijk", Q, Gu)
        - np.einsum("ilk,lj->ijk", Q, Gu)
        - np.einsum("ijl,lk->ijk", Q, Gu)
        - dR
        + (np.einsum("ij,k->ijk", P, divP) + np.einsum("ik,j->ijk", P, divP) + np.einsum("jk,i->ijk", P, divP)) / n
        - nu0 * model["nu_kappa"] * Q
    )
    return pack(dn, du, dP, dQ)


def symmetric_basis():
    """Columns: an orthonormal basis of the symmetric unknowns (20 of 40)."""
    cols = []

    def unit(k):
        v = np.zeros(40)
        v[k] = 1.0
        return v

    for k in range(4):
        cols.append(unit(k))
    for i, j in itertools.combinations_with_replacement(range(3), 2):
        v = np.zeros(40)
        for a, b in {(i, j), (j, i)}:
            v[4 + 3 * a + b] = 1.0
        cols.append(v / np.linalg.norm(v))
    for i, j, k in itertools.combinations_with_replacement(range(3), 3):
        v = np.zeros(40)
        for a, b, c in set(itertools.permutations((i, j, k))):
            v[13 + 9 * a + 3 * b + c] = 1.0
        cols.append(v / np.linalg.norm(v))
    return np.array(cols).T


def operators(x0, g0, model):
    """J_U and J_G[l] of rhs at the base state, by complex steps."""
    h = 1e-30
    ju = np.zeros((40, 40))
    jg = np.zeros((3, 40, 40))
    for m in range(40):
        dx = np.zeros(40, dtype=complex)
        dx[m] = 1j * h
        ju[:, m] = rhs(x0 + dx, g0.astype(complex), model).imag / h
        for l in range(3):
            dg = g0.astype(complex).copy()
            dg[l, m] += 1j * h
            jg[l, :, m] = rhs(x0.astype(complex), dg, model).imag / h
    return ju, jg


def setup(alpha, rate_star=None):
    g = grad_state(alpha)
    T = 1.0
    c_nu = 16.0 / 5.0 * math.sqrt(PI)  # nu0 = (16/5) sqrt(pi T) n in v_h/l0
    nu0 = c_nu * math.sqrt(T)
    astar = g["astar"] if rate_star is None else rate_star
    a = astar * nu0
    P = np.diag([g["pxx"], g["pyy"], 3.0 - g["pxx"] - g["pyy"]]) * T
    P[0, 1] = P[1, 0] = g["pxy"] * T
    x0 = pack(1.0, np.zeros(3), P, np.zeros((3, 3, 3)))
    g0 = np.zeros((3, 40))
    g0[1, 1] = a  # d_y u_x
    model = dict(c_nu=c_nu, beta=g["beta"], zeta=g["zeta"], nu_kappa=g["nu_kappa"])
    return x0, g0, model, dict(T=T, nu0=nu0, a=a, **g)


def spectrum(ju, jg, B, k, e):
    L = ju + 1j * k * np.einsum("l,lab->ab", e, jg)
    Lr = B.T @ L @ B
    w, v = np.linalg.eig(Lr)
    return w, B @ v


def check_elastic():
    """The elastic gas at rest: the model's Navier-Stokes modes."""
    x0, g0, model, s = setup(1.0)
    assert np.max(np.abs(rhs(x0, g0, model))) < 1e-12
    ju, jg = operators(x0, g0, model)
    B = symmetric_basis()
    k = 0.01
    w, _ = spectrum(ju, jg, B, k, np.array([0.0, 1.0, 0.0]))
    w = sorted(w, key=lambda z: -z.real)
    nu0, T = s["nu0"], s["T"]
    shear = -(T / nu0) * k * k  # eta/rho = p/(n nu0)
    heat = -(2.0 / 5.0) * (15.0 / 4.0) * (T / nu0) * k * k  # kappa/(n c_p), c_p = 5/2
    sound = math.sqrt(5.0 * T / 3.0) * k
    near = lambda target: min(abs(z - target) for z in w)
    assert near(shear) < 1e-3 * abs(shear), (w[:6], shear)
    assert near(heat) < 1e-3 * abs(heat), (w[:6], heat)
    assert min(abs(abs(z.imag) - sound) for z in w) < 1e-3 * sound
    return dict(shear=shear, heat=heat, sound=sound)


def analyse(alpha):
    x0, g0, model, s = setup(alpha)
    res = np.max(np.abs(rhs(x0, g0, model)))
    assert res < 1e-10, f"the base state is not steady: {res}"
    ju, jg = operators(x0, g0, model)
    B = symmetric_basis()
    lam = 1.0 / (math.sqrt(2.0) * PI)  # mean free path in l0
    out = dict(alpha=alpha, reduced_rate=s["astar"])
    names = ["n", "u_x", "u_y", "u_z", "P_xx", "P_xy", "P_xz", "P_yy", "P_yz", "P_zz"]
    for label, e in [("y", np.array([0.0, 1.0, 0.0])), ("z", np.array([0.0, 0.0, 1.0]))]:
        ks = np.geomspace(1e-3, 30.0, 400)
        growth = []
        for k in ks:
            w, _ = spectrum(ju, jg, B, k, e)
            growth.append(max(w.real))
        growth = np.array(growth)
        # Leave out the conserved modes' round-off at tiny k: rates are
        # reported in units of the USF's nu0.
        pos = growth > 1e-9 * s["nu0"]
        entry = dict(max_rate=float(growth.max() / s["nu0"]))
        if pos.any():
            kmax = ks[np.argmax(growth)]
            # The last k with growth, refined by bisection.
            i = np.where(pos)[0].max()
            lo, hi = ks[i], ks[min(i + 1, len(ks) - 1)]
            for _ in range(60):
                mid = math.sqrt(lo * hi)
                w, _ = spectrum(ju, jg, B, mid, e)
                lo, hi = (mid, hi) if max(w.real) > 1e-9 * s["nu0"] else (lo, mid)
            kc = lo
            w, v = spectrum(ju, jg, B, kmax, e)
            top = v[:, np.argmax(w.real)]
            mix = np.abs(B.T @ top)[:10]
            mix = mix / mix.max()
            entry.update(
                k_c=kc,
                critical_length_l0=2 * PI / kc,
                critical_length_mfp=2 * PI / kc / lam,
                fastest_k=float(kmax),
                fastest_length_mfp=float(2 * PI / kmax / lam),
                fastest_mode={nm: round(float(c), 3) for nm, c in zip(names, mix) if c > 0.05},
            )
        else:
            # The slowest mode's decay at two wavelengths (44 and 440 mean
            # free paths) and the power of k it follows.
            rates = []
            for mfp in (44.0, 440.0):
                w, _ = spectrum(ju, jg, B, 2 * PI / (mfp * lam), e)
                rates.append(float(max(w.real) / s["nu0"]))
            entry.update(rate_at_44_mfp=rates[0], rate_at_440_mfp=rates[1], power_of_k=math.log(rates[0] / rates[1]) / math.log(10.0))
        out[label] = entry
    return out


def power_rates(alpha, lengths, temperature):
    x0, g0, model, s = setup(alpha)
    ju, jg = operators(x0, g0, model)
    B = symmetric_basis()
    nu0 = 16.0 / 5.0 * math.sqrt(PI * temperature)
    rows = []
    for length in lengths:
        k = 2 * PI / length
        rate = {}
        for label, e in [("z", np.array([0.0, 0.0, 1.0])), ("y", np.array([0.0, 1.0, 0.0]))]:
            w, _ = spectrum(ju, jg, B, k, e)
            rate[label] = 2.0 * float(max(w.real)) / s["nu0"] * nu0
        rows.append(dict(length=length, **rate))
    return rows


if __name__ == "__main__":
    args = sys.argv[1:]
    as_json = "--json" in args
    if "--rates" in args:
        alpha = float(args[args.index("--alpha") + 1])
        lengths = [float(v) for v in args[args.index("--rates") + 1].split(",")]
        temperature = float(args[args.index("--temperature") + 1])
        for r in power_rates(alpha, lengths, temperature):
            print(f"L = {r['length']:g}: 2 Re lambda = {r['z']:.3f} along z, {r['y']:.2e} along y (T = {temperature:g})")
        sys.exit(0)
    flags = {"--json"}
    alphas = [float(a) for a in args[args.index("--alpha") + 1 :] if a not in flags] if "--alpha" in args else [0.9, 0.7, 0.5]
    elastic = check_elastic()
    rows = [analyse(a) for a in alphas]
    if as_json:
        print(json.dumps(dict(elastic_check=elastic, rows=rows), indent=1))
    else:
        print("elastic limit: the model's shear, heat and sound modes are Navier-Stokes' (checked)")
        for r in rows:
            for d in ["y", "z"]:
                e = r[d]
                if "k_c" in e:
                    print(
                        f"alpha {r['alpha']}: k along {d}: unstable below k_c = {e['k_c']:.4f}/l0, "
                        f"L_c = {e['critical_length_l0']:.2f} l0 = {e['critical_length_mfp']:.1f} mean free paths; "
                        f"fastest at {e['fastest_length_mfp']:.0f} mfp, rate {e['max_rate']:.2e} nu0, mode {e['fastest_mode']}"
                    )
                else:
                    print(
                        f"alpha {r['alpha']}: k along {d}: no growth; the slowest mode decays at {e['rate_at_44_mfp']:.2e} nu0 "
                        f"at 44 mean free paths, {e['rate_at_440_mfp']:.2e} at 440 (as k^{e['power_of_k']:.2f})"
                    )
