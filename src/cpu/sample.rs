//! Stage `sample`: the reductions a scene asks for, over one trajectory
//! (docs/method.md §4). Totals are accumulated in f64.
//!
//! - E = Σ w²/2 and P = Σ w, always (w_z = 0 for disks);
//! - Σ c², Σ c⁴ with c = w − P/N, when moments are sampled;
//! - per cell: count, mass, Σ m v, Σ w²/2, when profiles or modes are
//!   sampled (the cell assignment is that of the last binning; Σ m v = Σ √m w
//!   and each species' count per cell for a mixture);
//! - Σ s², Σ s⁴ and Σ c² s² of rough spheres' spins s;
//! - a mixture's count, Σ w, Σ w², Σ w⁴ per species (w = √m v stored).
//! - the velocity marginals' histograms when asked ([`crate::velocity_pdf`]);
//! - a sheared gas's kinetic stresses Σ c_a c_b (xx, yy, zz, xy, xz, yz)
//!   and Σ c_a⁴ per axis; in a box, also each cell's Σ c_a c_b about the
//!   cell's own mean velocity.

use super::{Particles, Real};
use crate::dimension::Dimension;
use crate::engine::{CellSums, STRESS_PAIRS, SpeciesSums, TrajSample};
use crate::plan::SampleSpec;

pub fn sample<R: Real>(p: &Particles<R>, offsets: &[u32], spec: &SampleSpec) -> TrajSample {
    sample_species(p, offsets, spec, &[])
}

/// [`sample`] of a mixture whose species have these masses (none for one component).
pub fn sample_species<R: Real>(p: &Particles<R>, offsets: &[u32], spec: &SampleSpec, masses: &[f64]) -> TrajSample {
    match p.velocity_dimension() {
        Dimension::Three => sample_in::<R, 3>(p, offsets, spec, masses),
        Dimension::Two => sample_in::<R, 2>(p, offsets, spec, masses),
    }
}

/// Particle i's velocity in f64 for D stored components (v_z = 0 for disks),
/// compiled per D so that spheres read v_z as they always did.
#[inline(always)]
fn velocity<R: Real, const D: usize>(p: &Particles<R>, i: usize) -> [f64; 3] {
    [p.vx[i].f64(), p.vy[i].f64(), if D == 3 { p.vz[i].f64() } else { 0.0 }]
}

/// [`sample`] for particles of D velocity components.
fn sample_in<R: Real, const D: usize>(
    p: &Particles<R>,
    offsets: &[u32],
    spec: &SampleSpec,
    masses: &[f64],
) -> TrajSample {
    let mut s = TrajSample::default();
    let n = p.vx.len();
    for i in 0..n {
        let [a, b, c] = velocity::<R, D>(p, i);
        s.momentum[0] += a;
        s.momentum[1] += b;
        s.momentum[2] += c;
        s.energy += 0.5 * (a * a + b * b + c * c);
    }
    if spec.moments {
        let w = s.momentum.map(|q| q / n as f64);
        for i in 0..n {
            let v = velocity::<R, D>(p, i);
            let (a, b, c) = (v[0] - w[0], v[1] - w[1], v[2] - w[2]);
            let c2 = a * a + b * b + c * c;
            s.c2 += c2;
            s.c4 += c2 * c2;
        }
    }
    if spec.spins {
        let w = s.momentum.map(|q| q / n as f64);
        for i in 0..n {
            let (a, b, c) = (p.sx[i].f64(), p.sy[i].f64(), p.sz[i].f64());
            let s2 = a * a + b * b + c * c;
            s.spin.s2 += s2;
            s.spin.s4 += s2 * s2;
            let (a, b, c) = (p.vx[i].f64() - w[0], p.vy[i].f64() - w[1], p.vz[i].f64() - w[2]);
            s.spin.c2s2 += (a * a + b * b + c * c) * s2;
        }
    }
    if spec.stress {
        // Σ c_a c_b about the centre-of-mass velocity.
        let w = s.momentum.map(|q| q / n as f64);
        for i in 0..n {
            let v = velocity::<R, D>(p, i);
            let c = [v[0] - w[0], v[1] - w[1], v[2] - w[2]];
            for (q, (a, b)) in s.stress.iter_mut().zip(STRESS_PAIRS) {
                *q += c[a] * c[b];
            }
            for (q, c) in s.axis4.iter_mut().zip(c) {
                *q += c * c * c * c;
            }
        }
    }
    if spec.velocity_pdf {
        s.velocity_pdf = crate::velocity_pdf::sample_sums(p.velocity_dimension(), n, |i| velocity::<R, D>(p, i));
    }
    if spec.species > 0 {
        s.species = vec![SpeciesSums::default(); spec.species];
        for i in 0..n {
            let v = velocity::<R, D>(p, i);
            let q = &mut s.species[p.species[i] as usize];
            let w2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
            q.count += 1.0;
            (0..3).for_each(|c| q.w[c] += v[c]);
            q.w2 += w2;
            q.w4 += w2 * w2;
        }
    }
    if spec.stress && spec.cell_sums {
        s.cell_stress = (0..offsets.len() - 1)
            .map(|l| {
                let (a, b) = (offsets[l] as usize, offsets[l + 1] as usize);
                let (mut w, mut q) = ([0.0; 3], [0.0; 6]);
                for i in a..b {
                    let v = velocity::<R, D>(p, i);
                    (0..3).for_each(|c| w[c] += v[c]);
                    for (q, (x, y)) in q.iter_mut().zip(STRESS_PAIRS) {
                        *q += v[x] * v[y];
                    }
                }
                // Σ c_a c_b = Σ w_a w_b − P_a P_b/n_c about the cell's mean.
                let n = ((b - a) as f64).max(1.0);
                for (q, (x, y)) in q.iter_mut().zip(STRESS_PAIRS) {
                    *q -= w[x] * w[y] / n;
                }
                q
            })
            .collect();
    }
    if spec.cell_sums && masses.is_empty() {
        let m = offsets.len() - 1;
        s.cells = (0..m)
            .map(|l| {
                let mut ls = CellSums::default();
                for i in offsets[l] as usize..offsets[l + 1] as usize {
                    let [a, b, c] = velocity::<R, D>(p, i);
                    ls.count += 1.0;
                    ls.momentum[0] += a;
                    ls.momentum[1] += b;
                    ls.momentum[2] += c;
                    ls.kinetic += 0.5 * (a * a + b * b + c * c);
                }
                ls.mass = ls.count;
                ls
            })
            .collect();
    } else if spec.cell_sums {
        let (m, k) = (offsets.len() - 1, masses.len());
        let root: Vec<f64> = masses.iter().map(|m| m.sqrt()).collect();
        s.cell_species = vec![0.0; m * k];
        s.cells = (0..m)
            .map(|l| {
                let mut ls = CellSums::default();
                for i in offsets[l] as usize..offsets[l + 1] as usize {
                    let [a, b, c] = velocity::<R, D>(p, i);
                    let q = p.species[i] as usize;
                    ls.count += 1.0;
                    ls.mass += masses[q];
                    ls.momentum[0] += root[q] * a;
                    ls.momentum[1] += root[q] * b;
                    ls.momentum[2] += root[q] * c;
                    ls.kinetic += 0.5 * (a * a + b * b + c * c);
                    s.cell_species[l * k + q] += 1.0;
                }
                ls
            })
            .collect();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stress branch's sums are about the mean velocity: v_x = 3 ± 1
    /// and v_y = ±2 in turn give Σc_x² = N, Σc_x⁴ = N, Σc_y⁴ = 16N and
    /// Σc_x c_y = 2N (so K_x = N·N/(3N²) − 1 = −2/3, a two-point marginal).
    #[test]
    fn the_stress_sums_are_about_the_mean() {
        let n = 8;
        let mut p = Particles::<f64>::at_rest(n, 0, false);
        for i in 0..n {
            let s = if i % 2 == 0 { 1.0 } else { -1.0 };
            (p.vx[i], p.vy[i]) = (3.0 + s, 2.0 * s);
        }
        let spec = SampleSpec {
            moments: false,
            cell_sums: false,
            spins: false,
            species: 0,
            stress: true,
            velocity_pdf: false,
        };
        let t = sample(&p, &[0, n as u32], &spec);
        let nf = n as f64;
        assert_eq!((t.stress[0], t.stress[1], t.stress[3]), (nf, 4.0 * nf, 2.0 * nf));
        assert_eq!(t.axis4, [nf, 16.0 * nf, 0.0]);
        let k = t.axis4[0] * nf / (3.0 * t.stress[0] * t.stress[0]) - 1.0;
        assert!((k + 2.0 / 3.0).abs() < 1e-15);
        // As two cells of 4, the second moved by +5 in v_x: each cell's
        // stresses about its own mean are the same, Σc_x² = 4 in each,
        // while the whole's Σc_x² gains the cells' spread, 8 · 2.5².
        (4..n).for_each(|i| p.vx[i] += 5.0);
        let t = sample(&p, &[0, 4, 8], &SampleSpec { cell_sums: true, ..spec });
        assert_eq!(t.cell_stress.len(), 2);
        for q in &t.cell_stress {
            assert_eq!((q[0], q[1], q[3]), (4.0, 16.0, 8.0));
        }
        assert_eq!(t.stress[0], 8.0 + 8.0 * 2.5 * 2.5);
    }
}
