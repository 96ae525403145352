"""First-Sonine theory of the homogeneous cooling state and its clustering
instability (docs/method.md §5, §8, §9): the numbers ``granwgpu theory
--json`` prints, from the same Rust functions, vectorised over numpy arrays
of the restitution α.

>>> from granwgpu import theory
>>> theory.a2([0.8, 0.9])
array([-0.0125772 , -0.0145604 ])
>>> theory.critical_length(0.9)
5.69509796201652
"""

from __future__ import annotations

import json
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from . import _granwgpu

__all__ = [
    "table",
    "a2",
    "zeta_star",
    "nu_star",
    "eta_star",
    "critical_length",
    "critical_wavenumber",
    "a_epsilon",
    "a_sigma",
    "rough",
    "white_noise",
    "box",
    "mixture",
    "shear",
]


def _flat(alpha: Any) -> "tuple[np.ndarray, tuple[int, ...]]":
    a = np.asarray(alpha, dtype=float)
    return a.ravel(), a.shape


def _columns(rows: List[Dict[str, Any]]) -> Dict[str, np.ndarray]:
    """Records as {field: array}."""
    return {k: np.array([r[k] for r in rows]) for k in rows[0]} if rows else {}


def table(alpha: Any, dimension: int = 3) -> Dict[str, np.ndarray]:
    """Every smooth value of ``granwgpu theory [--dimension 2]`` for each α,
    as {name: array of α's shape}: a2, zeta_star, collision_frequency (ν*),
    eta_star, critical_length (L_c), critical_wavenumber, a_epsilon and
    a_sigma (for N_x = 2500), a2_white_noise, zeta_star_white_noise, …
    ``dimension=2`` gives hard disks (lengths in 1/(nσ)); a value not derived
    for disks is NaN."""
    flat, shape = _flat(alpha)
    if flat.size == 0:
        return {}
    rows = json.loads(_granwgpu.theory_json([float(a) for a in flat], dimension=int(dimension)))
    nan = float("nan")
    return {
        k: np.array([nan if r[k] is None else r[k] for r in rows], dtype=float).reshape(shape) for k in rows[0]
    }


def _column(name: str, alpha: Any, dimension: int = 3) -> Any:
    out = table(alpha, dimension)[name]
    return out.item() if out.ndim == 0 else out


def a2(alpha: Any, dimension: int = 3) -> Any:
    """The HCS's fourth-cumulant coefficient a2(α)."""
    return _column("a2", alpha, dimension)


def zeta_star(alpha: Any, dimension: int = 3) -> Any:
    """The reduced cooling rate ζ*(α)."""
    return _column("zeta_star", alpha, dimension)


def nu_star(alpha: Any, dimension: int = 3) -> Any:
    """The reduced collision frequency ν*(α)."""
    return _column("collision_frequency", alpha, dimension)


def eta_star(alpha: Any, dimension: int = 3) -> Any:
    """The reduced shear viscosity η*(α)."""
    return _column("eta_star", alpha, dimension)


def critical_length(alpha: Any, dimension: int = 3) -> Any:
    """The shear critical length L_c(α) in mean free paths ℓ0 = 1/(nσ²)."""
    return _column("critical_length", alpha, dimension)


def critical_wavenumber(alpha: Any, dimension: int = 3) -> Any:
    """k_c = 2π/L_c."""
    return _column("critical_wavenumber", alpha, dimension)


def a_epsilon(alpha: Any, dimension: int = 3) -> Any:
    """The amplitude A_ε of ⟨ε⟩ = A_ε/δL near L_c (N_x = 2500)."""
    return _column("a_epsilon", alpha, dimension)


def a_sigma(alpha: Any, dimension: int = 3) -> Any:
    """The amplitude A_σ of the energy fluctuations near L_c (N_x = 2500)."""
    return _column("a_sigma", alpha, dimension)


def rough(alpha: Any, beta: Any, inertia: float = 0.4) -> Dict[str, np.ndarray]:
    """Rough spheres (Maxwellian approximation, docs/method.md §8) for every
    pair (α, β): {alpha, beta, eta_t, temperature_ratio, zeta_star_tr, …}."""
    a, _ = _flat(alpha)
    b, _ = _flat(beta)
    doc = json.loads(_granwgpu.theory_json([float(x) for x in a], [float(x) for x in b], inertia))
    return _columns(doc["rough"])


def white_noise(alpha: Any, strength: float, particles: int = 2000, dimension: int = 3) -> Dict[str, np.ndarray]:
    """The white-noise thermostat's steady temperature of each α at strength
    ξ² for N particles, spheres or disks (docs/method.md §9): {alpha,
    strength, particles, temperature, …}."""
    a, _ = _flat(alpha)
    args = ([float(x) for x in a], [], 0.4, float(strength), int(particles), int(dimension))
    doc = json.loads(_granwgpu.theory_json(*args))
    return _columns(doc["white_noise"])


def box(
    lengths: Sequence[float],
    cells: Optional[Sequence[int]] = None,
    particles: Optional[int] = None,
    alpha: Any = 0.9,
    dimension: int = 3,
) -> List[Dict[str, Any]]:
    """A periodic box L_x × L_y × L_z (docs/method.md §10), or a planar
    box L_x × L_y of disks with ``dimension=2`` (two lengths; §11), one dict per α:
    its shear and heat critical lengths, per axis the smallest mode's
    L/L_c, L/L_h and power growth rates, and the shear modes' ⟨ε⟩ and
    excess variance (the pole, every mode with kλ ≤ 1, every mode the grid
    resolves; None where a shear mode is unstable). ``cells`` defaults to
    cells of about 0.2, ``particles`` to 20 per cell: ``granwgpu theory
    --box`` exactly."""
    flat, _ = _flat(alpha)
    text = _granwgpu.theory_box_json(
        [float(a) for a in flat], [float(x) for x in lengths], [int(c) for c in (cells or [])], particles, dimension
    )
    return json.loads(text)



def mixture(
    species: Sequence[Sequence[Any]],
    alpha: Optional[float] = None,
    restitution: Optional[Dict[str, float]] = None,
    dimension: int = 3,
    strength: Optional[float] = None,
    particles: int = 2000,
) -> Dict[str, Any]:
    """A mixture's homogeneous cooling state in the Maxwellian approximation
    (docs/method.md §12): ``species`` as (name, mass, diameter, fraction)
    tuples, ``alpha`` for every pair or ``restitution`` by pair
    ({"a-b": 0.8, …}, every pair once). Returns ``granwgpu theory --species
    … --json``: per species T_k/T and ν_k*, T_0/T_1 (``temperature_ratio``),
    its tracer limit, ζ* and ν*, and the first Sonine approximation
    (``first_sonine``: T_k/T, the species' a2_k, T_0/T_1 and ζ*). With
    ``strength`` (ξ²), also ``white_noise``: the steady state of
    ``particles`` particles under the white-noise thermostat, Maxwellian
    (T, T_k/T, T_0/T_1) and first Sonine (``first_sonine``, with T)."""
    rows = [(str(n), float(m), float(d), float(x)) for n, m, d, x in species]
    text = _granwgpu.theory_mixture_json(
        rows, alpha, restitution, int(dimension), None if strength is None else float(strength), int(particles)
    )
    return json.loads(text)


def shear(alpha: float, dimension: int = 3) -> Dict[str, Any]:
    """The steady uniform shear flow at ``alpha`` (docs/method.md §13): a
    dict with the ``grad`` (linear 13-moment) and ``bgk`` (the BGK-type
    model, its rate fitted to the Navier–Stokes viscosity) closures, each
    with ``reduced_rate`` a*, ``viscosity`` η*, ``pressure_xx`` … ``pressure_xy``
    (P*_ij = P_ij/p) and ``cooling_rate`` ζ/ν₀: ``granwgpu theory --shear
    --json``."""
    rows = json.loads(_granwgpu.theory_shear_json(float(alpha), int(dimension)))
    return {r["closure"]: r for r in rows}


def shear_approach(
    alpha: float, rate: float, temperature: float, times: Sequence[float], dimension: int = 3
) -> List[Dict[str, Any]]:
    """Linear Grad's approach to the steady uniform shear flow (docs/method.md
    §13): a gas sheared at ``rate`` from an isotropic Maxwellian at
    ``temperature``; per time of ``times`` (ascending, ≥ 0) a dict with
    ``time``, ``temperature``, ``reduced_rate`` and ``pressure_xx`` …
    ``pressure_xy``: ``granwgpu theory --shear --rate A --json``."""
    return json.loads(
        _granwgpu.theory_shear_approach_json(
            float(alpha), float(rate), float(temperature), [float(t) for t in times], int(dimension)
        )
    )
