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
//! - [`Domain::Box`]: the periodic box L_x × L_y × L_z cut into
//!   n_x × n_y × n_z cells; positions (x, y, z). A box one cell across
//!   (n_y = n_z = 1) is the column of slabs; n_z = 1 is a quasi-2D sheet
//!   (still spheres). A planar box ([`BoxGrid::planar`], hard disks) is
//!   L_x × L_y in n_x × n_y cells with positions (x, y) only; it is held
//!   as a box of one cell of unit depth in z, so every per-axis loop and
//!   the cell index are those of the 3D box.
//!
//! A box's faces join by its [`Boundary`]: all periodic, or (uniform shear
//! flow, docs/method.md §13) Lees–Edwards in y, the images above and below
//! sliding at ±a L_y along x; both engines' stream stages move a particle
//! by [`LeesEdwards::moved`] (its WGSL twin `lees_edwards` in
//! shaders/shared/flight.wgsl) instead of the per-axis wrap.
//!
//! Particles store the position components [`Domain::dimensions`] says (none,
//! x, (x, y) or (x, y, z)), so a domain with more dimensions adds position arrays and touches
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
    /// A periodic box of n_x × n_y × n_z cells.
    Box(BoxGrid),
}

/// The periodic box [0, L_x) × [0, L_y) × [0, L_z) in n_x × n_y × n_z equal
/// cells; cell (i, j, k) has index i + n_x (j + n_y k).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoxGrid {
    /// (n_x, n_y, n_z), each 1 or more (n_z = 1 in a planar box).
    pub cells: [u32; 3],
    /// (L_x, L_y, L_z) (L_z = 1 in a planar box: cells of unit depth).
    pub length: [f64; 3],
    /// The cell's sides L/n.
    pub width: [f64; 3],
    /// The axes particles have positions on: 3, or 2 in a planar box.
    pub axes: usize,
    /// How the faces join.
    pub boundary: Boundary,
}

/// How a box's faces join.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Boundary {
    /// Every axis periodic.
    #[default]
    Periodic,
    /// Lees–Edwards in y for the flow u_x = a (y − L_y/2), x and z periodic.
    LeesEdwards(LeesEdwards),
}

/// Lees–Edwards boundaries (Lees and Edwards 1972; docs/method.md §13): the
/// periodic images above and below the box move at ±a L_y along x, so the
/// image above is shifted by δ(t) = a L_y t mod L_x. Velocities are stored
/// peculiar, V = v − u(y) with u_x = a (y − L_y/2): a particle that leaves
/// through y = L_y re-enters at y − L_y with x − δ and lab velocity
/// v_x − a L_y, that is, the same V; only x is shifted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeesEdwards {
    /// a.
    pub rate: f64,
}

/// One sheared flight's constants in the engine's precision
/// ([`LeesEdwards::flight`]).
#[derive(Clone, Copy, Debug)]
pub struct ShearedFlight<R> {
    /// τ.
    pub tau: R,
    /// a τ.
    pub strain: R,
    /// L_y/2, where the flow is at rest.
    pub middle: R,
    /// δ at the flight's end.
    pub shift: R,
    /// L_x, L_y.
    pub length: [R; 2],
}

impl LeesEdwards {
    /// δ(t) = a L_y t mod L_x, in [0, L_x).
    pub fn shift(&self, grid: &BoxGrid, time: f64) -> f64 {
        (self.rate * grid.length[1] * time).rem_euclid(grid.length[0])
    }

    /// The constants of a flight over τ that ends at time `end`.
    pub fn flight<R: Real>(&self, grid: &BoxGrid, tau: f64, end: f64) -> ShearedFlight<R> {
        ShearedFlight {
            tau: R::of(tau),
            strain: R::of(self.rate * tau),
            middle: R::of(0.5 * grid.length[1]),
            shift: R::of(self.shift(grid, end)),
            length: [R::of(grid.length[0]), R::of(grid.length[1])],
        }
    }

    /// (x, y) after a free flight over τ with peculiar velocity (V_x, V_y).
    /// The lab velocity V_x + a (y − L_y/2) is constant in flight (V_x
    /// shears as −a V_y while y moves at V_y), so exactly
    ///
    ///   x ← x + V_x τ + a τ (y − L_y/2),   y ← y + V_y τ,
    ///
    /// then y wrapped into [0, L_y) by k periods (k = ⌊y/L_y⌋) and x shifted
    /// by −k δ(end) (the image's offset when the flight ends: the images
    /// move rigidly, so the crossing's moment does not enter), and x wrapped
    /// into [0, L_x). V_x's own shear is the stream's `shears` mode.
    #[inline(always)]
    pub fn moved<R: Real>(x: R, y: R, wx: R, wy: R, f: &ShearedFlight<R>) -> (R, R) {
        let [lx, ly] = f.length;
        let mut x1 = x + wx * f.tau + f.strain * (y - f.middle);
        let mut y1 = y + wy * f.tau;
        if y1 < R::ZERO || y1 >= ly {
            let mut k = (y1 / ly).floor();
            y1 -= k * ly;
            if y1 >= ly {
                // Rounded up to L_y: the next period's y = 0.
                (y1, k) = (R::ZERO, k + R::ONE);
            } else if y1 < R::ZERO {
                y1 = R::ZERO;
            }
            x1 -= k * f.shift;
        }
        (Slabs::moved(x1, R::ZERO, R::ZERO, lx), y1)
    }
}

impl BoxGrid {
    pub fn new(cells: [u32; 3], length: [f64; 3]) -> BoxGrid {
        BoxGrid {
            cells,
            length,
            width: [0, 1, 2].map(|a| length[a] / cells[a] as f64),
            axes: 3,
            boundary: Boundary::Periodic,
        }
    }

    /// The same box with its faces joined by `boundary`.
    pub fn with_boundary(self, boundary: Boundary) -> BoxGrid {
        BoxGrid { boundary, ..self }
    }

    /// The Lees–Edwards boundaries, if the box has them.
    pub fn lees_edwards(&self) -> Option<&LeesEdwards> {
        match &self.boundary {
            Boundary::LeesEdwards(le) => Some(le),
            Boundary::Periodic => None,
        }
    }

    /// The planar box L_x × L_y in n_x × n_y cells (hard disks): positions
    /// (x, y), one cell of unit depth in z.
    pub fn planar(cells: [u32; 2], length: [f64; 2]) -> BoxGrid {
        BoxGrid { axes: 2, ..BoxGrid::new([cells[0], cells[1], 1], [length[0], length[1], 1.0]) }
    }

    /// Whether the box is planar (positions x, y only).
    pub fn is_planar(&self) -> bool {
        self.axes == 2
    }

    /// The number of cells n_x n_y n_z.
    pub fn count(&self) -> u32 {
        self.cells.iter().product()
    }

    /// 1/width per axis in precision R.
    pub fn inv_width<R: Real>(&self) -> [R; 3] {
        self.width.map(|w| R::of(1.0 / w))
    }

    /// The cell of a position: ⌊x/Δx⌋ + n_x (⌊y/Δy⌋ + n_y ⌊z/Δz⌋), each
    /// clamped as [`Slabs::cell_of`].
    #[inline(always)]
    pub fn cell_of<R: Real>(&self, p: [R; 3], inv_width: [R; 3]) -> u32 {
        let c = [0, 1, 2].map(|a| Slabs::cell_of(p[a], inv_width[a], self.cells[a]));
        c[0] + self.cells[0] * (c[1] + self.cells[1] * c[2])
    }

    /// The cell of a position, as [`BoxGrid::cell_of`], and whether it lies
    /// more than one cell (periodic distance) from the cell (i, j, k) `from`
    /// along some axis of more than 3 cells (y or z with Lees–Edwards
    /// boundaries, where x moves with the flow and jumps by δ at a crossing).
    #[inline(always)]
    pub fn cell_and_jump<R: Real>(&self, p: [R; 3], from: [u32; 3], inv_width: [R; 3]) -> (u32, bool) {
        let c = [0, 1, 2].map(|a| Slabs::cell_of(p[a], inv_width[a], self.cells[a]));
        let first = if self.lees_edwards().is_some() { 1 } else { 0 };
        let jump = (first..3).any(|a| {
            let (n, d) = (self.cells[a], c[a].wrapping_sub(from[a]));
            n > 3 && d.wrapping_add(1) > 2 && d != n - 1 && d != 1u32.wrapping_sub(n)
        });
        (c[0] + self.cells[0] * (c[1] + self.cells[1] * c[2]), jump)
    }

    /// The (i, j, k) of a cell index.
    pub fn coordinates(&self, cell: u32) -> [u32; 3] {
        let [nx, ny, _] = self.cells;
        [cell % nx, (cell / nx) % ny, cell / (nx * ny)]
    }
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
    /// The domain in a few words, for reports: "one cell", "25 layer(s),
    /// L_x = 1.0000", "box 10 x 10 x 10 cells, L = 2.0000 x 2.0000 x 2.0000".
    pub fn describe(&self) -> String {
        match self {
            Domain::Single => "one cell".into(),
            Domain::Slabs(s) => format!("{} layer(s), L_x = {:.4}", s.cells, s.length),
            Domain::Box(b) if b.is_planar() => {
                let ([nx, ny, _], [lx, ly, _]) = (b.cells, b.length);
                format!("planar box {nx} x {ny} cells, L = {lx:.4} x {ly:.4}")
            }
            Domain::Box(b) => {
                let [nx, ny, nz] = b.cells;
                let [lx, ly, lz] = b.length;
                format!("box {nx} x {ny} x {nz} cells, L = {lx:.4} x {ly:.4} x {lz:.4}")
            }
        }
    }

    /// The number of cells.
    pub fn cells(&self) -> u32 {
        match self {
            Domain::Single => 1,
            Domain::Slabs(s) => s.cells,
            Domain::Box(b) => b.count(),
        }
    }

    /// The position components a particle stores (0: none, 1: x, 2: x and
    /// y in a planar box, 3).
    pub fn dimensions(&self) -> usize {
        match self {
            Domain::Single => 0,
            Domain::Slabs(_) => 1,
            Domain::Box(b) => b.axes,
        }
    }

    /// Whether particles have positions (which then stream and are binned).
    pub fn has_positions(&self) -> bool {
        self.dimensions() > 0
    }

    /// The slabs, if this domain is one.
    pub fn slabs(&self) -> Option<&Slabs> {
        match self {
            Domain::Slabs(s) => Some(s),
            _ => None,
        }
    }

    /// The box, if this domain is one.
    pub fn grid(&self) -> Option<&BoxGrid> {
        match self {
            Domain::Box(b) => Some(b),
            _ => None,
        }
    }

    /// L_x of slabs or a box; 0 for a single cell (which has no extent).
    pub fn length(&self) -> f64 {
        match self {
            Domain::Single => 0.0,
            Domain::Slabs(s) => s.length,
            Domain::Box(b) => b.length[0],
        }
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
            Domain::Box(b) => {
                let ijk = b.coordinates(c);
                [0, 1, 2].map(|a| (ijk[a] as f64 + 0.5) * b.width[a])
            }
        }
    }

    /// The `count` smallest wave vectors of the domain's modes along x:
    /// k_n = 2πn/L_x x̂, n = 1 … count, for slabs and boxes; none for a
    /// single cell.
    pub fn wave_vectors(&self, count: u32) -> Vec<[f64; 3]> {
        match self {
            Domain::Single => Vec::new(),
            Domain::Box(b) => (1..=count).map(|n| [std::f64::consts::TAU * n as f64 / b.length[0], 0.0, 0.0]).collect(),
            Domain::Slabs(s) => (1..=count).map(|n| [std::f64::consts::TAU * n as f64 / s.length, 0.0, 0.0]).collect(),
        }
    }

    /// Whether a stored position lies inside the domain (positions are
    /// given as one slice per dimension, particle `i`).
    pub fn contains(&self, position: &[f64]) -> bool {
        match self {
            Domain::Single => position.is_empty(),
            Domain::Slabs(s) => position.len() == 1 && (0.0..s.length).contains(&position[0]),
            Domain::Box(b) => {
                position.len() == b.axes && (0..b.axes).all(|a| (0.0..b.length[a]).contains(&position[a]))
            }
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
        assert_eq!(d.describe(), "4 layer(s), L_x = 2.0000");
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
    fn a_box_indexes_its_cells_x_fastest() {
        let b = BoxGrid::new([4, 3, 2], [2.0, 1.5, 1.0]);
        let d = Domain::Box(b);
        assert_eq!(d.describe(), "box 4 x 3 x 2 cells, L = 2.0000 x 1.5000 x 1.0000");
        assert_eq!((d.cells(), d.dimensions()), (24, 3));
        let inv = b.inv_width::<f64>();
        assert_eq!(b.cell_of([0.1, 0.1, 0.1], inv), 0);
        assert_eq!(b.cell_of([1.9, 0.6, 0.9], inv), 3 + 4 * (1 + 3));
        assert_eq!(b.coordinates(3 + 4 * (1 + 3)), [3, 1, 1]);
        assert_eq!(d.cell_centre(3 + 4 * (1 + 3)), [1.75, 0.75, 0.75]);
        assert!(d.contains(&[1.0, 1.0, 0.5]) && !d.contains(&[1.0, 1.5, 0.5]));
    }

    #[test]
    fn a_planar_box_stores_two_coordinates_in_one_layer_of_cells() {
        let b = BoxGrid::planar([4, 3], [2.0, 1.5]);
        let d = Domain::Box(b);
        assert_eq!(d.describe(), "planar box 4 x 3 cells, L = 2.0000 x 1.5000");
        assert_eq!((d.cells(), d.dimensions(), b.cells[2], b.width[2]), (12, 2, 1, 1.0));
        assert_eq!(d.cell_centre(3 + 4 * 2), [1.75, 1.25, 0.5]);
        assert!(d.contains(&[1.0, 1.0]) && !d.contains(&[1.0, 1.0, 0.5]) && !d.contains(&[1.0, 1.5]));
    }

    /// A flight through Lees–Edwards boundaries: crossing the top shifts x
    /// by −δ (and the bottom by +δ), and a flight over τ₁ + τ₂ is the
    /// flights over τ₁ and τ₂ in turn, crossing in either: the images move
    /// at +a L_y, which a shift of the wrong sign would break.
    #[test]
    fn lees_edwards_flights_compose_across_the_sliding_images() {
        let b = BoxGrid::new([4, 4, 4], [2.0, 1.0, 1.0]);
        let le = LeesEdwards { rate: 0.7 };
        let b = b.with_boundary(Boundary::LeesEdwards(le));
        assert!(b.lees_edwards().is_some() && BoxGrid::new([1, 1, 1], [1.0; 3]).lees_edwards().is_none());
        assert!((le.shift(&b, 3.0) - (0.7 * 3.0f64).rem_euclid(2.0)).abs() < 1e-15);
        // At rest in the flow's frame, a particle moves with u_x = a (y − 1/2).
        let f = le.flight::<f64>(&b, 0.1, 1.0);
        let (x, y) = LeesEdwards::moved(1.0, 0.75, 0.0, 0.0, &f);
        assert!((x - (1.0 + 0.07 * 0.25)).abs() < 1e-15 && y == 0.75);
        // Up through y = L_y: x − δ; down through y = 0: x + δ.
        let (x, y) = LeesEdwards::moved(1.0, 0.95, 0.0, 1.0, &f);
        assert!((y - 0.05).abs() < 1e-15 && (x - (1.0 + 0.07 * 0.45 - 0.7)).abs() < 1e-12, "{x} {y}");
        let (x, y) = LeesEdwards::moved(1.0, 0.05, 0.0, -1.0, &f);
        assert!((y - 0.95).abs() < 1e-15 && (x - (1.0 - 0.07 * 0.45 + 0.7)).abs() < 1e-12, "{x} {y}");
        let start = 0.4;
        for (x0, y0, wx, wy) in
            [(0.3, 0.9, 0.2, 0.8), (1.9, 0.1, -0.5, -1.7), (0.0, 0.5, 3.0, 2.6), (1.2, 0.99, 0.1, 0.05)]
        {
            let (t1, t2) = (0.25, 0.5);
            let whole = LeesEdwards::moved(x0, y0, wx, wy, &le.flight(&b, t1 + t2, start + t1 + t2));
            let (x1, y1) = LeesEdwards::moved(x0, y0, wx, wy, &le.flight(&b, t1, start + t1));
            // V_x shears in between: V_x − a τ₁ V_y.
            let (x2, y2) = LeesEdwards::moved(x1, y1, wx - 0.7 * t1 * wy, wy, &le.flight(&b, t2, start + t1 + t2));
            let dx = (x2 - whole.0).rem_euclid(2.0);
            assert!(dx.min(2.0 - dx) < 1e-12 && (y2 - whole.1).abs() < 1e-12, "{whole:?} vs ({x2}, {y2})");
            assert!((0.0..2.0).contains(&x2) && (0.0..1.0).contains(&y2));
        }
    }

    #[test]
    fn the_wrap_is_periodic_for_any_displacement() {
        assert!((Slabs::moved(0.1f64, -23.0, 1.0, 1.0) - 0.1).abs() < 1e-12);
        assert_eq!(Slabs::moved(0.5f64, 0.25, 1.0, 1.0), 0.75);
        let y = Slabs::moved(0.9f64, 0.2, 1.0, 1.0);
        assert!((y - 0.1).abs() < 1e-12 && (0.0..1.0).contains(&y));
    }
}
