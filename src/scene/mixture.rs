//! `[[species]]` and `system.restitution`: a mixture resolved into a
//! [`Mixture`], or an error that names the field and the fix.

use super::{Scene, SceneError, SpeciesSpec, invalid};
use crate::species::{MAX_SPECIES, Mixture, Species};
use std::collections::BTreeMap;

/// Fewer particles of a species than this per trajectory: its temperature
/// and a2 are noisy (a warning with the fix).
pub const FEW_PER_SPECIES: u64 = 100;

impl Scene {
    /// N_k given by `particles` on every species (None when by fraction or
    /// for a one-component gas).
    pub(super) fn species_particles(&self) -> Option<u64> {
        let given: Vec<u64> = self.species.iter().filter_map(|s| s.particles).collect();
        (!self.species.is_empty() && given.len() == self.species.len()).then(|| given.iter().sum())
    }

    /// The restitution coefficient of every pair: `system.alpha` or the
    /// smallest of `system.restitution`'s (what the method's checks use).
    pub(super) fn alpha_of_pairs(&self) -> Result<f64, SceneError> {
        match (self.system.alpha, &self.system.restitution) {
            (Some(_), Some(_)) => Err(SceneError::Format(
                "give system.alpha (every pair) or system.restitution (pair by pair), not both".into(),
            )),
            (Some(a), None) => Ok(a),
            (None, Some(r)) if !self.species.is_empty() => {
                check_restitution(r)?;
                Ok(r.values().copied().fold(1.0, f64::min))
            }
            (None, Some(_)) => Err(SceneError::Format(
                "system.restitution is for mixtures: add [[species]] tables, or give system.alpha".into(),
            )),
            (None, None) => Err(SceneError::Format(
                "system.alpha is required (the coefficient of restitution, e.g. alpha = 0.9)".into(),
            )),
        }
    }

    /// The mixture of `[[species]]` among N particles, None without species.
    pub(super) fn resolve_species(
        &self,
        n: u64,
        cells: u32,
        warnings: &mut Vec<String>,
    ) -> Result<Option<Mixture>, SceneError> {
        let sp = &self.species;
        if sp.is_empty() {
            return Ok(None);
        }
        if self.system.roughness.is_some_and(|r| r.beta != -1.0) {
            return Err(invalid(
                "system.roughness",
                "rough",
                "rough mixtures are not built yet",
                "leave system.roughness out for a mixture of smooth particles",
            ));
        }
        let m = mixture_of(sp, self.system.alpha, self.system.restitution.as_ref(), n, warnings)?;
        if cells > 1 {
            for s in &m.species {
                let per_cell = s.particles as f64 / cells as f64;
                if per_cell < 1.0 {
                    warnings.push(format!(
                        "species {:?} has {per_cell:.2} particles per cell: its composition per cell is mostly 0 or 1 (noisy profiles and segregation index); use more particles or fewer cells",
                        s.name
                    ));
                }
            }
        }
        Ok(Some(m))
    }
}

/// The mixture of these species among N particles (by fraction, or by
/// count summing to N), with restitution α for every pair or the table
/// pair by pair: validated, each problem an error that names the field.
/// The scene's `[[species]]`, `granwgpu theory --species` and Python's
/// `theory.mixture` all build their mixtures here.
pub fn mixture_of(
    sp: &[SpeciesSpec],
    alpha: Option<f64>,
    restitution: Option<&BTreeMap<String, f64>>,
    n: u64,
    warnings: &mut Vec<String>,
) -> Result<Mixture, SceneError> {
    if sp.len() < 2 || sp.len() > MAX_SPECIES {
        return Err(invalid(
            "species",
            format!("{} tables", sp.len()),
            format!("a mixture has 2 to {MAX_SPECIES} species"),
            "give two or more [[species]] tables, or none for a one-component gas",
        ));
    }
    let mut names: Vec<&str> = Vec::new();
    for s in sp {
        let ok = !s.name.is_empty() && s.name.chars().all(|c| c.is_alphanumeric() || c == '_');
        if !ok {
            return Err(invalid(
                "species.name",
                format!("{:?}", s.name),
                "a species name is letters, digits and _ (the restitution table joins two with -)",
                "e.g. name = \"small\"",
            ));
        }
        if names.contains(&s.name.as_str()) {
            return Err(invalid(
                "species.name",
                format!("{:?}", s.name),
                "two species have this name",
                "give each [[species]] its own name",
            ));
        }
        names.push(&s.name);
        for (field, v) in [("species.mass", s.mass), ("species.diameter", s.diameter)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(invalid(
                    field,
                    v,
                    format!("species {:?}: must be a positive finite number", s.name),
                    "use a positive value (1 is the unit)",
                ));
            }
        }
    }
    let counts = species_counts(sp, n)?;
    for (s, &c) in sp.iter().zip(&counts) {
        if c < FEW_PER_SPECIES {
            warnings.push(format!(
                    "species {:?} has {c} particles per trajectory: its temperature and a2 are noisy; use {FEW_PER_SPECIES} or more (raise geometry.particles or its fraction)",
                    s.name
                ));
        }
    }
    let restitution = restitution_matrix(&names, alpha, restitution)?;
    let species = (sp.iter().zip(counts))
        .map(|(s, c)| Species { name: s.name.clone(), mass: s.mass, diameter: s.diameter, particles: c as u32 })
        .collect();
    Ok(Mixture { species, restitution })
}

/// N_k from `particles` (summing to N) or `fraction` (summing to 1;
/// N_k = x_k N rounded by largest remainders so that Σ N_k = N).
fn species_counts(sp: &[SpeciesSpec], n: u64) -> Result<Vec<u64>, SceneError> {
    let by_count = sp.iter().filter(|s| s.particles.is_some()).count();
    let by_fraction = sp.iter().filter(|s| s.fraction.is_some()).count();
    if by_count == sp.len() && by_fraction == 0 {
        let counts: Vec<u64> = sp.iter().map(|s| s.particles.unwrap_or(0)).collect();
        if counts.iter().sum::<u64>() != n {
            return Err(invalid(
                "species.particles",
                counts.iter().map(u64::to_string).collect::<Vec<_>>().join(" + "),
                format!("the species' particles must add up to geometry.particles = {n}"),
                "leave geometry.particles out (it is then their sum), or make them agree",
            ));
        }
        if let Some((s, _)) = sp.iter().zip(&counts).find(|(_, c)| **c == 0) {
            return Err(invalid(
                "species.particles",
                0,
                format!("species {:?} has no particles", s.name),
                "give it 1 or more, or remove the species",
            ));
        }
        return Ok(counts);
    }
    if by_fraction != sp.len() || by_count != 0 {
        return Err(SceneError::Format(
            "give every [[species]] a fraction, or every one a particles count (not a mix, not neither)".into(),
        ));
    }
    let x: Vec<f64> = sp.iter().map(|s| s.fraction.unwrap_or(0.0)).collect();
    if let Some((s, &f)) = sp.iter().zip(&x).find(|(_, f)| !(**f > 0.0 && **f <= 1.0)) {
        return Err(invalid(
            "species.fraction",
            f,
            format!("species {:?}: a number fraction lies in (0, 1]", s.name),
            "give each species its share of the particles, e.g. 0.5",
        ));
    }
    let total: f64 = x.iter().sum();
    if (total - 1.0).abs() > 1e-9 {
        return Err(invalid(
            "species.fraction",
            x.iter().map(|f| f.to_string()).collect::<Vec<_>>().join(" + "),
            format!("the fractions sum to {total}, not 1"),
            "make the species' fractions add up to 1",
        ));
    }
    let exact: Vec<f64> = x.iter().map(|f| f * n as f64).collect();
    let mut counts: Vec<u64> = exact.iter().map(|e| e.floor() as u64).collect();
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&a, &b| (exact[b] - exact[b].floor()).total_cmp(&(exact[a] - exact[a].floor())));
    let short = n - counts.iter().sum::<u64>();
    for &k in order.iter().take(short as usize) {
        counts[k] += 1;
    }
    if let Some((s, _)) = sp.iter().zip(&counts).find(|(_, c)| **c == 0) {
        return Err(invalid(
            "species.fraction",
            s.fraction.unwrap_or(0.0),
            format!("species {:?} gets no particle of N = {n}", s.name),
            "raise geometry.particles or the species' fraction",
        ));
    }
    Ok(counts)
}

/// α_kl, K × K: `alpha` for every pair, or the restitution table (every
/// pair once, either order; both orders must agree).
fn restitution_matrix(
    names: &[&str],
    alpha: Option<f64>,
    restitution: Option<&BTreeMap<String, f64>>,
) -> Result<Vec<f64>, SceneError> {
    let k = names.len();
    let Some(table) = restitution else {
        let a = alpha.unwrap_or(f64::NAN);
        if !(a > 0.0 && a <= 1.0) {
            return Err(invalid(
                "system.alpha",
                a,
                "the coefficient of restitution must lie in (0, 1]",
                "choose 0 < alpha <= 1 (1 is elastic)",
            ));
        }
        return Ok(vec![a; k * k]);
    };
    check_restitution(table)?;
    let mut m = vec![f64::NAN; k * k];
    for (key, &a) in table {
        let index = |name: &str| names.iter().position(|n| *n == name);
        let pair = key.split_once('-').and_then(|(p, q)| Some((index(p)?, index(q)?)));
        let Some((p, q)) = pair else {
            return Err(invalid(
                "system.restitution",
                format!("{key:?}"),
                format!("not a pair of the species {}", names.join(", ")),
                format!("name pairs as \"{0}-{1}\" with the species' names", names[0], names[1]),
            ));
        };
        if !m[p * k + q].is_nan() && m[p * k + q] != a {
            return Err(invalid(
                "system.restitution",
                format!("{key:?} = {a}"),
                format!("the pair is also given as {} (the matrix is symmetric)", m[p * k + q]),
                "give each pair once",
            ));
        }
        (m[p * k + q], m[q * k + p]) = (a, a);
    }
    for p in 0..k {
        for q in p..k {
            if m[p * k + q].is_nan() {
                return Err(invalid(
                    "system.restitution",
                    format!("{} pairs", table.len()),
                    format!("the pair \"{}-{}\" is missing", names[p], names[q]),
                    format!("give all {} pairs of the {k} species", k * (k + 1) / 2),
                ));
            }
        }
    }
    Ok(m)
}

/// Every coefficient of the restitution table in (0, 1].
fn check_restitution(table: &BTreeMap<String, f64>) -> Result<(), SceneError> {
    match table.iter().find(|(_, a)| !(**a > 0.0 && **a <= 1.0)) {
        Some((key, a)) => Err(invalid(
            "system.restitution",
            format!("{key:?} = {a}"),
            "a coefficient of restitution lies in (0, 1]",
            "choose 0 < alpha <= 1 (1 is elastic)",
        )),
        None => Ok(()),
    }
}

/// The HCS of an infinite gas of these species
/// ([`crate::theory::MixtureTheory::infinite`]), Maxwellian and first
/// Sonine, and with `white_noise` = (ξ², N) the steady state of N particles
/// under that thermostat: what `granwgpu theory --species` prints and
/// Python's `theory.mixture` returns.
pub fn mixture_theory(
    sp: &[SpeciesSpec],
    alpha: Option<f64>,
    restitution: Option<&BTreeMap<String, f64>>,
    d: crate::dimension::Dimension,
    white_noise: Option<(f64, u64)>,
) -> Result<crate::theory::MixtureReport, SceneError> {
    // Fractions to 10⁻⁹: a billion particles.
    let m = mixture_of(sp, alpha, restitution, 1_000_000_000, &mut Vec::new())?;
    let mut r = crate::theory::MixtureTheory::infinite(&m, d).report();
    if let Some((strength, n)) = white_noise {
        if !(strength > 0.0 && strength.is_finite()) {
            return Err(invalid(
                "strength",
                strength.to_string(),
                "the white-noise strength xi^2 is a positive number",
                "e.g. --strength 0.3",
            ));
        }
        if m.restitution.iter().all(|a| *a == 1.0) {
            return Err(invalid(
                "strength",
                strength.to_string(),
                "an elastic mixture does not cool, so the kicks would heat it without bound",
                "give some alpha < 1 with a white-noise strength",
            ));
        }
        // The species' counts as a scene of N particles makes them.
        let finite = mixture_of(sp, alpha, restitution, n, &mut Vec::new())?;
        r.white_noise = Some(crate::theory::MixtureTheory::new(&finite, d).white_noise_report(strength));
    }
    Ok(r)
}
