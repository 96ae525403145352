//! The sums of one block of samples ([`BlockSums`]): what every
//! steady-state observable is a function of, and what the jackknife
//! deletes block by block. The scalar sums are declared once, in the
//! [`block_sums!`] list, from which the struct and its field-wise
//! arithmetic are generated.

use crate::engine::CellSums;
use crate::stats;
use serde::{Deserialize, Serialize};

/// Declares [`BlockSums`]: its scalar sums (each an f64 summed over the
/// block's samples), after them its vector sums (each a `Vec<f64>` summed
/// element by element) and then the per-cell sums; and the arrays of the
/// scalars and vectors by value and by reference, so that adding or
/// subtracting blocks names no scalar or vector by hand.
macro_rules! block_sums {
    ($(#[$m:meta])* pub struct $name:ident {
        $($(#[doc = $d:literal])* $f:ident,)+
        ;
        $($(#[doc = $vd:literal])* $v:ident,)*
        ;
        $($(#[doc = $od:literal])* $o:ident: $ot:ty,)*
    }) => {
        $(#[$m])*
        pub struct $name {
            $($(#[doc = $d])* pub $f: f64,)+
            $($(#[doc = $vd])* pub $v: Vec<f64>,)*
            $($(#[doc = $od])* pub $o: $ot,)*
        }

        impl $name {
            /// The number of scalar sums.
            pub const SCALARS: usize = [$(stringify!($f)),+].len();

            fn scalars(&self) -> [f64; Self::SCALARS] {
                [$(self.$f),+]
            }

            fn scalars_mut(&mut self) -> [&mut f64; Self::SCALARS] {
                [$(&mut self.$f),+]
            }

            fn vectors(&self) -> [&Vec<f64>; Self::VECTORS] {
                [$(&self.$v),*]
            }

            fn vectors_mut(&mut self) -> [&mut Vec<f64>; Self::VECTORS] {
                [$(&mut self.$v),*]
            }

            /// The number of vector sums (each element summed like a scalar).
            pub const VECTORS: usize = [$(stringify!($v)),*].len();
        }
    };
}

block_sums! {
    /// The sums of one block over its samples in the sampling window (e =
    /// E/N per particle).
    #[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
    pub struct BlockSums {
        /// Blocks summed (1 in each block): turns a sum over the blocks into a
        /// mean per block, which is what the jackknife can be applied to.
        blocks,
        /// Samples.
        samples,
        /// Σ e.
        energy,
        /// Σ e².
        energy2,
        /// Σ (Σc²)/N; in a cooling run in units of each sample's own v_T² =
        /// 2T (a cooling gas is not stationary).
        c2,
        /// Σ (Σc⁴)/N, likewise.
        c4,
        /// Σ T.
        temperature,
        /// The sums of the [`crate::state::Counters`]: energy lost.
        loss,
        /// Σ E Δs.
        energy_time,
        /// Σ E v_T Δs.
        energy_speed_time,
        /// Collisions.
        collisions,
        /// Σ v_T Δs.
        speed_time,
        /// Rough spheres (0 for smooth ones): Σ T_rot.
        rot_temperature,
        /// Σ T_rot/T_tr.
        temperature_ratio,
        /// Σ (Σs²)/N (a cooling run's in units of each sample's T_rot/κ).
        s2,
        /// Σ (Σs⁴)/N, likewise.
        s4,
        /// Σ (Σc²s²)/N, likewise.
        c2s2,
        /// The rotational counters: rotational energy lost.
        rot_loss,
        /// Σ E_rot Δs.
        rot_energy_time,
        /// A box's grid observables ([`super::grid`]; 0 elsewhere): Σ of
        /// the flow's share of the kinetic energy.
        flow_fraction,
        /// Σ enstrophy.
        enstrophy,
        /// Σ variance of the cell density.
        density_variance,
        /// Σ share of the cells in the largest dense cluster.
        largest_cluster,
        /// A mixture's box: Σ of the first species' segregation index
        /// ([`super::grid`]).
        segregation,
        /// Σ particles of the first species in the dense cells (n_c > 2N̄_c).
        dense_first_species,
        /// Σ particles in the dense cells.
        dense_particles,
        /// A sheared gas (docs/method.md §13; 0 otherwise): Σ P*_xx =
        /// ⟨c_x²⟩/T per sample.
        pressure_xx,
        /// Σ P*_yy.
        pressure_yy,
        /// Σ P*_zz.
        pressure_zz,
        /// Σ P*_xy.
        pressure_xy,
        /// Σ a* = a/ν₀(T).
        reduced_shear_rate,
        /// Σ K_x = ⟨c_x⁴⟩/(3⟨c_x²⟩²) − 1 per sample: the x marginal's
        /// a2-like cumulant (0 for a Gaussian).
        cumulant_x,
        /// Σ K_y.
        cumulant_y,
        /// Σ K_z.
        cumulant_z,
        ;
        /// Σ |ω_k⊥|² per sampled mode (the domain's wave vectors, in order);
        /// in a box, the 1 + d powers of each grid mode ([`super::grid::FIELDS`]).
        modes,
        /// A mixture's, three per species k: Σ T_k, Σ ⟨w²⟩_k, Σ ⟨w⁴⟩_k (w =
        /// √m v; a cooling run's moments in units of each sample's 2T_k, as c2, c4).
        species,
        /// A mixture's collisions of species k with l (K × K row-major, at k ≤ l).
        pair_collisions,
        /// A mixture's Σ ΔE_k per species: its kinetic-energy change in collisions.
        species_energy,
        /// A mixture's Σ particles of each species per cell (cells × K) when profiles are sampled.
        cell_species,
        /// The velocity marginals' sums when asked (`observe.velocity_pdf`;
        /// [`crate::velocity_pdf::sample_sums`]).
        velocity_pdf,
        ;
        /// Per cell when profiles are sampled: Σ count, Σ momentum, Σ kinetic energy.
        cells: Vec<CellSums>,
    }
}

fn cell_values(l: &CellSums) -> [f64; 6] {
    [l.count, l.mass, l.momentum[0], l.momentum[1], l.momentum[2], l.kinetic]
}

fn cell_values_mut(l: &mut CellSums) -> [&mut f64; 6] {
    let [a, b, c] = &mut l.momentum;
    [&mut l.count, &mut l.mass, a, b, c, &mut l.kinetic]
}

impl BlockSums {
    /// Adds one sample's sums of a cell.
    pub fn add_cells(&mut self, cells: &[CellSums]) {
        for (q, ls) in self.cells.iter_mut().zip(cells) {
            for (t, x) in cell_values_mut(q).into_iter().zip(cell_values(ls)) {
                *t += x;
            }
        }
    }
}

impl stats::Sums for BlockSums {
    fn add(&mut self, o: &Self) {
        for (t, x) in self.scalars_mut().into_iter().zip(o.scalars()) {
            *t += x;
        }
        for (t, x) in self.vectors_mut().into_iter().zip(o.vectors()) {
            t.add(x);
        }
        self.add_cells(&o.cells);
    }

    fn set_difference(&mut self, a: &Self, b: &Self) {
        for ((l, t), x) in self.scalars_mut().into_iter().zip(a.scalars()).zip(b.scalars()) {
            *l = t - x;
        }
        for ((l, t), x) in self.vectors_mut().into_iter().zip(a.vectors()).zip(b.vectors()) {
            l.set_difference(t, x);
        }
        for ((l, t), x) in self.cells.iter_mut().zip(&a.cells).zip(&b.cells) {
            for ((l, t), x) in cell_values_mut(l).into_iter().zip(cell_values(t)).zip(cell_values(x)) {
                *l = t - x;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::Sums;

    /// Every scalar takes part in the arithmetic: a block with each field
    /// set to its position adds and subtracts field by field.
    #[test]
    fn every_scalar_sum_is_added_and_subtracted() {
        let mut a = BlockSums::default();
        for (k, f) in a.scalars_mut().into_iter().enumerate() {
            *f = k as f64 + 1.0;
        }
        let mut sum = a.clone();
        sum.add(&a);
        assert_eq!(sum.scalars().to_vec(), a.scalars().iter().map(|x| 2.0 * x).collect::<Vec<_>>());
        let mut d = BlockSums::default();
        d.set_difference(&sum, &a);
        assert_eq!(d, a);
        assert_eq!(BlockSums::SCALARS, 34);
        // And every vector, element by element.
        let mut v = BlockSums::default();
        for (k, f) in v.vectors_mut().into_iter().enumerate() {
            *f = vec![k as f64 + 1.0, -(k as f64)];
        }
        let mut w = v.clone();
        w.add(&v);
        for (k, f) in w.vectors().into_iter().enumerate() {
            assert_eq!(*f, vec![2.0 * (k as f64 + 1.0), -2.0 * k as f64]);
        }
        let mut d = v.clone();
        d.set_difference(&w, &v);
        assert_eq!(d, v);
        assert_eq!(BlockSums::VECTORS, 6);
    }
}
