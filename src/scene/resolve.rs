//! [`Scene::resolve`]: from the scene as written to the typed, validated
//! [`Setup`], section by section, with the checks that keep the method
//! valid (time step against the mean free time and the layer width, the
//! NTC candidate budget, particle counts) and the conversions of durations
//! given in time or collisions per particle into steps.

use super::*;
use crate::dimension::Dimension;
use crate::domain::{Boundary, BoxGrid, Domain, LeesEdwards, Slabs};
use crate::observable::Observable;
use crate::{rng, theory};

/// The resolved geometry: N, and M, Δx, L_x (1, 0, 0 for the homogeneous cell).
#[derive(Clone, Copy)]
struct ResolvedGeometry {
    particles: u64,
    layers: u64,
    layer_width: f64,
    length: f64,
    layered: bool,
    /// A box's grid (then `layers` is its cell count, `layer_width` its
    /// narrowest cell side and `length` L_x).
    grid: Option<BoxGrid>,
}

impl ResolvedGeometry {
    fn domain(&self) -> Domain {
        if let Some(b) = self.grid {
            Domain::Box(b)
        } else if self.layered {
            Domain::Slabs(Slabs { cells: self.layers as u32, width: self.layer_width, length: self.length })
        } else {
            Domain::Single
        }
    }
}

impl Scene {
    /// Validates the scene and computes the run's [`Setup`], section by section.
    pub fn resolve(&self) -> Result<Setup, SceneError> {
        let mut warnings = Vec::new();
        let (alpha, t0, roughness) = self.resolve_system()?;
        let hcs = theory::Hcs::new(alpha, self.resolve_dimension()?);
        let geo = self.resolve_geometry(&hcs, &mut warnings)?;
        let particles = geo.particles;
        let mixture = self.resolve_species(particles, geo.domain().cells(), &mut warnings)?;
        let shear = self.resolve_shear(alpha, t0, hcs.dimension, &geo, mixture.is_some(), roughness.is_some())?;
        let mut rates = Rates::new(&hcs, roughness, self.dynamics.thermostat, particles);
        if let Some(m) = &mixture {
            rates = Rates::of_mixture(m, hcs.dimension, self.dynamics.thermostat);
        }
        if let Some(sh) = shear {
            rates.shear = Some(crate::shear::ShearTheory::grad(alpha, hcs.dimension).steady_temperature(sh.rate));
        }
        let (dt, gamma) = self.resolve_dynamics(alpha, t0, &geo, &rates, mixture.as_ref(), &mut warnings)?;
        if let Some(sh) = shear.filter(|sh| sh.rate * dt > SHEAR_STRAIN_PER_STEP) {
            warnings.push(format!(
                "dynamics.shear: a Δs = {:.3} strains the gas by more than {SHEAR_STRAIN_PER_STEP} per step, so the splitting of shear and collisions errs at O(a Δs ν Δs): use time_step <= {:.4}",
                sh.rate * dt,
                SHEAR_STRAIN_PER_STEP / sh.rate
            ));
        }
        if let (Some(sh), Some(b)) = (shear, geo.grid) {
            // The flow's advection a (y − L_y/2) Δs carries a cell's particles
            // together; across one cell it shears them apart by a Δy Δs.
            let apart = sh.rate * b.width[1] * dt;
            if b.cells[0] > 1 && apart > b.width[0] {
                warnings.push(format!(
                    "dynamics.shear: the flow shears a cell's particles {apart:.3} apart along x per step (a Δy Δs), more than the cell's width Δx = {:.3}, so each step they cross cells in which they were not paired: use time_step <= {:.4}",
                    b.width[0],
                    b.width[0] / (sh.rate * b.width[1])
                ));
            }
        }
        let (equilibrate_steps, sample_steps) = self.resolve_run(t0, dt, gamma, &rates, &mut warnings)?;
        let (reference_temperature, reference_temperature_stderr, reference_source) =
            self.resolve_observe(alpha, dt, &geo, equilibrate_steps, sample_steps, &mut warnings)?;
        let (d, r, o) = (&self.dynamics, &self.run, &self.observe);
        Ok(Setup {
            name: self.name.clone().unwrap_or_else(|| "scene".into()),
            physics: Physics {
                dimension: hcs.dimension,
                alpha,
                roughness,
                mixture,
                thermostat: d.thermostat,
                shear,
                particles: particles as u32,
                initial_temperature: t0,
                initial_distribution: self.system.initial_distribution,
            },
            domain: match (geo.domain(), shear) {
                (Domain::Box(b), Some(sh)) => {
                    Domain::Box(b.with_boundary(Boundary::LeesEdwards(LeesEdwards { rate: sh.rate })))
                }
                (domain, _) => domain,
            },
            dynamics: TimeStepping {
                representation: d.representation,
                time_step: dt,
                splitting: d.splitting,
                precision: d.precision,
                gamma,
                // The thermostat's kicks are followed by the removal of their
                // centre-of-mass velocity, on the kicks' clock.
                recentre_every: match (d.representation, d.thermostat) {
                    (Representation::Steady, _) => d.recentre_every,
                    (Representation::Cooling, Some(t)) => t.kick_every,
                    (Representation::Cooling, None) => 0,
                },
            },
            schedule: Schedule { equilibrate_steps, sample_steps, target: r.target.clone(), sample_every: o.every },
            observation: Observation {
                moments: o.moments,
                profiles: o.profiles,
                modes: o.modes,
                energy_pdf: o.energy_pdf,
                velocity_pdf: o.velocity_pdf,
                fields_every: o.fields_every,
                reference: ReferenceTemperature {
                    temperature: reference_temperature,
                    stderr: reference_temperature_stderr,
                    source: reference_source,
                },
            },
            execution: Execution {
                trajectories: r.trajectories,
                ensemble_trajectories: r.trajectories,
                shard: None,
                seed: r.seed,
                threads: r.threads,
                checkpoint_seconds: r.checkpoint_seconds,
                gpu_variants: self.resolve_gpu()?,
            },
            warnings,
        })
    }

    /// `dynamics.shear` (docs/method.md §13): a > 0 given as `rate` or as
    /// `reduced_rate` a* at T0; real time, one homogeneous cell or a box
    /// (Lees–Edwards boundaries in y), a smooth one-component gas with α < 1
    /// and no thermostat (what is not built yet refused by name).
    fn resolve_shear(
        &self,
        alpha: f64,
        t0: f64,
        d: Dimension,
        geo: &ResolvedGeometry,
        mixture: bool,
        rough: bool,
    ) -> Result<Option<crate::shear::Shear>, SceneError> {
        let Some(sh) = self.dynamics.shear else { return Ok(None) };
        let rate = match (sh.rate, sh.reduced_rate) {
            (Some(a), None) => a,
            (None, Some(r)) => r * crate::shear::nu0(d, t0),
            _ => {
                return Err(SceneError::Format(
                    "dynamics.shear needs one of rate (a, in v_h/ℓ0) or reduced_rate (a* = a/ν₀ at the initial temperature), not both and not neither: e.g. shear = { reduced_rate = 0.36 }".into(),
                ));
            }
        };
        if !(rate > 0.0 && rate.is_finite()) {
            return Err(invalid(
                "dynamics.shear",
                rate,
                "the shear rate must be a positive finite number (a negative one is the same flow mirrored, y → −y)",
                "use a positive rate, e.g. shear = { reduced_rate = 0.36 }",
            ));
        }
        let later = |what: &str, fix: &str| {
            invalid("dynamics.shear", format!("{{ rate = {rate} }}"), format!("{what} is not built yet"), fix)
        };
        if geo.layered && geo.grid.is_none() {
            return Err(invalid(
                "dynamics.shear",
                format!("{{ rate = {rate} }}"),
                "layers are slabs normal to x that store x alone, while the flow u_x = a y varies along y: they cannot carry it",
                "use geometry.kind = \"box\" (Lees–Edwards boundaries in y) or \"homogeneous\" (one cell)",
            ));
        }
        if self.dynamics.representation == Representation::Steady {
            return Err(SceneError::Format(
                "dynamics.shear needs representation = \"cooling\" (real time): the sheared gas becomes steady by itself, its viscous heating balancing the collisional cooling, while the steady representation's growth would inject the energy a second time (docs/method.md §13); set dynamics.representation = \"cooling\"".into(),
            ));
        }
        if self.dynamics.thermostat.is_some() {
            return Err(later("a thermostat on a sheared gas", "leave dynamics.thermostat out"));
        }
        if mixture {
            return Err(later("the shear of a mixture", "leave [[species]] out"));
        }
        if rough {
            return Err(later("the shear of rough spheres", "leave system.roughness out"));
        }
        if alpha == 1.0 {
            return Err(invalid(
                "system.alpha",
                1,
                "an elastic gas sheared has no steady state: the shear heats it without bound",
                "use alpha < 1 with dynamics.shear",
            ));
        }
        Ok(Some(crate::shear::Shear { rate }))
    }

    /// `[gpu]`: known variant names (the GPU engine checks each value itself
    /// when it starts).
    fn resolve_gpu(&self) -> Result<std::collections::BTreeMap<String, String>, SceneError> {
        let mut out = std::collections::BTreeMap::new();
        for (key, GpuValue(text)) in &self.gpu {
            if !GPU_VARIANTS.contains(&key.as_str()) {
                return Err(SceneError::Format(format!(
                    "gpu.{key} is not a GPU kernel variant: use one of {} (docs/gpu.md)",
                    GPU_VARIANTS.join(", ")
                )));
            }
            out.insert(key.clone(), text.clone());
        }
        Ok(out)
    }

    /// `system.dimension`, with what hard disks do not have yet refused by
    /// name (the GPU engine refuses them in `simulation::make_engine`).
    fn resolve_dimension(&self) -> Result<Dimension, SceneError> {
        let d = self.system.dimension;
        if d == Dimension::Two {
            let later = |field: &'static str, value: &str, what: &str| {
                invalid(
                    field,
                    value,
                    format!("hard disks (system.dimension = 2) do not have {what} yet"),
                    "leave it out, or use system.dimension = 3 (spheres)",
                )
            };
            if self.system.roughness.is_some_and(|r| r.beta != -1.0) {
                return Err(later("system.roughness", "rough", "a rough collision rule"));
            }
        }
        Ok(d)
    }

    /// `system`: α ∈ (0, 1], T0 > 0, and the roughness (None when smooth).
    fn resolve_system(&self) -> Result<(f64, f64, Option<Roughness>), SceneError> {
        let alpha = self.alpha_of_pairs()?;
        if !(alpha > 0.0 && alpha <= 1.0) {
            return Err(invalid(
                "system.alpha",
                alpha,
                "the coefficient of restitution must lie in (0, 1]",
                "choose 0 < alpha <= 1 (1 is elastic)",
            ));
        }
        let t0 = self.system.initial_temperature;
        if !(t0 > 0.0 && t0.is_finite()) {
            return Err(invalid(
                "system.initial_temperature",
                t0,
                "must be a positive finite number",
                "use 0.5 (the HCS temperature T_h in these units)",
            ));
        }
        let roughness = match self.system.roughness {
            None => None,
            Some(r) => {
                if !(-1.0..=1.0).contains(&r.beta) {
                    return Err(invalid(
                        "system.roughness.beta",
                        r.beta,
                        "the tangential restitution must lie in [-1, 1]",
                        "use -1 (smooth) to 1 (perfectly rough), e.g. beta = 0",
                    ));
                }
                if !(r.inertia > 0.0 && r.inertia <= 2.0 / 3.0) {
                    return Err(invalid(
                        "system.roughness.inertia",
                        r.inertia,
                        "kappa = 4I/(m sigma^2) of a sphere lies in (0, 2/3] (2/3 is a thin shell)",
                        "use 0.4 (a uniform sphere)",
                    ));
                }
                if let Some(t) = r.initial_rotational_temperature
                    && !(t > 0.0 && t.is_finite())
                {
                    return Err(invalid(
                        "system.roughness.initial_rotational_temperature",
                        t,
                        "must be a positive finite number",
                        "leave it out to start at system.initial_temperature",
                    ));
                }
                // β = −1 keeps the tangential contact velocity: smooth spheres,
                // whose spins never change; run them as such.
                (r.beta > -1.0).then_some(r)
            }
        };
        Ok((alpha, t0, roughness))
    }

    /// `geometry`: N, M, Δx and L_x of the homogeneous cell or the layers.
    fn resolve_geometry(&self, hcs: &theory::Hcs, warnings: &mut Vec<String>) -> Result<ResolvedGeometry, SceneError> {
        let (g, alpha) = (&self.geometry, hcs.alpha);
        let boxed = g.kind == GeometryKind::Box;
        for (set, name) in [
            (g.cells.is_some(), "geometry.cells"),
            (g.lengths.is_some(), "geometry.lengths"),
            (g.lengths_over_lc.is_some(), "geometry.lengths_over_lc"),
        ] {
            if set && !boxed {
                return Err(SceneError::Format(format!("{name} is for kind = \"box\"")));
            }
        }
        if g.particles.is_some() && g.particles_per_cell.is_some() && g.kind != GeometryKind::Homogeneous {
            return Err(SceneError::Format(
                "give geometry.particles (N) or geometry.particles_per_cell (N̄_c), not both".into(),
            ));
        }
        let mut grid = None;
        let (particles, layers, layer_width, length) = match g.kind {
            GeometryKind::Box => {
                for (set, name) in [
                    (g.layer_width.is_some(), "geometry.layer_width"),
                    (g.length.is_some(), "geometry.length"),
                    (g.length_over_lc.is_some(), "geometry.length_over_lc"),
                ] {
                    if set {
                        return Err(SceneError::Format(format!(
                            "{name} is for kind = \"layers\"; a box takes cells and lengths (or lengths_over_lc)"
                        )));
                    }
                }
                // One entry per axis: three for spheres, two (a planar
                // box) for disks.
                let axes = hcs.dimension.count();
                let example = if axes == 2 { "e.g. cells = [40, 40]" } else { "e.g. cells = [20, 20, 1]" };
                let cells = g.cells.clone().ok_or_else(|| {
                    SceneError::Format(format!("geometry.cells is required for kind = \"box\" ({example})"))
                })?;
                let per_axis = |field: &'static str, given: usize| -> Result<(), SceneError> {
                    if given == axes {
                        return Ok(());
                    }
                    let why = if axes == 2 {
                        "a box of disks (system.dimension = 2) is planar: one entry per axis x, y"
                    } else {
                        "a box of spheres has three axes x, y, z (a planar box is for disks, system.dimension = 2)"
                    };
                    Err(invalid(field, format!("{given} entries"), why, format!("give {axes} entries")))
                };
                per_axis("geometry.cells", cells.len())?;
                if let Some(c) = cells.iter().find(|c| **c == 0) {
                    return Err(invalid("geometry.cells", c, "every axis needs at least one cell", example));
                }
                let lengths: Vec<f64> = match (&g.lengths, &g.lengths_over_lc) {
                    (Some(l), None) => {
                        per_axis("geometry.lengths", l.len())?;
                        l.clone()
                    }
                    (None, Some(r)) => {
                        per_axis("geometry.lengths_over_lc", r.len())?;
                        if alpha >= 1.0 {
                            return Err(invalid(
                                "geometry.lengths_over_lc",
                                format!("{r:?}"),
                                "an elastic gas (alpha = 1) has no critical length",
                                "give geometry.lengths instead",
                            ));
                        }
                        r.iter().map(|r| r * hcs.critical_length()).collect()
                    }
                    _ => {
                        return Err(SceneError::Format(
                            "give exactly one of geometry.lengths and geometry.lengths_over_lc for a box".into(),
                        ));
                    }
                };
                if let Some(l) = lengths.iter().find(|l| !(**l > 0.0 && l.is_finite())) {
                    return Err(invalid(
                        "geometry.lengths",
                        l,
                        "every side must be positive",
                        if axes == 2 { "e.g. lengths = [8.0, 8.0]" } else { "e.g. lengths = [8.0, 8.0, 0.4]" },
                    ));
                }
                let m = cells.iter().map(|c| *c as u64).product::<u64>();
                if m > u32::MAX as u64 / 2 {
                    return Err(invalid(
                        "geometry.cells",
                        format!("{cells:?}"),
                        "too many cells",
                        "use fewer, larger cells",
                    ));
                }
                let b = if axes == 2 {
                    BoxGrid::planar([cells[0], cells[1]], [lengths[0], lengths[1]])
                } else {
                    BoxGrid::new([cells[0], cells[1], cells[2]], [lengths[0], lengths[1], lengths[2]])
                };
                // An axis one cell across is homogeneous by assumption (as a
                // slab is across y and z): only the others resolve a gradient.
                let widest = (0..3).filter(|&a| b.cells[a] > 1).map(|a| b.width[a]).fold(0.0, f64::max);
                let lambda = hcs.dimension.mean_free_path();
                if widest > lambda {
                    warnings.push(format!(
                        "box cells up to {widest:.4} wide exceed the mean free path {lambda:.4}: collisions between particles that far apart bias transport (docs/accuracy.md); use more cells"
                    ));
                }
                let n = particles_in_cells(g, m as f64, "cell", warnings)?;
                grid = Some(b);
                let narrowest = (0..3).filter(|&a| b.cells[a] > 1).map(|a| b.width[a]).fold(f64::INFINITY, f64::min);
                (n, m, if narrowest.is_finite() { narrowest } else { b.width[0] }, lengths[0])
            }
            GeometryKind::Homogeneous => {
                for (set, name) in [
                    (g.layer_width.is_some(), "geometry.layer_width"),
                    (g.length.is_some(), "geometry.length"),
                    (g.length_over_lc.is_some(), "geometry.length_over_lc"),
                    (g.particles_per_cell.is_some(), "geometry.particles_per_cell"),
                ] {
                    if set {
                        return Err(SceneError::Format(format!(
                            "{name} is for kind = \"layers\"; a homogeneous cell takes `particles` only"
                        )));
                    }
                }
                let n = g.particles.or(self.species_particles()).ok_or_else(|| {
                    SceneError::Format(
                        "geometry.particles is required for kind = \"homogeneous\" (e.g. particles = 10000)".into(),
                    )
                })?;
                check_particles("geometry.particles", n)?;
                (n, 1u64, 0.0, 0.0)
            }
            GeometryKind::Layers => {
                let dx = g.layer_width.unwrap_or(0.04);
                if !(dx > 0.0 && dx.is_finite()) {
                    return Err(invalid("geometry.layer_width", dx, "must be positive", "use 0.04 (the paper's)"));
                }
                let lambda = hcs.dimension.mean_free_path();
                if dx > lambda {
                    warnings.push(format!(
                        "geometry.layer_width = {dx} exceeds the mean free path {lambda:.4}: DSMC cells should be smaller"
                    ));
                }
                let m = match (g.length, g.length_over_lc) {
                    (Some(_), Some(_)) | (None, None) => {
                        return Err(SceneError::Format(
                            "give exactly one of geometry.length and geometry.length_over_lc".into(),
                        ));
                    }
                    (Some(l), None) => {
                        if !(l > 0.0 && l.is_finite()) {
                            return Err(invalid("geometry.length", l, "must be positive", "e.g. length = 5.12"));
                        }
                        let m = (l / dx).round();
                        if m < 1.0 || ((m * dx - l) / l).abs() > 1e-9 {
                            let near = (l / dx).round().max(1.0) * dx;
                            return Err(invalid(
                                "geometry.length",
                                l,
                                format!("L_x must be a whole number of layers of width {dx}"),
                                format!("use length = {near} or set length_over_lc"),
                            ));
                        }
                        m
                    }
                    (None, Some(r)) => {
                        if alpha >= 1.0 {
                            return Err(invalid(
                                "geometry.length_over_lc",
                                r,
                                "an elastic gas (alpha = 1) has no critical length",
                                "give geometry.length instead",
                            ));
                        }
                        if !(r > 0.0 && r.is_finite()) {
                            return Err(invalid("geometry.length_over_lc", r, "must be positive", "e.g. 0.9"));
                        }
                        if self.system.roughness.is_some_and(|r| r.beta > -1.0) {
                            warnings.push(
                                "geometry.length_over_lc is in units of the smooth-sphere first-Sonine L_c(alpha); rough spheres cool and shear otherwise, and their L_c is not that one".into(),
                            );
                        }
                        (r * hcs.critical_length() / dx).round().max(1.0)
                    }
                };
                let n = particles_in_cells(g, m, "layer", warnings)?;
                (n, m as u64, dx, m * dx)
            }
        };
        let layered = g.kind != GeometryKind::Homogeneous;
        Ok(ResolvedGeometry { particles, layers, layer_width, length, layered, grid })
    }

    /// `dynamics`: Δs (checked against the mean free time, the layer width
    /// and the candidate budget) and the growth rate γ.
    fn resolve_dynamics(
        &self,
        alpha: f64,
        t0: f64,
        geo: &ResolvedGeometry,
        rates: &Rates,
        mixture: Option<&crate::species::Mixture>,
        warnings: &mut Vec<String>,
    ) -> Result<(f64, f64), SceneError> {
        let ResolvedGeometry { particles, layers, layer_width, .. } = *geo;
        let g = &self.geometry;
        let d = &self.dynamics;
        let dt = d.time_step;
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(invalid("dynamics.time_step", dt, "must be positive", "use 0.01"));
        }
        if let Some(th) = d.thermostat {
            if d.representation == Representation::Steady {
                return Err(SceneError::Format(
                    "dynamics.thermostat needs representation = \"cooling\": the steady representation already injects the energy the collisions remove (by the velocity growth e^{γs}), and with the kicks as well the energy would be injected twice, with no steady state of either; set dynamics.representation = \"cooling\" (the thermostat keeps the gas steady in real time)".into(),
                ));
            }
            if !(th.strength > 0.0 && th.strength.is_finite()) {
                return Err(invalid(
                    "dynamics.thermostat.strength",
                    th.strength,
                    "the kick variance per unit time must be a positive finite number",
                    format!(
                        "use strength = {:.4} for a steady temperature of 0.5 (granwgpu theory gives T for others)",
                        theory::Hcs::new(alpha, self.system.dimension).white_noise_strength(0.5, particles as f64)
                    ),
                ));
            }
            if th.kick_every == 0 {
                return Err(invalid(
                    "dynamics.thermostat.kick_every",
                    0,
                    "the kicks' period is in steps and must be >= 1",
                    "use 1 (kicks every step) or e.g. 5",
                ));
            }
            if !self.observe.every.is_multiple_of(th.kick_every) {
                return Err(invalid(
                    "dynamics.thermostat.kick_every",
                    th.kick_every,
                    format!(
                        "observe.every = {} is not a multiple of it: a sample between two kicks would see them unfinished",
                        self.observe.every
                    ),
                    format!("set observe.every to a multiple of {} (or kick_every to a divisor of it)", th.kick_every),
                ));
            }
            if alpha == 1.0 && self.system.roughness.is_none_or(|r| r.beta == -1.0 || r.beta == 1.0) {
                return Err(invalid(
                    "dynamics.thermostat",
                    "white-noise",
                    "an elastic gas does not cool, so the kicks would heat it without bound",
                    "use alpha < 1 with the thermostat",
                ));
            }
        }
        // Collisions per particle per step at the larger of the initial and
        // the steady temperature.
        let nu0 = rates.nu_fastest * (2.0 * t0.max(rates.steady_temperature(0.0))).sqrt();
        let per_step = nu0 * dt;
        if per_step > 0.3 {
            return Err(invalid(
                "dynamics.time_step",
                dt,
                format!(
                    "each particle would collide {per_step:.2} times per step; DSMC needs a small fraction (the mean free time is {:.3})",
                    1.0 / nu0
                ),
                format!("use time_step <= {:.3} (0.01 is the usual choice)", 0.1 / nu0),
            ));
        }
        if per_step > 0.15 {
            warnings.push(format!(
                "dynamics.time_step = {dt}: {per_step:.2} collisions per particle per step, large for DSMC"
            ));
        }
        if g.kind != GeometryKind::Homogeneous {
            // Fraction of particles with |v_x| Δs > Δx for a Maxwellian at T0:
            // libm::erfc(Δx / (Δs √(2T0))); a mixture's fastest species has
            // the largest T_k/(T m_k) of the Maxwellian steady state.
            let fastest = mixture.map_or(1.0, |m| {
                let th = crate::theory::MixtureTheory::new(m, self.system.dimension);
                let t = th.temperature_ratios(d.thermostat.map(|w| w.strength));
                m.species.iter().zip(&t).map(|(s, t)| t / s.mass).fold(0.0, f64::max)
            });
            let t_max = t0.max(rates.steady_temperature(0.0)) * fastest;
            let frac = libm::erfc(layer_width / (dt * (2.0 * t_max).sqrt()));
            if frac > 1e-3 {
                return Err(invalid(
                    "dynamics.time_step",
                    dt,
                    format!(
                        "a fraction {frac:.1e} of the particles would cross more than one layer per step (layer_width = {layer_width})"
                    ),
                    // libm::erfc(3.5) = 7.4e-7: below the warning's 1e-6 as well.
                    format!("use time_step <= {:.4} or wider layers", layer_width / (3.5 * (2.0 * t_max).sqrt())),
                ));
            }
            if frac > 1e-6 {
                warnings.push(format!("a fraction {frac:.1e} of the particles crosses more than one layer per step"));
            }
        }
        let gamma = match d.representation {
            Representation::Steady => {
                let z0 = d.zeta0.unwrap_or(rates.zeta_star);
                if !(z0 >= 0.0 && z0.is_finite()) {
                    return Err(invalid("dynamics.zeta0", z0, "must be >= 0", "leave it out to use ζ*(α)"));
                }
                // Elastic smooth (or perfectly rough) spheres do not cool;
                // elastic spheres of 0 < |β| < 1 do, through their spins.
                if alpha == 1.0 && rates.zeta_star == 0.0 && z0 > 0.0 {
                    return Err(invalid(
                        "dynamics.zeta0",
                        z0,
                        "an elastic gas does not cool, so injected energy would grow without bound",
                        "use zeta0 = 0 or leave it out for alpha = 1",
                    ));
                }
                z0 / 2.0
            }
            Representation::Cooling => {
                if d.zeta0.is_some() {
                    return Err(SceneError::Format(
                        "dynamics.zeta0 is for representation = \"steady\"; a cooling run has no injection".into(),
                    ));
                }
                0.0
            }
        };

        let mut t_max = t0.max(rates.steady_temperature(gamma));
        if let Some(m) = mixture {
            // g_max is of σ_kl^{d−1}|g|, up to this scale times a unit-mass gas's.
            t_max *= m.gmax_scale(self.system.dimension).powi(2);
        }
        check_candidate_budget(particles, layers, g.kind != GeometryKind::Homogeneous, dt, t_max)?;
        Ok((dt, gamma))
    }

    /// `run`: trajectories, checkpoints, durations in steps, the accuracy target.
    fn resolve_run(
        &self,
        t0: f64,
        dt: f64,
        gamma: f64,
        rates: &Rates,
        warnings: &mut Vec<String>,
    ) -> Result<(u64, u64), SceneError> {
        let d = &self.dynamics;
        let r = &self.run;
        if !(r.checkpoint_seconds >= 0.0 && r.checkpoint_seconds.is_finite()) {
            return Err(invalid(
                "run.checkpoint_seconds",
                r.checkpoint_seconds,
                "must be a finite number of seconds >= 0",
                "use 300, or 0 to disable checkpoints",
            ));
        }
        if r.trajectories == 0 {
            return Err(invalid("run.trajectories", 0, "at least one trajectory is needed", "use 1 or more"));
        }
        let equilibrate_steps = self.duration_steps("run.equilibrate", &r.equilibrate, dt, t0, gamma, rates, 0.0)?;
        // The sampling window starts where the equilibration ends: a cooling
        // gas collides more slowly by then.
        let start = equilibrate_steps as f64 * dt;
        let sample_steps = self.duration_steps("run.sample", &r.sample, dt, t0, gamma, rates, start)?;
        // With kicks every K steps, samples (at the ends of both windows
        // too) fall on multiples of K: both are rounded up to whole ones.
        let k = d.thermostat.map_or(1, |t| t.kick_every.max(1));
        let (equilibrate_steps, sample_steps) =
            (equilibrate_steps.next_multiple_of(k), sample_steps.next_multiple_of(k));
        if sample_steps == 0 {
            return Err(invalid("run.sample", "0 steps", "nothing would be sampled", "sample for at least one step"));
        }

        if let Some(t) = &r.target {
            let known = Observable::TARGETS.map(|o| o.name());
            if !known.contains(&t.observable.as_str()) {
                return Err(invalid(
                    "run.target.observable",
                    &t.observable,
                    format!("not an observable a target can follow (one of {})", known.join(", ")),
                    "e.g. target = { observable = \"epsilon\", rel_error = 0.05 }",
                ));
            }
            match (t.rel_error, t.abs_error) {
                (Some(e), None) | (None, Some(e)) if e > 0.0 && e.is_finite() => {}
                _ => {
                    return Err(SceneError::Format(
                        "run.target: give exactly one of rel_error and abs_error, positive (e.g. rel_error = 0.05)"
                            .into(),
                    ));
                }
            }
            if d.representation == Representation::Steady
                && d.splitting == Splitting::Lie
                && matches!(t.observable.as_str(), "temperature" | "energy_per_particle")
                && let Some(rel) = t.rel_error
            {
                let bias = 1.0 - (-(gamma * dt)).exp();
                if rel < bias {
                    warnings.push(format!(
                        "run.target: rel_error = {rel} is below the Lie splitting's known bias of the steady {} (1 − e^(−γΔs) = {bias:.1e}): use splitting = \"strang\" or a smaller time_step",
                        t.observable
                    ));
                }
            }
        }
        Ok((equilibrate_steps, sample_steps))
    }

    /// `observe`: the sampling period, what is sampled, and the reference T_h
    /// of ε (with its error and where it came from).
    fn resolve_observe(
        &self,
        alpha: f64,
        dt: f64,
        geo: &ResolvedGeometry,
        equilibrate_steps: u64,
        sample_steps: u64,
        warnings: &mut Vec<String>,
    ) -> Result<(f64, f64, String), SceneError> {
        let ResolvedGeometry { particles, layers, length, .. } = *geo;
        let (g, d) = (&self.geometry, &self.dynamics);
        let o = &self.observe;
        if o.every == 0 {
            return Err(invalid("observe.every", 0, "the sampling period is in steps and must be >= 1", "use 10"));
        }
        if sample_steps < o.every {
            warnings.push(format!(
                "run.sample is {sample_steps} steps, shorter than observe.every = {}: one sample at the end",
                o.every
            ));
        }
        if g.kind != GeometryKind::Box && o.fields_every > 0 {
            return Err(SceneError::Format(
                "observe.fields_every keeps a box's cell fields; this geometry has none: remove it, or use geometry.kind = \"box\""
                    .into(),
            ));
        }
        if g.kind == GeometryKind::Box && o.profiles {
            return Err(SceneError::Format(
                "observe.profiles is not sampled in a box (its modes and cluster statistics are: observe.modes); set it to false, or use geometry.kind = \"layers\""
                    .into(),
            ));
        }
        if g.kind == GeometryKind::Homogeneous && (o.profiles || o.modes > 0) {
            return Err(SceneError::Format(
                "observe.profiles and observe.modes need geometry.kind = \"layers\"; a homogeneous cell has no positions"
                    .into(),
            ));
        }
        if o.energy_pdf && d.representation == Representation::Cooling && d.thermostat.is_none() {
            return Err(SceneError::Format(
                "observe.energy_pdf needs a steady state: a cooling gas's energy decays, it has no stationary distribution; use dynamics.representation = \"steady\" (or a thermostat)"
                    .into(),
            ));
        }
        if o.velocity_pdf && !self.species.is_empty() {
            return Err(SceneError::Format(
                "observe.velocity_pdf is built for one-component gases (a mixture's marginals would need each species' own temperature): set it to false, or drop the [[species]] tables"
                    .into(),
            ));
        }
        if let Some(b) = geo.grid {
            let widest = b.cells.iter().max().copied().unwrap_or(1);
            let most = widest / 2;
            if o.modes > most {
                return Err(invalid(
                    "observe.modes",
                    o.modes,
                    format!("the box's longest axis has {widest} cells, which resolve {most} modes"),
                    format!("use modes <= {most}"),
                ));
            }
        } else if o.modes as u64 > layers / 2 {
            return Err(invalid(
                "observe.modes",
                o.modes,
                format!("only {} modes are resolved by {layers} layers", layers / 2),
                format!("use modes <= {}", layers / 2),
            ));
        }
        let (reference_temperature, reference_temperature_stderr, reference_source) = match &o.reference {
            Some(p) => {
                let (t, e) = reference::read(p, self.system.dimension, particles, alpha, dt, d.splitting)?;
                (t, e, p.display().to_string())
            }
            None => {
                let t = o.reference_temperature;
                if !(t > 0.0 && t.is_finite()) {
                    return Err(invalid("observe.reference_temperature", t, "must be positive", "use 0.5"));
                }
                (t, 0.0, if t == 0.5 { "theory".into() } else { "scene".into() })
            }
        };
        if g.kind == GeometryKind::Layers && d.representation == Representation::Steady && alpha < 1.0 {
            let hcs = theory::Hcs::new(alpha, self.system.dimension);
            let lc = hcs.critical_length();
            match hcs.energy_relaxation_time(length) {
                None => warnings.push(format!(
                    "L_x = {length:.3} is beyond the first-Sonine L_c = {lc:.3}: expect velocity vortices (the run reports them)"
                )),
                Some(tau) => {
                    let eq = equilibrate_steps as f64 * dt;
                    if eq < 3.0 * tau {
                        warnings.push(format!(
                            "equilibration lasts {eq:.1} time units, under 3 tau_E = {:.1} (tau_E = 1/(2 zeta* dL) at L_x/L_c = {:.3}): near L_c the energy relaxes slowly; equilibrate longer or the run may not be stationary",
                            3.0 * tau,
                            length / lc
                        ));
                    }
                }
            }
        }
        if d.representation == Representation::Steady && d.recentre_every == 0 {
            warnings
                .push("dynamics.recentre_every = 0: the total momentum is amplified by e^{γs} without bound".into());
        }

        Ok((reference_temperature, reference_temperature_stderr, reference_source))
    }

    /// The steps of duration `d` of a run that has gone on for a time
    /// `start` before it begins.
    #[allow(clippy::too_many_arguments)]
    fn duration_steps(
        &self,
        field: &'static str,
        d: &Duration,
        dt: f64,
        t0: f64,
        gamma: f64,
        rates: &Rates,
        start: f64,
    ) -> Result<u64, SceneError> {
        let given = [d.time.is_some(), d.collisions_per_particle.is_some(), d.steps.is_some()];
        if given.iter().filter(|g| **g).count() != 1 {
            return Err(SceneError::Format(format!(
                "{field}: give exactly one of time, collisions_per_particle, steps (e.g. {field} = {{ collisions_per_particle = 100 }})"
            )));
        }
        if let Some(s) = d.steps {
            return Ok(s);
        }
        let (value, time) = if let Some(t) = d.time {
            (t, t)
        } else {
            let c = d.collisions_per_particle.unwrap();
            (c, rates.time_for_collisions(c, t0, gamma, start))
        };
        if !(value >= 0.0 && value.is_finite()) {
            return Err(invalid(field, value, "a duration must be a finite number >= 0", "use e.g. 100"));
        }
        let steps = (time / dt).ceil();
        if steps > 1e12 {
            return Err(invalid(field, value, "more than 10^12 steps", "shorten the run or raise time_step"));
        }
        Ok(steps as u64)
    }
}

/// The strain a Δs per step above which a sheared scene is warned.
const SHEAR_STRAIN_PER_STEP: f64 = 0.05;

/// The theory's rates for a scene: collision frequency ν* and reduced
/// cooling rate ζ* (first-Sonine ζ*(α) of smooth spheres, the white-noise
/// one with a thermostat, the Maxwellian rough-sphere ζ*_tr when rough),
/// and the thermostat's steady temperature, for the checks and the
/// conversions of durations.
pub(super) struct Rates {
    nu_star: f64,
    /// ν* of the species that collides most often (ν* for one component).
    nu_fastest: f64,
    zeta_star: f64,
    /// The white-noise steady temperature (the smooth-sphere theory's, also
    /// for rough spheres, where it is an estimate).
    white_noise: Option<f64>,
    /// A sheared gas's steady temperature (linear Grad's, docs/method.md §13).
    shear: Option<f64>,
}

impl Rates {
    fn new(hcs: &theory::Hcs, roughness: Option<Roughness>, thermostat: Option<Thermostat>, particles: u64) -> Rates {
        let alpha = hcs.alpha;
        let zeta_star = match (roughness, thermostat) {
            (Some(r), _) => r.theory(alpha).zeta_star(),
            (None, Some(_)) => hcs.zeta_star_white_noise(),
            (None, None) => hcs.zeta_star(),
        };
        Rates {
            nu_star: hcs.collision_frequency(),
            nu_fastest: hcs.collision_frequency(),
            zeta_star,
            white_noise: thermostat.map(|t| hcs.white_noise_temperature(t.strength, particles as f64)),
            shear: None,
        }
    }

    /// A mixture's (docs/method.md §12): the Maxwellian HCS ζ* and ν*, and
    /// for the time-step check the collision frequency of the species that
    /// collides most often.
    fn of_mixture(m: &crate::species::Mixture, d: Dimension, thermostat: Option<Thermostat>) -> Rates {
        let th = theory::MixtureTheory::new(m, d);
        let h = th.hcs();
        let fastest = h.species_collision_frequency.iter().copied().fold(0.0, f64::max);
        // The thermostat's steady T = Σ x_k T_k (equal force variance).
        let white_noise = thermostat.map(|t| {
            let temps = th.white_noise(t.strength).0;
            temps.iter().zip(m.fractions()).map(|(t, x)| t * x).sum()
        });
        Rates { nu_star: h.collision_frequency, nu_fastest: fastest, zeta_star: h.zeta_star, white_noise, shear: None }
    }

    /// The temperature the run settles at: the thermostat's, the shear's, or the steady
    /// representation's T_st = (ζ0/ζ*)²/2 for γ = ζ0/2 > 0; 0 for free cooling.
    fn steady_temperature(&self, gamma: f64) -> f64 {
        match self.white_noise.or(self.shear) {
            Some(t) => t,
            None if gamma > 0.0 && self.zeta_star > 0.0 => (2.0 * gamma / self.zeta_star).powi(2) / 2.0,
            None => 0.0,
        }
    }

    /// Time for `c` collisions per particle from a time `start` into the
    /// run, see [`time_for_collisions`]; with a thermostat at its steady
    /// temperature. A freely cooling gas has made c(start) collisions by
    /// then, so the time is t(c(start) + c) − start.
    fn time_for_collisions(&self, c: f64, t0: f64, gamma: f64, start: f64) -> f64 {
        match self.white_noise.or(self.shear) {
            Some(t) => c / (self.nu_star * (2.0 * t).sqrt()),
            None if gamma > 0.0 || start == 0.0 => time_for_collisions(c, self.nu_star, self.zeta_star, t0, gamma),
            None => {
                let before = collisions_in(start, self.nu_star, self.zeta_star, t0);
                time_for_collisions(before + c, self.nu_star, self.zeta_star, t0, gamma) - start
            }
        }
    }
}

/// Time for `c` collisions per particle, given the theory's ν* and ζ*.
/// Steady: the temperature sits at T_st ≈ T0 only once equilibrated; we use
/// ν*·√(2·T_st) with T_st = (ζ0/ζ*)²/2. Cooling: Haff's law gives
/// c(t) = (2ν0/ζ0) ln(1 + ζ0 t/2), so t = (2/ζ0)(e^{c ζ0/(2ν0)} − 1).
pub fn time_for_collisions(c: f64, nu_star: f64, zeta_star: f64, t0: f64, gamma: f64) -> f64 {
    if gamma > 0.0 {
        let t_st = (2.0 * gamma / zeta_star).powi(2) / 2.0;
        return c / (nu_star * (2.0 * t_st).sqrt());
    }
    let v0 = (2.0 * t0).sqrt();
    let nu0 = nu_star * v0;
    let zeta0 = zeta_star * v0;
    if zeta0 == 0.0 { c / nu0 } else { (2.0 / zeta0) * ((c * zeta0 / (2.0 * nu0)).exp() - 1.0) }
}

/// Collisions per particle of a freely cooling gas in its first time `t`
/// (Haff's law, the inverse of [`time_for_collisions`]):
/// c(t) = (2ν0/ζ0) ln(1 + ζ0 t/2), ν0 t when ζ0 = 0.
pub fn collisions_in(t: f64, nu_star: f64, zeta_star: f64, t0: f64) -> f64 {
    let v0 = (2.0 * t0).sqrt();
    let (nu0, zeta0) = (nu_star * v0, zeta_star * v0);
    if zeta0 == 0.0 { nu0 * t } else { (2.0 * nu0 / zeta0) * (0.5 * zeta0 * t).ln_1p() }
}

/// Initial |g|_max of a layer: 5 √(4T). Each component of g = v_i − v_j has
/// variance 2T, so this is 5√2 ≈ 7.1 standard deviations of one component,
/// or 2.9 times the root-mean-square |g| = √(6T); the engines raise the
/// running bound from there when a larger |g| is seen.
pub fn initial_gmax(temperature: f64) -> f64 {
    5.0 * (2.0 * 2.0 * temperature).sqrt()
}

/// Margin of the candidate budget for g_max raises above its initial value.
const CANDIDATE_MARGIN: f64 = 2.0;

/// The NTC candidates of one layer in one step, N_c (N_c − 1) π g_max Δs /
/// (2 N̄_c), must stay below [`rng::MAX_CANDIDATES`] (the random-number
/// blocks of its sequences); a layer beyond it stops the run as diverged.
/// Checked for the fullest layer (N̄_c + 5√N̄_c of a Poisson occupancy; all N
/// in the homogeneous cell) at `temperature`, the larger of T0 and the
/// steady temperature, with a margin of [`CANDIDATE_MARGIN`] for g_max raises.
/// N of `m` cells (layers or a box's): `geometry.particles`, or
/// `particles_per_cell` (default 100) times m; refused below 2 per cell on
/// average, a warning below 10.
fn particles_in_cells(g: &Geometry, m: f64, cell: &str, warnings: &mut Vec<String>) -> Result<u64, SceneError> {
    let (n, nbar, field) = match g.particles {
        Some(n) => (n, n as f64 / m, "geometry.particles"),
        None => {
            let nbar = g.particles_per_cell.unwrap_or(100);
            (nbar * m as u64, nbar as f64, "geometry.particles_per_cell")
        }
    };
    if nbar < 2.0 {
        return Err(invalid(
            field,
            if g.particles.is_some() { n } else { nbar as u64 },
            format!("a DSMC cell needs at least 2 particles on average to have collision pairs (N/M = {nbar})"),
            format!("use 20 or more per {cell} (the paper uses 100)"),
        ));
    }
    if nbar < 10.0 {
        warnings.push(format!("{nbar} particles per {cell} is small: DSMC correlations grow as 1/N̄_c"));
    }
    check_particles(field, n)?;
    Ok(n)
}

fn check_candidate_budget(
    particles: u64,
    layers: u64,
    layered: bool,
    dt: f64,
    temperature: f64,
) -> Result<(), SceneError> {
    let mean = particles as f64 / layers as f64;
    let fullest = if layered { (mean + 5.0 * mean.sqrt()).min(particles as f64) } else { mean };
    let gmax = initial_gmax(temperature);
    let expected = fullest * (fullest - 1.0) * gmax * std::f64::consts::PI * dt / (2.0 * mean);
    let budget = rng::MAX_CANDIDATES as f64 / CANDIDATE_MARGIN;
    if expected > budget {
        let per_layer =
            if layered { "particles per layer (geometry.particles_per_cell)" } else { "geometry.particles" };
        return Err(invalid(
            "dynamics.time_step",
            dt,
            format!(
                "the fullest layer ({fullest:.0} particles) would draw about {expected:.2e} collision candidates per step; the random-number budget allows {} per layer and step ({budget:.2e} with the margin for g_max raises)",
                rng::MAX_CANDIDATES
            ),
            format!(
                "use time_step <= {:.2e}, fewer {per_layer}, or layers (geometry.kind = \"layers\") to split the cell",
                dt * budget / expected
            ),
        ));
    }
    Ok(())
}

fn check_particles(field: &'static str, n: u64) -> Result<(), SceneError> {
    if n < 2 {
        return Err(invalid(field, n, "at least 2 particles are needed for a collision", "use 1000 or more"));
    }
    // Particle indices (and the random streams' particle keys) are 32 bits;
    // whether the run fits in memory is the engine's check.
    if n > u32::MAX as u64 {
        return Err(invalid(
            field,
            n,
            "more than 2^32 - 1 particles per trajectory (particles are numbered in 32 bits)",
            "use fewer particles and more trajectories",
        ));
    }
    Ok(())
}
