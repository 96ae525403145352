//! The spatial domain of a trajectory (docs/method.md §2): the cells in which
//! NTC collision pairs are selected, which cell a position lies in, the
//! free-flight position update with its periodic wrap, the cells' centres and
//! volumes, and the wave vectors of the domain's hydrodynamic modes.
//!
//! - [`Domain::Single`]: one spatially homogeneous cell. Positions are
//!   neither stored nor moved; every pair of the trajectory is a candidate.
//! - [`Domain::Slabs`]: the periodic interval [0, L_x) cut into M slabs
//!   ("layers") of width Δx = L_x/M normal to x. Only x is stored: the gas is
//!   homogeneous across a slab, and the modes are k_n = 2πn/L_x along x.
//!
//! Particles store the position components [`Domain::dimensions`] says (none
//! or x), so a domain with more dimensions adds position arrays and touches
//! no collision code: the collide stage sees only cells (offsets into the
//! particles sorted by cell).

use crate::real::Real;
use serde::{Deserialize, Serialize};

/// Where the particles of a trajectory live.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Domain {
    /// One homogeneous cell, without positions.
    Single,
    /// M periodic slabs normal to x.
    Slabs(Slabs),
}

/// M slabs of width Δx over the periodic interval [0, L_x), L_x = M Δx.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Slabs {
    /// M (1 or more: a layered scene may have a single slab, which still streams).
    pub cells: u32,
    /// Δx.
    pub width: f64,
    /// L_x.
    pub length: f64,
}

impl Slabs {
    /// The slab of position x: floor(x/Δx), clamped (x < L_x holds after the
    /// wrap, but x/Δx may round up to M). `inv_width` is 1/Δx in the
    /// engine's precision, as [`Slabs::inv_width`] gives it.
    #[inline(always)]
    pub fn cell_of<R: Real>(x: R, inv_width: R, cells: u32) -> u32 {
        ((x * inv_width).f64() as u32).min(cells - 1)
    }

    /// 1/Δx in precision R.
    pub fn inv_width<R: Real>(&self) -> R {
        R::of(1.0 / self.width)
    }

    /// x + w·drift wrapped into [0, L): the position update of the stream
    /// stage. Exact for any displacement, one compare in the usual case
    /// |w drift| < L (the same formula as shaders/stream.wgsl).
    #[inline(always)]
    pub fn moved<R: Real>(x: R, w: R, drift: R, length: R) -> R {
        let mut y = x + w * drift;
        if y < R::ZERO || y >= length {
            y = y - (y / length).floor() * length;
            if y >= length || y < R::ZERO {
                y = R::ZERO;
            }
        }
        y
    }
}

impl Domain {
    /// The number of cells.
    pub fn cells(&self) -> u32 {
        match self {
            Domain::Single => 1,
            Domain::Slabs(s) => s.cells,
        }
    }

    /// The position components a particle stores (0: none, 1: x).
    pub fn dimensions(&self) -> usize {
        match self {
            Domain::Single => 0,
            Domain::Slabs(_) => 1,
        }
    }

    /// Whether particles have positions (which then stream and are binned).
    pub fn has_positions(&self) -> bool {
        self.dimensions() > 0
    }

    /// The slabs, if this domain is one.
    pub fn slabs(&self) -> Option<&Slabs> {
        match self {
            Domain::Single => None,
            Domain::Slabs(s) => Some(s),
        }
    }

    /// L_x of slabs; 0 for a single cell (which has no extent).
    pub fn length(&self) -> f64 {
        self.slabs().map_or(0.0, |s| s.length)
    }

    /// The fraction of the domain's volume that cell `c` is (all cells are
    /// equal: 1/M).
    pub fn cell_volume_fraction(&self, _cell: u32) -> f64 {
        1.0 / self.cells() as f64
    }

    /// The centre of cell `c` (the origin for a single cell; ((c + ½)Δx, 0, 0)
    /// for slabs).
    pub fn cell_centre(&self, c: u32) -> [f64; 3] {
        match self {
            Domain::Single => [0.0; 3],
            Domain::Slabs(s) => [(c as f64 + 0.5) * s.width, 0.0, 0.0],
        }
    }

    /// The `count` smallest wave vectors of the domain's modes: k_n = 2πn/L_x
    /// x̂, n = 1 … count, for slabs; none for a single cell.
    pub fn wave_vectors(&self, count: u32) -> Vec<[f64; 3]> {
        match self {
            Domain::Single => Vec::new(),
            Domain::Slabs(s) => (1..=count).map(|n| [std::f64::consts::TAU * n as f64 / s.length, 0.0, 0.0]).collect(),
        }
    }

    /// Whether a stored position lies inside the domain (positions are
    /// given as one slice per dimension, particle `i`).
    pub fn contains(&self, position: &[f64]) -> bool {
        match self {
            Domain::Single => position.is_empty(),
            Domain::Slabs(s) => position.len() == 1 && (0.0..s.length).contains(&position[0]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slabs_own_cells_centres_and_modes() {
        let d = Domain::Slabs(Slabs { cells: 4, width: 0.5, length: 2.0 });
        assert_eq!((d.cells(), d.dimensions(), d.length()), (4, 1, 2.0));
        assert_eq!(d.cell_centre(1), [0.75, 0.0, 0.0]);
        assert_eq!(d.cell_volume_fraction(3), 0.25);
        let k = d.wave_vectors(2);
        assert_eq!(k.len(), 2);
        assert!((k[1][0] - 2.0 * std::f64::consts::PI).abs() < 1e-15);
        assert_eq!(Slabs::cell_of(1.99f64, 2.0, 4), 3);
        assert_eq!(Slabs::cell_of(2.0f64, 2.0, 4), 3, "x/Δx rounding up to M is clamped");
        assert!(d.contains(&[1.0]) && !d.contains(&[2.0]) && !d.contains(&[]));
        let single = Domain::Single;
        assert_eq!((single.cells(), single.dimensions(), single.has_positions()), (1, 0, false));
        assert!(single.wave_vectors(3).is_empty() && single.contains(&[]));
    }

    #[test]
    fn the_wrap_is_periodic_for_any_displacement() {
        assert!((Slabs::moved(0.1f64, -23.0, 1.0, 1.0) - 0.1).abs() < 1e-12);
        assert_eq!(Slabs::moved(0.5f64, 0.25, 1.0, 1.0), 0.75);
        let y = Slabs::moved(0.9f64, 0.2, 1.0, 1.0);
        assert!((y - 0.1).abs() < 1e-12 && (0.0..1.0).contains(&y));
    }
}
