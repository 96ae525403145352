//! Stage `collide`: no-time-counter (NTC) collisions in every cell (docs/method.md §2).
//!
//! In a cell holding N_c particles, with N̄_c = N/M the MEAN occupancy (a
//! constant of the run, Bird's F_N), a pair collides in Δs with probability
//! P_ij = π |g_ij| Δs / N̄_c. NTC draws
//!
//!   N_c (N_c − 1) π g_max Δs / (2 N̄_c) + remainder
//!
//! candidate pairs (the fractional part is carried to the next step), each
//! accepted with probability |g|/g_max, where g_max is the cell's running upper
//! bound of |g| (raised when a larger |g| is seen). An accepted pair gets an
//! impact direction σ̂ with density ∝ ĝ·σ̂ on the hemisphere ĝ·σ̂ > 0
//! (spheres: cos θ = √U, φ = 2πU′; disks, the half circle: sin θ = 2U − 1)
//! and
//!
//!   v_i′ = v_i − ((1 + α)/2)(g·σ̂) σ̂,   v_j′ = v_j + ((1 + α)/2)(g·σ̂) σ̂,
//!
//! which conserves momentum and loses (1 − α²)(g·σ̂)²/4 of kinetic energy (m = 1).
//! Hard disks (d = 2, docs/method.md §11) run the same loop on two velocity
//! components, with P_ij = 2|g|Δs/N̄_c (the candidate factor's β₁ = 2 in
//! place of π); the stage is compiled once per dimension (`const D`).
//!
//! Rough spheres (docs/method.md §8), spin velocities s = (σ/2)ω: the
//! contact points' relative velocity g_c = g − σ̂ × (s_i + s_j) has the
//! tangential part t = g_c − (g·σ̂) σ̂, and with η_n = (1 + α)/2,
//! η_t = (1 + β)κ/(2(1 + κ)),
//!
//!   Δ = η_n (g·σ̂) σ̂ + η_t t,  v_i −= Δ,  v_j += Δ,  s_i, s_j −= (η_t/κ) σ̂ × t,
//!
//! which conserves momentum and the angular momentum about the contact
//! point, reverses σ̂·g_c by α and t by β, and loses
//! [(1 − α²)(g·σ̂)² + (1 − β²) κ/(1 + κ) t²]/4 in all. The selection (NTC on
//! the centres' |g|) and σ̂ are those of smooth spheres.
//!
//! Mixtures (docs/method.md §12; `species.rs`): the stored velocities are
//! w = √m v, g = w_i/√m_k − w_j/√m_l, g_max bounds σ_kl^{d−1}|g| (the
//! candidates are accepted with σ_kl^{d−1}|g|/g_max), and the pair's rule
//! is w_i −= c_kl (g·σ̂)σ̂, w_j += c_lk (g·σ̂)σ̂ with the loss
//! (μ_kl/2)(1 − α_kl²)(g·σ̂)²; one component is the case c = (1 + α)/2,
//! σ = m = 1, compiled with those constants (trait `Pairs`). A mixture also
//! tallies each collision's pair class and both particles' exact energy
//! changes (`Counters::pair_collisions`, `species_energy`).
//!
//! A pair with |g| > g_max should have been accepted with probability
//! |g|/g_max > 1. It raises g_max and collides, and the d = |g|/g_max − 1
//! collisions it is still owed are made up at once: the pair collides again
//! ⌊d⌋ times and once more with probability d − ⌊d⌋ (at most
//! [`MAX_OWED`]). The candidates still to come this step were counted with
//! the old g_max but are accepted with |g|/g_new, so their number (with the
//! fractional remainder) is scaled by g_new/g_old. Together these keep the
//! collision rate unbiased however low g_max started.
//!
//! Random numbers: candidate c of cell l at step s in trajectory t reads
//! block c of the streams (CollideSelect | CollideScatter, s, t, l), and its
//! owed collision e block 4c + e of (CollideOwed, s, t, l). Disks take their
//! one impact number from the select block's fourth word instead (words 0–2
//! pick the pair and the accept test); they apply σ̂ without normalising g,
//! (g·σ̂)σ̂ = cos²θ g + cos θ sin θ g⊥ (no square root of |g|², no division).

use super::{Particles, Real};
use crate::collision::{CollisionModel, RoughRule};
use crate::dimension::Dimension;
use crate::rng::{self, MAX_CANDIDATES, MAX_OWED, Purpose, Sequence, cos_sin_turn};
use crate::scene::Setup;
use crate::species::{MAX_SPECIES, PairRule};
use crate::state::Counters;

/// The constants of one step's collide stage.
#[derive(Clone, Debug)]
pub struct CollideParams {
    pub seed: u64,
    pub step: u32,
    pub traj: u32,
    /// β₁ Δs / (2 N̄_c): candidates = N_c (N_c − 1) g_max × this.
    pub candidate_factor: f64,
    pub model: CollisionModel,
    /// Spheres or disks: the velocity components and the impact direction.
    pub dimension: Dimension,
    /// A mixture's pair rules (K × K) and 1/√m_k; None for one component.
    pub mixture: Option<(Vec<PairRule>, Vec<f64>)>,
}

impl CollideParams {
    /// The collide stage of step `step` of trajectory `traj` (its ensemble index).
    pub fn new(s: &Setup, step: u32, traj: u32) -> Self {
        CollideParams {
            seed: s.execution.seed,
            step,
            traj,
            candidate_factor: s.candidate_factor(),
            model: s.collision_model(),
            dimension: s.physics.dimension,
            mixture: (s.physics.mixture.as_ref()).map(|m| (m.rules(s.physics.dimension), m.inverse_sqrt_masses())),
        }
    }
}

/// What the collision rule takes from the particles' species: nothing for
/// one component (unit masses and diameters: the constants fold away), a
/// mixture's table otherwise (species module docs). `kinds` is the cell's
/// species indices.
trait Pairs<R: Real>: Sync {
    /// Whether the particles carry species.
    const MIXED: bool;
    /// 1/√m of particle i: v = w/√m.
    fn scale(&self, kinds: &[u8], i: usize) -> R;
    /// σ_kl^{d−1} of the pair: the selection's weight.
    fn weight(&self, kinds: &[u8], i: usize, j: usize) -> R;
    /// (c_kl, c_lk, (μ_kl/2)(1 − α_kl²)): w_i −= c_kl (g·σ̂)σ̂, w_j += c_lk (g·σ̂)σ̂.
    fn rule(&self, kinds: &[u8], i: usize, j: usize) -> (R, R, f64);
    /// The collide loop's tallies per species (none for one component).
    type Species: Default;
    /// Empty tallies, sized for the species.
    fn counters(&self) -> Counters {
        Counters::default()
    }
    /// A mixture's tally of one collision of i and j, whose kinetic
    /// energies changed by `de_i` and `de_j` (nothing for one component).
    #[inline(always)]
    fn tally(&self, _: &[u8], _: usize, _: usize, _: f64, _: f64, _: &mut Self::Species) {}
    /// Adds the loop's species tallies to `c`.
    fn merge(&self, _: &Self::Species, _: &mut Counters) {}
}

/// A mixture's tallies in the collide loop, in a local array per tile
/// (through the [`Counters`]' vectors the mixture workload took 1 % more
/// instructions, measured).
struct SpeciesTally {
    /// Collisions of k with l at k · MAX_SPECIES + l, k ≤ l.
    collisions: [u64; MAX_SPECIES * MAX_SPECIES],
    /// Σ ΔE_k.
    energy: [f64; MAX_SPECIES],
}

impl Default for SpeciesTally {
    fn default() -> Self {
        SpeciesTally { collisions: [0; MAX_SPECIES * MAX_SPECIES], energy: [0.0; MAX_SPECIES] }
    }
}

/// The collide loop's own tallies: plain numbers (the [`Counters`] that
/// carry them out also hold a mixture's vectors, and with those in the loop's
/// struct the column's collide took 2 % more instructions, measured).
#[derive(Clone, Copy, Debug, Default)]
struct Tally {
    collisions: u64,
    loss: f64,
    rot_loss: f64,
    gmax_raises: u64,
}

impl Tally {
    /// Adds these to `c`.
    fn add_to(self, c: &mut Counters) {
        c.collisions += self.collisions;
        c.loss += self.loss;
        c.rot_loss += self.rot_loss;
        c.gmax_raises += self.gmax_raises;
    }
}

/// One component: every pair collides by (1 + α)/2 and loses (1 − α²)/4.
struct OneComponent<R> {
    eta: R,
    loss: f64,
}

impl<R: Real> Pairs<R> for OneComponent<R> {
    const MIXED: bool = false;
    type Species = ();
    #[inline(always)]
    fn scale(&self, _: &[u8], _: usize) -> R {
        R::ONE
    }
    #[inline(always)]
    fn weight(&self, _: &[u8], _: usize, _: usize) -> R {
        R::ONE
    }
    #[inline(always)]
    fn rule(&self, _: &[u8], _: usize, _: usize) -> (R, R, f64) {
        (self.eta, self.eta, self.loss)
    }
}

/// A mixture's K × K table in the particles' precision.
struct MixtureTable<R> {
    k: usize,
    inv_sqrt_mass: Vec<R>,
    weight: Vec<R>,
    kick: Vec<(R, R)>,
    loss: Vec<f64>,
}

impl<R: Real> MixtureTable<R> {
    fn new(rules: &[PairRule], inv_sqrt_mass: &[f64]) -> Self {
        MixtureTable {
            k: inv_sqrt_mass.len(),
            inv_sqrt_mass: inv_sqrt_mass.iter().map(|&x| R::of(x)).collect(),
            weight: rules.iter().map(|r| R::of(r.weight)).collect(),
            kick: rules.iter().map(|r| (R::of(r.kick_first), R::of(r.kick_second))).collect(),
            loss: rules.iter().map(|r| r.loss).collect(),
        }
    }
}

impl<R: Real> Pairs<R> for MixtureTable<R> {
    const MIXED: bool = true;
    type Species = SpeciesTally;
    #[inline(always)]
    fn scale(&self, kinds: &[u8], i: usize) -> R {
        self.inv_sqrt_mass[kinds[i] as usize]
    }
    #[inline(always)]
    fn weight(&self, kinds: &[u8], i: usize, j: usize) -> R {
        self.weight[kinds[i] as usize * self.k + kinds[j] as usize]
    }
    #[inline(always)]
    fn rule(&self, kinds: &[u8], i: usize, j: usize) -> (R, R, f64) {
        let q = kinds[i] as usize * self.k + kinds[j] as usize;
        (self.kick[q].0, self.kick[q].1, self.loss[q])
    }
    fn counters(&self) -> Counters {
        Counters { pair_collisions: vec![0; self.k * self.k], species_energy: vec![0.0; self.k], ..Counters::default() }
    }
    #[inline(always)]
    fn tally(&self, kinds: &[u8], i: usize, j: usize, de_i: f64, de_j: f64, t: &mut SpeciesTally) {
        // (A species index is below K ≤ MAX_SPECIES: the % only spares the bounds checks.)
        let (a, b) = (kinds[i] as usize % MAX_SPECIES, kinds[j] as usize % MAX_SPECIES);
        t.collisions[a.min(b) * MAX_SPECIES + a.max(b)] += 1;
        t.energy[a] += de_i;
        t.energy[b] += de_j;
    }
    fn merge(&self, t: &SpeciesTally, c: &mut Counters) {
        for a in 0..self.k {
            c.species_energy[a] += t.energy[a];
            for b in a..self.k {
                c.pair_collisions[a * self.k + b] += t.collisions[a * MAX_SPECIES + b];
            }
        }
    }
}

/// Velocities (and, for rough spheres, spins) of the particles of one
/// cell: contiguous slices; the spins are empty for smooth spheres, v_z for disks.
pub struct CellVelocities<'a, R: Real = f64> {
    pub vx: &'a mut [R],
    pub vy: &'a mut [R],
    pub vz: &'a mut [R],
    pub sx: &'a mut [R],
    pub sy: &'a mut [R],
    pub sz: &'a mut [R],
    /// A mixture's species indices (empty for one component).
    pub species: &'a [u8],
}

impl<R: Real> Particles<R> {
    /// The velocities (and spins) of particles a..b.
    pub fn cell(&mut self, a: usize, b: usize) -> CellVelocities<'_, R> {
        let spins = if self.is_rough() { a..b } else { 0..0 };
        let zs = if self.vz.is_empty() { 0..0 } else { a..b };
        let kinds = if self.species.is_empty() { 0..0 } else { a..b };
        CellVelocities {
            vx: &mut self.vx[a..b],
            vy: &mut self.vy[a..b],
            vz: &mut self.vz[zs],
            sx: &mut self.sx[spins.clone()],
            sy: &mut self.sy[spins.clone()],
            sz: &mut self.sz[spins],
            species: &self.species[kinds],
        }
    }
}

impl<'a, R: Real> CellVelocities<'a, R> {
    /// Particles a..b of these (reborrowed), with D velocity components:
    /// v_z is sliced as x and y are for spheres (so the compiler sees the
    /// three lengths equal, as it did before disks), and empty for disks;
    /// the species only for a mixture (`mixed`, a constant where inlined).
    #[inline(always)]
    pub fn range<const D: usize>(&mut self, a: usize, b: usize, mixed: bool) -> CellVelocities<'_, R> {
        let spins = if self.sx.is_empty() { 0..0 } else { a..b };
        let zs = if D == 3 { a..b } else { 0..0 };
        let kinds = if mixed { a..b } else { 0..0 };
        CellVelocities {
            vx: &mut self.vx[a..b],
            vy: &mut self.vy[a..b],
            vz: &mut self.vz[zs],
            sx: &mut self.sx[spins.clone()],
            sy: &mut self.sy[spins.clone()],
            sz: &mut self.sz[spins],
            species: &self.species[kinds],
        }
    }

    /// The first k particles and the rest.
    pub fn split_at(self, k: usize) -> (CellVelocities<'a, R>, CellVelocities<'a, R>) {
        let spins = if self.sx.is_empty() { 0 } else { k };
        let kz = if self.vz.is_empty() { 0 } else { k };
        let (vx, wx) = self.vx.split_at_mut(k);
        let (vy, wy) = self.vy.split_at_mut(k);
        let (vz, wz) = self.vz.split_at_mut(kz);
        let (sx, tx) = self.sx.split_at_mut(spins);
        let (sy, ty) = self.sy.split_at_mut(spins);
        let (sz, tz) = self.sz.split_at_mut(spins);
        let (species, rest) = self.species.split_at(if self.species.is_empty() { 0 } else { k });
        (
            CellVelocities { vx, vy, vz, sx, sy, sz, species },
            CellVelocities { vx: wx, vy: wy, vz: wz, sx: tx, sy: ty, sz: tz, species: rest },
        )
    }
}

/// A cell whose candidate count is not a sane finite number: the velocities
/// have diverged (NaN, Inf, or a blown-up g_max).
#[derive(Clone, Debug, thiserror::Error)]
#[error(
    "step {step}, trajectory {traj}, cell {cell}: {candidates:e} collision candidates in one step (g_max = {gmax:e}, {n} particles); the velocities have diverged: check time_step, alpha and recentre_every"
)]
pub struct Diverged {
    pub step: u32,
    pub traj: u32,
    pub cell: u32,
    pub candidates: f64,
    pub gmax: f64,
    pub n: u32,
}

/// Cells per tile of the collide stage: a trajectory's cells are taken in
/// tiles of this many, each tallying its own [`Counters`], which are added
/// in tile order. Tiles are independent (each cell draws from its own
/// random streams), so `parallel` spreads them over the current rayon pool
/// with the same result; a domain of up to `TILE` cells is one tile, added
/// collision by collision as before tiles existed.
pub const TILE: usize = 1024;

/// Collisions in every cell of one trajectory. `offsets` delimits the cells.
pub fn collide<R: Real>(
    p: &mut Particles<R>,
    offsets: &[u32],
    gmax: &mut [R],
    remainder: &mut [R],
    prm: &CollideParams,
    parallel: bool,
) -> Result<Counters, Diverged> {
    match (&prm.mixture, prm.dimension) {
        (None, d) => {
            let alpha = prm.model.alpha();
            let one = OneComponent { eta: R::of(0.5 * (1.0 + alpha)), loss: 0.25 * (1.0 - alpha * alpha) };
            match d {
                Dimension::Three => collide_in::<R, 3, _>(p, offsets, gmax, remainder, prm, &one, parallel),
                Dimension::Two => collide_in::<R, 2, _>(p, offsets, gmax, remainder, prm, &one, parallel),
            }
        }
        (Some((rules, inv)), d) => {
            let table = MixtureTable::<R>::new(rules, inv);
            match d {
                Dimension::Three => collide_in::<R, 3, _>(p, offsets, gmax, remainder, prm, &table, parallel),
                Dimension::Two => collide_in::<R, 2, _>(p, offsets, gmax, remainder, prm, &table, parallel),
            }
        }
    }
}

/// [`collide`] for particles of D velocity components and these species.
#[allow(clippy::too_many_arguments)]
fn collide_in<R: Real, const D: usize, P: Pairs<R>>(
    p: &mut Particles<R>,
    offsets: &[u32],
    gmax: &mut [R],
    remainder: &mut [R],
    prm: &CollideParams,
    pairs: &P,
    parallel: bool,
) -> Result<Counters, Diverged> {
    let m = gmax.len();
    if m <= TILE {
        return collide_tile::<R, D, P>(p.cell(0, p.len()), 0, offsets, gmax, remainder, prm, pairs);
    }
    let mut tiles = Vec::with_capacity(m.div_ceil(TILE));
    let (mut v, mut g, mut r) = (p.cell(0, p.len()), gmax, remainder);
    for first in (0..m).step_by(TILE) {
        let last = (first + TILE).min(m);
        let (head, rest) = v.split_at((offsets[last] - offsets[first]) as usize);
        let ((gh, gr), (rh, rr)) = (g.split_at_mut(last - first), r.split_at_mut(last - first));
        tiles.push((head, first, gh, rh));
        (v, g, r) = (rest, gr, rr);
    }
    let one = |(v, first, g, r): (CellVelocities<'_, R>, usize, &mut [R], &mut [R])| {
        collide_tile::<R, D, P>(v, first, offsets, g, r, prm, pairs)
    };
    let tallies: Vec<Result<Counters, Diverged>> = if parallel {
        use rayon::prelude::*;
        tiles.into_par_iter().map(one).collect()
    } else {
        tiles.into_iter().map(one).collect()
    };
    let mut c = pairs.counters();
    for t in tallies {
        c.add(&t?);
    }
    Ok(c)
}

/// The cells `first`.. of one tile, whose particles `v` holds (from
/// `offsets[first]` on).
fn collide_tile<R: Real, const D: usize, P: Pairs<R>>(
    mut v: CellVelocities<'_, R>,
    first: usize,
    offsets: &[u32],
    gmax: &mut [R],
    remainder: &mut [R],
    prm: &CollideParams,
    pairs: &P,
) -> Result<Counters, Diverged> {
    let (mut t, mut kinds, mut c) = (Tally::default(), P::Species::default(), pairs.counters());
    let base = offsets[first];
    for l in 0..gmax.len() {
        let (a, b) = ((offsets[first + l] - base) as usize, (offsets[first + l + 1] - base) as usize);
        let cell = v.range::<D>(a, b, P::MIXED);
        let (g, r) = (&mut gmax[l], &mut remainder[l]);
        collide_cell_of::<R, D, P>(cell, (first + l) as u32, g, r, prm, pairs, &mut t, &mut kinds)?;
    }
    t.add_to(&mut c);
    pairs.merge(&kinds, &mut c);
    Ok(c)
}

/// NTC in one cell of particles with D velocity components; adds
/// collisions, energy loss and g_max raises to `c`.
/// (Inlined into both paths of [`collide`]: left to the compiler, the
/// column's stage took 10–35 % longer, measured.)
#[inline(always)]
pub fn collide_cell<R: Real, const D: usize>(
    v: CellVelocities<'_, R>,
    cell: u32,
    gmax: &mut R,
    remainder: &mut R,
    prm: &CollideParams,
    c: &mut Counters,
) -> Result<(), Diverged> {
    let alpha = prm.model.alpha();
    let one = OneComponent { eta: R::of(0.5 * (1.0 + alpha)), loss: 0.25 * (1.0 - alpha * alpha) };
    let mut t = Tally::default();
    let done = collide_cell_of::<R, D, _>(v, cell, gmax, remainder, prm, &one, &mut t, &mut ());
    t.add_to(c);
    done
}

/// [`collide_cell`] for particles of these species: the candidates are
/// drawn against g_max of σ_kl^{d−1}|g| and accepted with σ_kl^{d−1}|g|/g_max.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn collide_cell_of<R: Real, const D: usize, P: Pairs<R>>(
    mut v: CellVelocities<'_, R>,
    cell: u32,
    gmax: &mut R,
    remainder: &mut R,
    prm: &CollideParams,
    pairs: &P,
    c: &mut Tally,
    mix: &mut P::Species,
) -> Result<(), Diverged> {
    let n = v.vx.len() as u32;
    if n < 2 {
        return Ok(());
    }
    let expected = R::of(n as f64) * R::of((n - 1) as f64) * *gmax * R::of(prm.candidate_factor) + *remainder;
    let e64 = expected.f64();
    if e64.is_nan() || e64 > MAX_CANDIDATES as f64 {
        return Err(Diverged { step: prm.step, traj: prm.traj, cell, candidates: e64, gmax: gmax.f64(), n });
    }
    // e64 ≥ 0: truncation is the floor (and needs no libm call).
    let mut candidates = e64 as u32;
    *remainder = expected - R::of(candidates as f64);
    let select = Sequence::new(prm.seed, Purpose::CollideSelect, prm.step, prm.traj, cell);
    let scatter = Sequence::new(prm.seed, Purpose::CollideScatter, prm.step, prm.traj, cell);
    let owed_stream = Sequence::new(prm.seed, Purpose::CollideOwed, prm.step, prm.traj, cell);
    let mut k = 0;
    // The next candidate's block is drawn before this one's accept/reject
    // branch (whose outcome is a coin toss to the branch predictor), so that
    // a mispredicted branch does not also wait for a whole Philox evaluation.
    let mut r_next = select.block(0);
    while k < candidates {
        let r = r_next;
        r_next = select.block(k + 1);
        let i = rng::index(r[0], n) as usize;
        let mut j = rng::index(r[1], n - 1) as usize;
        if j >= i {
            j += 1;
        }
        let (g, g2) = relative::<R, D, P>(&v, pairs, i, j);
        // The selection's (σ_kl^{d−1}|g|)²: |g|² for one component.
        let w = pairs.weight(v.species, i, j);
        let wg2 = w * w * g2;
        let mut owed = 0.0;
        if wg2 <= *gmax * *gmax {
            // Reject on |g|² < (U g_max)²: no square root on this path.
            let ug = R::of(rng::u01(r[2])) * *gmax;
            if ug * ug >= wg2 {
                k += 1;
                continue;
            }
        } else {
            let gnorm = wg2.sqrt();
            if gnorm > *gmax {
                let ratio = gnorm / *gmax;
                owed = ratio.f64() - 1.0;
                // The rest of this step's candidates, rescaled to the new g_max.
                let rest = (R::of((candidates - k - 1) as f64) + *remainder) * ratio;
                if (k + 1) as f64 + rest.f64() > MAX_CANDIDATES as f64 {
                    return Err(Diverged {
                        step: prm.step,
                        traj: prm.traj,
                        cell,
                        candidates: rest.f64(),
                        gmax: gnorm.f64(),
                        n,
                    });
                }
                candidates = k + 1 + rest.f64().floor() as u32;
                *remainder = rest - rest.floor();
                *gmax = gnorm;
                c.gmax_raises += 1;
            }
        }
        // Disks need one number, the select block's spare fourth word.
        let (u, uprime) = if D == 2 {
            (rng::u01(r[3]), 0.0)
        } else {
            let s = scatter.block(k);
            (rng::u01(s[0]), rng::u01(s[1]))
        };
        let rule = pairs.rule(v.species, i, j);
        collide_tallied::<R, D, P>(&mut v, pairs, i, j, g, g2, prm, rule, (u, uprime), c, mix);
        let mut e = 0;
        while owed > 0.0 && e < MAX_OWED {
            let w = owed_stream.block(MAX_OWED * k + e);
            if owed < 1.0 && rng::u01(w[0]) >= owed {
                break;
            }
            let (g, g2) = relative::<R, D, P>(&v, pairs, i, j);
            let uu = (rng::u01(w[1]), rng::u01(w[2]));
            collide_tallied::<R, D, P>(&mut v, pairs, i, j, g, g2, prm, rule, uu, c, mix);
            owed -= 1.0;
            e += 1;
        }
        k += 1;
    }
    Ok(())
}

/// [`collide_pair`], and for a mixture the tally of its pair class and of
/// the exact changes of w_i²/2 and w_j²/2 (in f64, from the stored values).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn collide_tallied<R: Real, const D: usize, P: Pairs<R>>(
    v: &mut CellVelocities<'_, R>,
    pairs: &P,
    i: usize,
    j: usize,
    g: [R; 3],
    g2: R,
    prm: &CollideParams,
    rule: (R, R, f64),
    (u, uprime): (f64, f64),
    c: &mut Tally,
    mix: &mut P::Species,
) {
    if !P::MIXED {
        return collide_pair::<R, D>(v, i, j, g, g2, prm, rule, u, uprime, c);
    }
    let (ei, ej) = (half_square::<R, D>(v, i), half_square::<R, D>(v, j));
    collide_pair::<R, D>(v, i, j, g, g2, prm, rule, u, uprime, c);
    let (di, dj) = (half_square::<R, D>(v, i) - ei, half_square::<R, D>(v, j) - ej);
    pairs.tally(v.species, i, j, di, dj, mix);
}

/// w_i²/2 in f64.
#[inline(always)]
fn half_square<R: Real, const D: usize>(v: &CellVelocities<'_, R>, i: usize) -> f64 {
    let (a, b) = (v.vx[i].f64(), v.vy[i].f64());
    let z = if D == 3 { v.vz[i].f64() } else { 0.0 };
    0.5 * (a * a + b * b + z * z)
}

/// g = v_i − v_j (g_z = 0 for disks; v = w/√m) and |g|².
#[inline(always)]
fn relative<R: Real, const D: usize, P: Pairs<R>>(
    v: &CellVelocities<'_, R>,
    pairs: &P,
    i: usize,
    j: usize,
) -> ([R; 3], R) {
    let (a, b) = (pairs.scale(v.species, i), pairs.scale(v.species, j));
    if D == 3 {
        let g = [v.vx[i] * a - v.vx[j] * b, v.vy[i] * a - v.vy[j] * b, v.vz[i] * a - v.vz[j] * b];
        (g, g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    } else {
        let g = [v.vx[i] * a - v.vx[j] * b, v.vy[i] * a - v.vy[j] * b, R::ZERO];
        (g, g[0] * g[0] + g[1] * g[1])
    }
}

/// The collision of particles i and j with impact direction drawn from
/// (u, u′), given g = v_i − v_j and |g|², by the smooth rule of the pair
/// (`rule`: [`Pairs::rule`]) or the rough one (one component of spheres
/// only); counts it and the energy lost in `c`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn collide_pair<R: Real, const D: usize>(
    v: &mut CellVelocities<'_, R>,
    i: usize,
    j: usize,
    g: [R; 3],
    g2: R,
    prm: &CollideParams,
    rule: (R, R, f64),
    u: f64,
    uprime: f64,
    c: &mut Tally,
) {
    match &prm.model {
        CollisionModel::Smooth { .. } => c.loss += collide_smooth::<R, D>(v, i, j, g, g2, rule, u, uprime),
        CollisionModel::Rough { alpha, rule } => collide_rough(v, i, j, g, g2, *alpha, rule, u, uprime, c),
    }
    c.collisions += 1;
}

/// The inelastic collision of smooth particles i and j by the pair's rule
/// (c_i, c_j, loss factor): w_i −= c_i (g·σ̂)σ̂, w_j += c_j (g·σ̂)σ̂ ((1 + α)/2
/// each for one component); returns the kinetic energy lost.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn collide_smooth<R: Real, const D: usize>(
    v: &mut CellVelocities<'_, R>,
    i: usize,
    j: usize,
    g: [R; 3],
    g2: R,
    (ci, cj, loss): (R, R, f64),
    u: f64,
    uprime: f64,
) -> f64 {
    if D == 2 {
        // σ̂ of `impact_direction_2d` without normalising g: (g·σ̂)σ̂ =
        // cos²θ g + cos θ sin θ g⊥, cos²θ = 4u(1 − u), g⊥ = (−g_y, g_x).
        let (u, q) = (R::of(u), R::of(u * (1.0 - u)));
        let (c2, cs) = (R::of(4.0) * q, R::of(2.0) * q.sqrt() * (R::of(2.0) * u - R::ONE));
        let n = [c2 * g[0] - cs * g[1], c2 * g[1] + cs * g[0]];
        v.vx[i] -= ci * n[0];
        v.vy[i] -= ci * n[1];
        v.vx[j] += cj * n[0];
        v.vy[j] += cj * n[1];
        return loss * c2.f64() * g2.f64();
    }
    let sigma = impact_direction(g, g2.sqrt(), R::of(u), R::of(uprime));
    let gs = g[0] * sigma[0] + g[1] * sigma[1] + g[2] * sigma[2];
    let (di, dj) = (ci * gs, cj * gs);
    v.vx[i] -= di * sigma[0];
    v.vy[i] -= di * sigma[1];
    v.vz[i] -= di * sigma[2];
    v.vx[j] += dj * sigma[0];
    v.vy[j] += dj * sigma[1];
    v.vz[j] += dj * sigma[2];
    loss * gs.f64() * gs.f64()
}

/// The collision of rough particles i and j (the rule of the module docs),
/// given g = v_i − v_j and |g|²; adds the translational and rotational
/// energy lost to `c` (each from the exact change of its sum of squares).
#[inline]
#[allow(clippy::too_many_arguments)]
fn collide_rough<R: Real>(
    v: &mut CellVelocities<'_, R>,
    i: usize,
    j: usize,
    g: [R; 3],
    g2: R,
    alpha: f64,
    r: &RoughRule,
    u: f64,
    uprime: f64,
    c: &mut Tally,
) {
    let n = impact_direction(g, g2.sqrt(), R::of(u), R::of(uprime));
    let gn = g[0] * n[0] + g[1] * n[1] + g[2] * n[2];
    let sum = [v.sx[i] + v.sx[j], v.sy[i] + v.sy[j], v.sz[i] + v.sz[j]];
    // g_c = g − σ̂ × S; its tangential part t = g_c − (g·σ̂) σ̂.
    let nxs = cross(n, sum);
    let t = [0, 1, 2].map(|k| g[k] - nxs[k] - gn * n[k]);
    let (en, et, es) = (R::of(0.5 * (1.0 + alpha)), R::of(r.eta_t), R::of(r.spin));
    let d = [0, 1, 2].map(|k| en * gn * n[k] + et * t[k]);
    let nxt = cross(n, t);
    let ds = [0, 1, 2].map(|k| -(es * nxt[k]));
    let sq = |a: [R; 3]| a[0].f64() * a[0].f64() + a[1].f64() * a[1].f64() + a[2].f64() * a[2].f64();
    let (ti, tj) = (v3(v.vx, v.vy, v.vz, i), v3(v.vx, v.vy, v.vz, j));
    let (si, sj) = (v3(v.sx, v.sy, v.sz, i), v3(v.sx, v.sy, v.sz, j));
    let before = (sq(ti) + sq(tj), sq(si) + sq(sj));
    let (ti, tj) = ([0, 1, 2].map(|k| ti[k] - d[k]), [0, 1, 2].map(|k| tj[k] + d[k]));
    let (si, sj) = ([0, 1, 2].map(|k| si[k] + ds[k]), [0, 1, 2].map(|k| sj[k] + ds[k]));
    put3(v.vx, v.vy, v.vz, i, ti);
    put3(v.vx, v.vy, v.vz, j, tj);
    put3(v.sx, v.sy, v.sz, i, si);
    put3(v.sx, v.sy, v.sz, j, sj);
    c.loss += 0.5 * (before.0 - (sq(ti) + sq(tj)));
    c.rot_loss += 0.5 * r.inertia * (before.1 - (sq(si) + sq(sj)));
}

#[inline(always)]
fn cross<R: Real>(a: [R; 3], b: [R; 3]) -> [R; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline(always)]
fn v3<R: Real>(x: &[R], y: &[R], z: &[R], i: usize) -> [R; 3] {
    [x[i], y[i], z[i]]
}

#[inline(always)]
fn put3<R: Real>(x: &mut [R], y: &mut [R], z: &mut [R], i: usize, v: [R; 3]) {
    (x[i], y[i], z[i]) = (v[0], v[1], v[2]);
}

/// The impact direction of disks: the unit vector σ̂ = cos θ ĝ + sin θ ĝ⊥
/// (ĝ⊥ = (−ĝ_y, ĝ_x)) with sin θ = 2u − 1, so cos θ = 2√(u(1 − u)): density
/// ∝ ĝ·σ̂ = cos θ on the half circle |θ| < π/2 (its distribution function
/// is (1 + sin θ)/2). The third component is 0.
#[inline]
pub fn impact_direction_2d<R: Real>(g: [R; 3], gnorm: R, u: R) -> [R; 3] {
    let gh = [g[0] / gnorm, g[1] / gnorm];
    let sin_t = R::of(2.0) * u - R::ONE;
    let cos_t = R::of(2.0) * (u * (R::ONE - u)).sqrt();
    [cos_t * gh[0] - sin_t * gh[1], cos_t * gh[1] + sin_t * gh[0], R::ZERO]
}

/// Unit vector σ̂ with cos θ = √u (θ measured from ĝ) and azimuth φ = 2πu′:
/// density ∝ ĝ·σ̂ on the hemisphere ĝ·σ̂ > 0.
#[inline]
pub fn impact_direction<R: Real>(g: [R; 3], gnorm: R, u: R, uprime: R) -> [R; 3] {
    let gh = [g[0] / gnorm, g[1] / gnorm, g[2] / gnorm];
    let cos_t = u.sqrt();
    let sin_t = (R::ONE - u).sqrt();
    let (cos_p, sin_p) = cos_sin_turn(uprime.f64());
    let (cos_p, sin_p) = (R::of(cos_p), R::of(sin_p));
    // Orthonormal e1, e2 ⊥ ĝ: e1 = (0, ĝz, −ĝy)/s with s = √(ĝy² + ĝz²), e2 = ĝ × e1.
    let s = (gh[1] * gh[1] + gh[2] * gh[2]).sqrt();
    let (o, l) = (R::ZERO, R::ONE);
    let (e1, e2) = if s > R::of(1e-8) {
        let e1 = [o, gh[2] / s, -gh[1] / s];
        let e2 = [gh[1] * e1[2] - gh[2] * e1[1], gh[2] * e1[0] - gh[0] * e1[2], gh[0] * e1[1] - gh[1] * e1[0]];
        (e1, e2)
    } else {
        ([o, l, o], [o, o, l])
    };
    let a = sin_t * cos_p;
    let b = sin_t * sin_p;
    [
        cos_t * gh[0] + a * e1[0] + b * e2[0],
        cos_t * gh[1] + a * e1[1] + b * e2[1],
        cos_t * gh[2] + a * e1[2] + b * e2[2],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-component rule of restitution α.
    fn one_rule(alpha: f64) -> (f64, f64, f64) {
        (0.5 * (1.0 + alpha), 0.5 * (1.0 + alpha), 0.25 * (1.0 - alpha * alpha))
    }

    /// Smooth collisions of restitution α in d dimensions, a candidate
    /// factor of 1 (many candidates in one call).
    fn params(alpha: f64, dimension: Dimension) -> CollideParams {
        CollideParams {
            seed: 3,
            step: 1,
            traj: 0,
            candidate_factor: 1.0,
            model: CollisionModel::Smooth { alpha },
            dimension,
            mixture: None,
        }
    }

    /// Per-collision invariants: momentum to round-off, energy loss
    /// (1 − α²)(g·σ̂)²/4, elastic collisions conserve energy.
    #[test]
    fn collision_invariants() {
        for alpha in [1.0, 0.9, 0.5, 0.2] {
            let mut vx = vec![0.3, -1.1, 0.7, 2.0];
            let mut vy = vec![-0.4, 0.9, 0.1, -0.5];
            let mut vz = vec![1.2, 0.05, -0.8, 0.3];
            let ke = |vx: &[f64], vy: &[f64], vz: &[f64]| -> f64 {
                (0..4).map(|i| 0.5 * (vx[i] * vx[i] + vy[i] * vy[i] + vz[i] * vz[i])).sum()
            };
            let p0: [f64; 3] = [vx.iter().sum(), vy.iter().sum(), vz.iter().sum()];
            let e0 = ke(&vx, &vy, &vz);
            let mut gmax = 10.0;
            let mut rem = 0.0;
            // Many candidates in one call: 4·3·10·factor with factor = 1.
            let prm = params(alpha, Dimension::Three);
            let mut c = Counters::default();
            let cell = smooth(&mut vx, &mut vy, &mut vz, &[]);
            collide_cell::<f64, 3>(cell, 0, &mut gmax, &mut rem, &prm, &mut c).unwrap();
            assert!(c.collisions > 5);
            let p1: [f64; 3] = [vx.iter().sum(), vy.iter().sum(), vz.iter().sum()];
            for k in 0..3 {
                assert!((p1[k] - p0[k]).abs() < 1e-13, "momentum {k}: {} vs {}", p1[k], p0[k]);
            }
            let e1 = ke(&vx, &vy, &vz);
            assert!((e0 - e1 - c.loss).abs() < 1e-12 * e0, "alpha {alpha}: {e0} - {e1} != {}", c.loss);
            if alpha == 1.0 {
                assert_eq!(c.loss, 0.0);
                assert!((e0 - e1).abs() < 1e-13);
            } else {
                assert!(c.loss > 0.0);
            }
        }
    }

    /// One smooth collision through the collision rule itself (v_i = g,
    /// v_j = 0): the normal part of the relative velocity is reversed and
    /// scaled by α, the tangential part kept, momentum conserved, and the
    /// energy the rule reports lost is the change of the kinetic energy and
    /// (1 − α²)(g·σ̂)²/4.
    #[test]
    fn single_collision_follows_the_smooth_rule() {
        let alpha = 0.7;
        let g: [f64; 3] = [1.0, -0.5, 0.25];
        let (u, uprime) = (0.37, 0.81);
        let gn = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        let s = impact_direction(g, gn, u, uprime);
        assert!((s.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-14);
        let gs: f64 = (0..3).map(|k| g[k] * s[k]).sum();
        // cos θ = √u about ĝ.
        assert!((gs - gn * u.sqrt()).abs() < 1e-14);
        let (mut vx, mut vy, mut vz) = (vec![g[0], 0.0], vec![g[1], 0.0], vec![g[2], 0.0]);
        let mut cell = smooth(&mut vx, &mut vy, &mut vz, &[]);
        let prm = params(alpha, Dimension::Three);
        let mut c = Tally::default();
        collide_pair::<f64, 3>(&mut cell, 0, 1, g, gn * gn, &prm, one_rule(alpha), u, uprime, &mut c);
        assert_eq!(c.collisions, 1);
        let v1 = [vx[0], vy[0], vz[0]];
        let v2 = [vx[1], vy[1], vz[1]];
        let g1: Vec<f64> = (0..3).map(|k| v1[k] - v2[k]).collect();
        let gs1: f64 = (0..3).map(|k| g1[k] * s[k]).sum();
        assert!((gs1 + alpha * gs).abs() < 1e-14, "normal part {gs1}, expected {}", -alpha * gs);
        for k in 0..3 {
            assert!(((g1[k] - gs1 * s[k]) - (g[k] - gs * s[k])).abs() < 1e-14, "tangential part changed");
            assert!((v1[k] + v2[k] - g[k]).abs() < 1e-15, "momentum");
        }
        let e1 = 0.5 * (0..3).map(|k| v1[k] * v1[k] + v2[k] * v2[k]).sum::<f64>();
        assert!((0.5 * gn * gn - e1 - c.loss).abs() < 1e-14, "reported loss {} against {}", c.loss, 0.5 * gn * gn - e1);
        assert!((c.loss - (1.0 - alpha * alpha) * gs * gs / 4.0).abs() < 1e-14);
    }

    /// Disks: one collision through the rule reverses the normal part of
    /// g by α and keeps the tangential part, in the plane; many in a cell
    /// conserve momentum and lose what the tallies say.
    #[test]
    fn disk_collisions_follow_the_smooth_rule_in_the_plane() {
        let alpha = 0.6;
        let g: [f64; 3] = [0.8, -0.3, 0.0];
        let gn = (g[0] * g[0] + g[1] * g[1]).sqrt();
        for u in [0.0, 0.2, 0.5, 0.93, 1.0] {
            let s = impact_direction_2d(g, gn, u);
            assert!((s[0] * s[0] + s[1] * s[1] - 1.0).abs() < 1e-14 && s[2] == 0.0);
            // sin θ = 2u − 1 about ĝ, on the forward half circle.
            let (c, sn) = ((g[0] * s[0] + g[1] * s[1]) / gn, (g[0] * s[1] - g[1] * s[0]) / gn);
            assert!((sn - (2.0 * u - 1.0)).abs() < 1e-14 && c >= -1e-15, "u = {u}: cos {c}, sin {sn}");
        }
        let (mut vx, mut vy) = (vec![g[0], 0.0], vec![g[1], 0.0]);
        let mut cell = smooth(&mut vx, &mut vy, &mut [], &[]);
        let prm = params(alpha, Dimension::Two);
        let mut c = Tally::default();
        let u = 0.3;
        collide_pair::<f64, 2>(&mut cell, 0, 1, g, gn * gn, &prm, one_rule(alpha), u, 0.9, &mut c);
        let s = impact_direction_2d(g, gn, u);
        let (g1, gs) = ([vx[0] - vx[1], vy[0] - vy[1]], g[0] * s[0] + g[1] * s[1]);
        let gs1 = g1[0] * s[0] + g1[1] * s[1];
        assert!((gs1 + alpha * gs).abs() < 1e-14, "normal part {gs1}, expected {}", -alpha * gs);
        let t = |v: [f64; 2], n: f64| [v[0] - n * s[0], v[1] - n * s[1]];
        let (t0, t1) = (t([g[0], g[1]], gs), t(g1, gs1));
        assert!((t0[0] - t1[0]).abs() < 1e-14 && (t0[1] - t1[1]).abs() < 1e-14, "tangential part changed");
        assert!((vx[0] + vx[1] - g[0]).abs() < 1e-15 && (vy[0] + vy[1] - g[1]).abs() < 1e-15, "momentum");
        assert!((c.loss - (1.0 - alpha * alpha) * gs * gs / 4.0).abs() < 1e-15);

        let mut vx = vec![0.3, -1.1, 0.7, 2.0, -0.2];
        let mut vy = vec![-0.4, 0.9, 0.1, -0.5, 0.6];
        let (p0, e0) =
            ([vx.iter().sum::<f64>(), vy.iter().sum::<f64>()], 0.5 * vx.iter().chain(&vy).map(|v| v * v).sum::<f64>());
        let (mut gmax, mut rem, mut c) = (10.0, 0.0, Counters::default());
        let cell = smooth(&mut vx, &mut vy, &mut [], &[]);
        collide_cell::<f64, 2>(cell, 0, &mut gmax, &mut rem, &prm, &mut c).unwrap();
        assert!(c.collisions > 5);
        let e1 = 0.5 * vx.iter().chain(&vy).map(|v| v * v).sum::<f64>();
        assert!((vx.iter().sum::<f64>() - p0[0]).abs() < 1e-13 && (vy.iter().sum::<f64>() - p0[1]).abs() < 1e-13);
        assert!((e0 - e1 - c.loss).abs() < 1e-12 * e0, "{e0} - {e1} != {}", c.loss);
    }

    /// The collision integral of a Maxwellian by Monte Carlo, with the
    /// engines' own impact direction: pairs of velocities at T = 1/2
    /// (v_T = 1), n σ^{d−1} = 1, give the collision frequency
    /// ν = β₁⟨|g|⟩ and the cooling rate ζ = β₁⟨|g| ΔE⟩/(d T), ΔE =
    /// (1 − α²)(g·σ̂)²/4 with σ̂ drawn as the collide stage draws it. Both
    /// within 4 standard errors of the closed forms of [`Dimension`]
    /// (a2 = 0: [`Dimension::collision_frequency`] and
    /// [`Dimension::cooling_prefactor`] (1 − α²)).
    #[test]
    fn collision_integral_of_a_maxwellian_matches_the_dimension_constants() {
        use crate::rng::{normal_pair, u01};
        let alpha = 0.7;
        let draws = 400_000u32;
        for d in [Dimension::Two, Dimension::Three] {
            let sd = 0.5f64.sqrt();
            let (mut sg, mut sg2, mut sl, mut sl2) = (0.0, 0.0, 0.0, 0.0);
            for k in 0..draws {
                let r = Sequence::new(17, Purpose::InitVelocity, 0, d.count() as u32, k);
                let (a, b) = (r.block(0), r.block(1));
                let (x1, y1) = normal_pair(a[0], a[1]);
                let (z1, x2) = normal_pair(a[2], a[3]);
                let (y2, z2) = normal_pair(b[0], b[1]);
                let z = if d == Dimension::Three { (z1 - z2) * sd } else { 0.0 };
                let g = [(x1 - x2) * sd, (y1 - y2) * sd, z];
                let gn = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
                let s = match d {
                    Dimension::Two => impact_direction_2d(g, gn, u01(b[2])),
                    Dimension::Three => impact_direction(g, gn, u01(b[2]), u01(b[3])),
                };
                let gs = g[0] * s[0] + g[1] * s[1] + g[2] * s[2];
                let l = gn * 0.25 * (1.0 - alpha * alpha) * gs * gs;
                (sg, sg2, sl, sl2) = (sg + gn, sg2 + gn * gn, sl + l, sl2 + l * l);
            }
            let n = draws as f64;
            let (mg, ml) = (sg / n, sl / n);
            let (eg, el) = (((sg2 / n - mg * mg) / n).sqrt(), ((sl2 / n - ml * ml) / n).sqrt());
            let b1 = d.cross_section();
            let nu = d.collision_frequency();
            assert!((b1 * mg - nu).abs() < 4.0 * b1 * eg, "d = {d}: nu = {} ± {} against {nu}", b1 * mg, b1 * eg);
            let zeta = d.cooling_prefactor() * (1.0 - alpha * alpha);
            let (z, ez) = (b1 * ml / (d.real() * 0.5), b1 * el / (d.real() * 0.5));
            assert!((z - zeta).abs() < 4.0 * ez, "d = {d}: zeta = {z} ± {ez} against {zeta}");
            assert!(ez < 0.005 * zeta, "d = {d}: the Monte Carlo is too short to test anything ({ez})");
        }
    }

    /// Smooth particles' velocities (v_z empty for disks) of these species.
    fn smooth<'a>(
        vx: &'a mut [f64],
        vy: &'a mut [f64],
        vz: &'a mut [f64],
        species: &'a [u8],
    ) -> CellVelocities<'a, f64> {
        CellVelocities { vx, vy, vz, sx: &mut [], sy: &mut [], sz: &mut [], species }
    }

    /// A binary mixture of unequal masses, sizes and α_kl.
    fn mixture() -> crate::species::Mixture {
        use crate::species::{Mixture, Species};
        let sp = |name: &str, mass, diameter| Species { name: name.into(), mass, diameter, particles: 500 };
        Mixture { species: vec![sp("a", 3.0, 1.5), sp("b", 1.0, 1.0)], restitution: vec![0.9, 0.7, 0.7, 0.5] }
    }

    /// A cell of both species conserves the momentum Σ m v = Σ √m w to
    /// round-off and loses exactly the energy it tallies; its pairs collide
    /// by the rule of their species.
    #[test]
    fn mixture_collisions_conserve_momentum_and_tally_their_loss() {
        let m = mixture();
        for d in [Dimension::Two, Dimension::Three] {
            let table = MixtureTable::<f64>::new(&m.rules(d), &m.inverse_sqrt_masses());
            let kinds = [0u8, 1, 1, 0, 1, 0, 1];
            let root = m.sqrt_masses();
            let mut vx: Vec<f64> = (0..7).map(|i| (i as f64 * 0.7).sin()).collect();
            let mut vy: Vec<f64> = (0..7).map(|i| (i as f64 * 1.3).cos()).collect();
            let mut vz: Vec<f64> =
                if d == Dimension::Three { (0..7).map(|i| 0.3 - 0.1 * i as f64).collect() } else { vec![] };
            let momentum = |x: &[f64]| -> f64 { x.iter().zip(&kinds).map(|(w, k)| root[*k as usize] * w).sum() };
            let energy = |vx: &[f64], vy: &[f64], vz: &[f64]| -> f64 {
                0.5 * vx.iter().chain(vy).chain(vz).map(|w| w * w).sum::<f64>()
            };
            let of_kind = |v: &[f64], k: u8| -> Vec<f64> {
                v.iter().zip(&kinds).map(|(w, q)| if *q == k { *w } else { 0.0 }).collect()
            };
            let species_energy = |vx: &[f64], vy: &[f64], vz: &[f64]| -> [f64; 2] {
                [0, 1].map(|k| energy(&of_kind(vx, k), &of_kind(vy, k), &of_kind(vz, k)))
            };
            let (p0, e0) = ([momentum(&vx), momentum(&vy), momentum(&vz)], energy(&vx, &vy, &vz));
            let ek0 = species_energy(&vx, &vy, &vz);
            let (mut gmax, mut rem, mut t, mut c) = (10.0, 0.0, Tally::default(), table.counters());
            let mut by_kind = SpeciesTally::default();
            let prm = params(0.9, d);
            let cell = smooth(&mut vx, &mut vy, &mut vz, &kinds);
            let tk = &mut by_kind;
            match d {
                Dimension::Two => collide_cell_of::<f64, 2, _>(cell, 0, &mut gmax, &mut rem, &prm, &table, &mut t, tk),
                Dimension::Three => {
                    collide_cell_of::<f64, 3, _>(cell, 0, &mut gmax, &mut rem, &prm, &table, &mut t, tk)
                }
            }
            .unwrap();
            t.add_to(&mut c);
            table.merge(&by_kind, &mut c);
            assert!(c.collisions > 10, "{} collisions", c.collisions);
            for (p, q) in p0.iter().zip([momentum(&vx), momentum(&vy), momentum(&vz)]) {
                assert!((p - q).abs() < 1e-13, "d = {d}: momentum {p} -> {q}");
            }
            let e1 = energy(&vx, &vy, &vz);
            assert!((e0 - e1 - c.loss).abs() < 1e-12 * e0, "d = {d}: {e0} - {e1} != {}", c.loss);
            // The tallies: each species' energy change, and every collision in its class.
            for (k, e) in species_energy(&vx, &vy, &vz).iter().enumerate() {
                let de = c.species_energy[k];
                assert!((e - ek0[k] - de).abs() < 1e-12 * e0, "d = {d}, species {k}: {} != {de}", e - ek0[k]);
            }
            assert_eq!(c.pair_collisions.iter().sum::<u64>(), c.collisions);
            assert_eq!(c.pair_collisions[2], 0, "counted at k <= l only");
            assert!([0, 1, 3].iter().all(|&q| c.pair_collisions[q] > 0), "{:?}", c.pair_collisions);
        }
    }

    /// The mixture's collision integral by Monte Carlo with the engine's
    /// pair rule and impact sampler: pairs of species (k, l) drawn from
    /// Maxwellians at unequal T_k, T_l, weighted by the selection's
    /// σ_kl^{d−1}|g|, give the energy loss rate of species k, ζ_kl per unit
    /// partner density, within 4 standard errors of the Maxwellian theory
    /// (`theory::MixtureTheory`), for every pair and d = 2, 3.
    #[test]
    fn mixture_collision_integral_matches_the_maxwellian_cooling_rates() {
        use crate::rng::{normal_pair, u01};
        use crate::theory::MixtureTheory;
        let m = mixture();
        let temps = [0.7, 0.4];
        let draws = 1_000_000u32;
        for d in [Dimension::Two, Dimension::Three] {
            let table = MixtureTable::<f64>::new(&m.rules(d), &m.inverse_sqrt_masses());
            // Partner density 1 for every pair: ζ_kl itself.
            let theory = MixtureTheory::infinite(&m, d);
            for (k, l) in [(0usize, 1usize), (1, 0), (0, 0), (1, 1)] {
                let kinds = [k as u8, l as u8];
                let (mut s, mut s2) = (0.0, 0.0);
                for q in 0..draws {
                    let r = Sequence::new(23, Purpose::InitVelocity, k as u32, 2 * l as u32 + d.count() as u32, q);
                    let (a, b) = (r.block(0), r.block(1));
                    let (x1, y1) = normal_pair(a[0], a[1]);
                    let (z1, x2) = normal_pair(a[2], a[3]);
                    let (y2, z2) = normal_pair(b[0], b[1]);
                    // w = √m v ~ N(0, T) per component.
                    let (ti, tj) = (temps[k].sqrt(), temps[l].sqrt());
                    let mut vx = vec![x1 * ti, x2 * tj];
                    let mut vy = vec![y1 * ti, y2 * tj];
                    let mut vz = if d == Dimension::Three { vec![z1 * ti, z2 * tj] } else { vec![] };
                    let before = 0.5 * (vx[0] * vx[0] + vy[0] * vy[0] + vz.first().map_or(0.0, |z| z * z));
                    let cell = smooth(&mut vx, &mut vy, &mut vz, &kinds);
                    let (g, g2) = match d {
                        Dimension::Two => relative::<f64, 2, _>(&cell, &table, 0, 1),
                        Dimension::Three => relative::<f64, 3, _>(&cell, &table, 0, 1),
                    };
                    let weight = table.weight(&kinds, 0, 1) * g2.sqrt();
                    let rule = table.rule(&kinds, 0, 1);
                    let mut cell = cell;
                    match d {
                        Dimension::Two => collide_smooth::<f64, 2>(&mut cell, 0, 1, g, g2, rule, u01(b[2]), 0.0),
                        Dimension::Three => {
                            collide_smooth::<f64, 3>(&mut cell, 0, 1, g, g2, rule, u01(b[2]), u01(b[3]))
                        }
                    };
                    let after = 0.5 * (vx[0] * vx[0] + vy[0] * vy[0] + vz.first().map_or(0.0, |z| z * z));
                    // −(2/(d T_k)) β₁ σ^{d−1}|g| ΔE_i: this draw's ζ_kl.
                    let z = -2.0 / (d.real() * temps[k]) * d.cross_section() * weight * (after - before);
                    (s, s2) = (s + z, s2 + z * z);
                }
                let n = draws as f64;
                let (mean, err) = (s / n, ((s2 / n - (s / n).powi(2)) / n).sqrt());
                let t = [temps[0], temps[1]];
                let want = theory.pair_cooling_rate(k, l, &t) / m.fractions()[l];
                assert!((mean - want).abs() < 4.0 * err, "d = {d}, ({k}, {l}): {mean} ± {err} against {want}");
                let nu = theory.pair_collision_frequency(k, l, &t) / m.fractions()[l];
                assert!(
                    err < 0.005 * nu,
                    "d = {d}, ({k}, {l}): the Monte Carlo is too short ({err} against nu = {nu})"
                );
            }
        }
    }

    /// The disks' impact angle has density cos θ/2 on (−π/2, π/2): its
    /// histogram over 20 bins of a million draws against the exact bin
    /// probabilities (sin θ₂ − sin θ₁)/2, within 5 standard errors each.
    #[test]
    fn disk_impact_angle_has_the_cosine_density() {
        let g = [0.6f64, 0.8, 0.0];
        let bins = 20usize;
        let mut h = vec![0u32; bins];
        let draws = 1_000_000u32;
        for k in 0..draws {
            let u = crate::rng::u01(Sequence::new(5, Purpose::CollideScatter, 0, 0, 0).block(k)[0]);
            let s = impact_direction_2d(g, 1.0, u);
            let theta = (g[0] * s[1] - g[1] * s[0]).atan2(g[0] * s[0] + g[1] * s[1]);
            let b = (((theta / std::f64::consts::PI + 0.5) * bins as f64) as usize).min(bins - 1);
            h[b] += 1;
        }
        for (b, &count) in h.iter().enumerate() {
            let edge = |k: usize| ((k as f64 / bins as f64 - 0.5) * std::f64::consts::PI).sin();
            let p = (edge(b + 1) - edge(b)) / 2.0;
            let (want, sd) = (p * draws as f64, (p * (1.0 - p) * draws as f64).sqrt());
            assert!((count as f64 - want).abs() < 5.0 * sd, "bin {b}: {count} against {want:.0} ± {sd:.0}");
        }
    }

    #[test]
    fn impact_direction_along_x_axis() {
        let s = impact_direction([2.0f64, 0.0, 0.0], 2.0, 1.0, 0.3);
        assert!((s[0] - 1.0).abs() < 1e-15);
    }

    fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }

    /// One rough collision against the rule: momentum and the angular
    /// momentum (orbital about the origin plus spin) conserved, the normal
    /// contact velocity reversed by α and the tangential one by β, and the
    /// energies lost as counted equal to the closed form.
    #[test]
    fn rough_collision_rule() {
        for (alpha, beta, kappa) in
            [(0.9, 0.0, 0.4), (0.7, 1.0, 0.4), (1.0, 1.0, 2.0 / 3.0), (0.8, -0.5, 0.1), (0.9, -1.0, 0.4)]
        {
            let (mut vx, mut vy, mut vz) = (vec![0.3, -1.1], vec![-0.4, 0.9], vec![1.2, 0.05]);
            let (mut sx, mut sy, mut sz) = (vec![0.2, -0.7], vec![0.5, 0.1], vec![-0.3, 0.4]);
            let rough = crate::theory::Rough { alpha, beta, inertia: kappa };
            let r = RoughRule::new(&rough);
            let g = [vx[0] - vx[1], vy[0] - vy[1], vz[0] - vz[1]];
            let g2 = dot(g, g);
            let (u, up) = (0.37, 0.81);
            let n = impact_direction(g, g2.sqrt(), u, up);
            let contact = |vx: &[f64], vy: &[f64], vz: &[f64], sx: &[f64], sy: &[f64], sz: &[f64]| {
                let g = [vx[0] - vx[1], vy[0] - vy[1], vz[0] - vz[1]];
                let s = [sx[0] + sx[1], sy[0] + sy[1], sz[0] + sz[1]];
                let nxs = cross(n, s);
                [g[0] - nxs[0], g[1] - nxs[1], g[2] - nxs[2]]
            };
            // Positions at contact (σ = 1): r_j = r_i + σ̂; the spin angular
            // momentum of a sphere is I ω = (κ/2) s.
            let ri = [0.1, -0.2, 0.3];
            let rj = [ri[0] + n[0], ri[1] + n[1], ri[2] + n[2]];
            let ang = |vx: &[f64], vy: &[f64], vz: &[f64], sx: &[f64], sy: &[f64], sz: &[f64]| {
                let (li, lj) = (cross(ri, [vx[0], vy[0], vz[0]]), cross(rj, [vx[1], vy[1], vz[1]]));
                [0, 1, 2].map(|k| li[k] + lj[k] + 0.5 * kappa * [sx[0] + sx[1], sy[0] + sy[1], sz[0] + sz[1]][k])
            };
            let gc0 = contact(&vx, &vy, &vz, &sx, &sy, &sz);
            let l0 = ang(&vx, &vy, &vz, &sx, &sy, &sz);
            let p0 = [vx[0] + vx[1], vy[0] + vy[1], vz[0] + vz[1]];
            let mut c = Tally::default();
            {
                let mut v = CellVelocities {
                    vx: &mut vx,
                    vy: &mut vy,
                    vz: &mut vz,
                    sx: &mut sx,
                    sy: &mut sy,
                    sz: &mut sz,
                    species: &[],
                };
                collide_rough(&mut v, 0, 1, g, g2, alpha, &r, u, up, &mut c);
            }
            let gc1 = contact(&vx, &vy, &vz, &sx, &sy, &sz);
            let l1 = ang(&vx, &vy, &vz, &sx, &sy, &sz);
            let p1 = [vx[0] + vx[1], vy[0] + vy[1], vz[0] + vz[1]];
            for k in 0..3 {
                assert!((p1[k] - p0[k]).abs() < 1e-14 && (l1[k] - l0[k]).abs() < 1e-14, "{alpha} {beta}: P or L");
            }
            let (gn0, gn1) = (dot(gc0, n), dot(gc1, n));
            assert!((gn1 + alpha * gn0).abs() < 1e-14);
            let t0 = [0, 1, 2].map(|k| gc0[k] - gn0 * n[k]);
            let t1 = [0, 1, 2].map(|k| gc1[k] - gn1 * n[k]);
            for k in 0..3 {
                assert!((t1[k] + beta * t0[k]).abs() < 1e-14, "{alpha} {beta}: tangential");
            }
            let want =
                0.25 * ((1.0 - alpha * alpha) * gn0 * gn0 + (1.0 - beta * beta) * kappa / (1.0 + kappa) * dot(t0, t0));
            assert!(
                (c.loss + c.rot_loss - want).abs() < 1e-14,
                "{alpha} {beta}: {} + {} vs {want}",
                c.loss,
                c.rot_loss
            );
            if beta == -1.0 {
                assert_eq!((sx[0], sy[1], c.rot_loss), (0.2, 0.1, 0.0));
            }
        }
    }
}
