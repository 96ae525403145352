//! Stage `stream`: free flight over a time τ (docs/method.md §2, §3).
//!
//! In the steady representation the velocities grow between collisions,
//! dw/ds = γ w, and the flight is integrated exactly:
//!
//!   w ← w e^{γτ},   x ← x + w (e^{γτ} − 1)/γ,
//!
//! followed by the domain's periodic wrap ([`Slabs::moved`]: x ∈ [0, L_x),
//! and y, z likewise in a box).
//! In f32 the growth is applied as w + w(e^{γτ} − 1) ([`Real::grow`]), as in
//! the kernel. In the cooling representation γ = 0 and x ← x + w τ. Only the
//! positions the domain stores move (x for slabs, none in a single cell).
//! Rough spheres' spins s grow with the velocities (both temperatures of the
//! HCS decay at one rate, docs/method.md §8). A mixture's particles (w =
//! √m v stored) move by w/√m_k ([`stream_species`], docs/method.md §12).
//!
//! A box with Lees–Edwards boundaries (uniform shear, docs/method.md §13)
//! moves (x, y) with the flow and its sliding images,
//! [`stream_lees_edwards`].
//!
//! With the white-noise thermostat (docs/method.md §9) the stage also kicks
//! every velocity, [`kick`]: w ← w + √(ξ²τ) (n1, n2, n3), n standard
//! normals, so that the Strang schedule of the stream times applies to the
//! heating as well (half kicks around the collisions).

use super::{Particles, Real};
use crate::domain::{BoxGrid, Domain, LeesEdwards, ShearedFlight, Slabs};
use crate::plan::{Flight, StreamMode};
use crate::rng::ziggurat::{Extra, ZIGGURAT, Ziggurat};
use crate::rng::{self, Normals, Purpose, Sequence, cos_sin_turn};

/// Advances all particles of one trajectory by τ and returns the factor by
/// which the kinetic energy was multiplied (e^{2γτ}). (Not inlined: its
/// loops then compile the same wherever it is called; inlined into the
/// step, the column's stream stage took 20 % longer, measured.)
#[inline(never)]
pub fn stream<R: Real>(p: &mut Particles<R>, mode: StreamMode, tau: f64, gamma: f64, domain: &Domain) -> f64 {
    let f = Flight::new(gamma, tau);
    let (growth64, delta, drift) = (f.growth, R::of(f.growth_m1), R::of(f.drift));
    let (growth, length) = (R::of(growth64), R::of(domain.length()));
    // A box's y and z move first, with the velocities before they grow
    // (x moves below, in its own pass with w_x).
    if let (true, Some(b)) = (mode.moves, domain.grid()) {
        move_yz(p, drift, b);
    }
    match (mode.moves && domain.has_positions(), mode.grows) {
        (false, true) => {
            for v in [&mut p.vx, &mut p.vy, &mut p.vz] {
                v.iter_mut().for_each(|w| *w = w.grow(growth, delta));
            }
        }
        (true, false) => move_all(&mut p.x, &p.vx, drift, length),
        (true, true) => {
            // One pass over (x, w_x): the move uses w_x before it grows.
            for (x, w) in p.x.iter_mut().zip(&mut p.vx) {
                *x = Slabs::moved(*x, *w, drift, length);
                *w = w.grow(growth, delta);
            }
            for v in [&mut p.vy, &mut p.vz] {
                v.iter_mut().for_each(|w| *w = w.grow(growth, delta));
            }
        }
        (false, false) => {}
    }
    if mode.grows {
        for v in [&mut p.sx, &mut p.sy, &mut p.sz] {
            v.iter_mut().for_each(|w| *w = w.grow(growth, delta));
        }
        R::energy_growth(growth, delta)
    } else {
        1.0
    }
}

/// The stream stage of a box spread over the current rayon pool: the same
/// arithmetic per particle as [`stream`] (each coordinate moved with its
/// velocity before the velocity grows), on chunks of each axis.
pub fn stream_parallel<R: Real>(p: &mut Particles<R>, mode: StreamMode, tau: f64, gamma: f64, grid: &BoxGrid) -> f64 {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 14;
    let f = Flight::new(gamma, tau);
    let (growth, delta, drift) = (R::of(f.growth), R::of(f.growth_m1), R::of(f.drift));
    let axes = [
        (&mut p.x, &mut p.vx, grid.length[0]),
        (&mut p.y, &mut p.vy, grid.length[1]),
        (&mut p.z, &mut p.vz, grid.length[2]),
    ];
    for (pos, vel, length) in axes {
        let length = R::of(length);
        // The three cases as their own loops (a flag tested per particle
        // kept the loop from being compiled as tightly as the serial one).
        match (mode.moves, mode.grows) {
            (true, false) => pos
                .par_chunks_mut(CHUNK)
                .zip(vel.par_chunks(CHUNK))
                .for_each(|(pos, vel)| move_all(pos, vel, drift, length)),
            (true, true) => pos.par_chunks_mut(CHUNK).zip(vel.par_chunks_mut(CHUNK)).for_each(|(pos, vel)| {
                for (x, w) in pos.iter_mut().zip(vel) {
                    *x = Slabs::moved(*x, *w, drift, length);
                    *w = w.grow(growth, delta);
                }
            }),
            (false, true) => vel.par_chunks_mut(CHUNK).for_each(|vel| {
                for w in vel {
                    *w = w.grow(growth, delta);
                }
            }),
            (false, false) => {}
        }
    }
    if !mode.grows {
        return 1.0;
    }
    for v in [&mut p.sx, &mut p.sy, &mut p.sz] {
        v.par_chunks_mut(CHUNK).for_each(|v| v.iter_mut().for_each(|w| *w = w.grow(growth, delta)));
    }
    R::energy_growth(growth, delta)
}

/// The stream stage of a box with Lees–Edwards boundaries (docs/method.md
/// §13; real time, one component): (x, y) by [`LeesEdwards::moved`] with
/// the peculiar velocity before the shear, z by the periodic wrap. The
/// velocities' shear V_x −= a τ V_y follows ([`shear`]). Over the rayon
/// pool where `parallel`, with the same result.
pub fn stream_lees_edwards<R: Real>(p: &mut Particles<R>, f: &ShearedFlight<R>, grid: &BoxGrid, parallel: bool) {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 14;
    let one = |(x, y, wx, wy): (&mut [R], &mut [R], &[R], &[R])| {
        for (((x, y), &wx), &wy) in x.iter_mut().zip(y.iter_mut()).zip(wx).zip(wy) {
            (*x, *y) = LeesEdwards::moved(*x, *y, wx, wy, f);
        }
    };
    let lz = R::of(grid.length[2]);
    if parallel {
        (p.x.par_chunks_mut(CHUNK).zip(p.y.par_chunks_mut(CHUNK)))
            .zip(p.vx.par_chunks(CHUNK).zip(p.vy.par_chunks(CHUNK)))
            .for_each(|((x, y), (wx, wy))| one((x, y, wx, wy)));
        p.z.par_chunks_mut(CHUNK).zip(p.vz.par_chunks(CHUNK)).for_each(|(z, w)| move_all(z, w, f.tau, lz));
    } else {
        one((&mut p.x, &mut p.y, &p.vx, &p.vy));
        // A planar box stores no z.
        move_all(&mut p.z, &p.vz, f.tau, lz);
    }
}

/// The stream stage of a mixture (docs/method.md §12): particle i of
/// species k moves with its velocity v = w/√m_k, x ← x + w (drift/√m_k)
/// (`scale[k]` = 1/√m_k), then w grows (the same growth for every species:
/// w ∝ v). Over the rayon pool where `parallel`, with the same result.
pub fn stream_species<R: Real>(
    p: &mut Particles<R>,
    mode: StreamMode,
    (tau, gamma): (f64, f64),
    domain: &Domain,
    scale: &[f64],
    parallel: bool,
) -> f64 {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 14;
    let f = Flight::new(gamma, tau);
    let (growth, delta) = (R::of(f.growth), R::of(f.growth_m1));
    let drifts: Vec<R> = scale.iter().map(|s| R::of(f.drift * s)).collect();
    let lengths: [f64; 3] = match domain {
        Domain::Single => [0.0; 3],
        Domain::Slabs(s) => [s.length, 0.0, 0.0],
        Domain::Box(b) => b.length,
    };
    let kinds = &p.species;
    let axes =
        [(&mut p.x, &mut p.vx, lengths[0]), (&mut p.y, &mut p.vy, lengths[1]), (&mut p.z, &mut p.vz, lengths[2])];
    for (pos, vel, length) in axes {
        let length = R::of(length);
        let moves = mode.moves && !pos.is_empty();
        let one = |(pos, vel, kinds): (&mut [R], &mut [R], &[u8])| {
            for ((x, w), &k) in pos.iter_mut().zip(vel.iter_mut()).zip(kinds) {
                *x = Slabs::moved(*x, *w, drifts[k as usize], length);
                if mode.grows {
                    *w = w.grow(growth, delta);
                }
            }
        };
        if moves {
            if parallel {
                (pos.par_chunks_mut(CHUNK).zip(vel.par_chunks_mut(CHUNK)).zip(kinds.par_chunks(CHUNK)))
                    .for_each(|((a, b), c)| one((a, b, c)));
            } else {
                one((pos, vel, kinds));
            }
        } else if mode.grows {
            vel.iter_mut().for_each(|w| *w = w.grow(growth, delta));
        }
    }
    if mode.grows { R::energy_growth(growth, delta) } else { 1.0 }
}

/// y and z of a box moved by w·drift and wrapped (out of line: the slabs'
/// stream stays as it was).
#[inline(never)]
fn move_yz<R: Real>(p: &mut Particles<R>, drift: R, b: &BoxGrid) {
    for (pos, w, l) in [(&mut p.y, &p.vy, b.length[1]), (&mut p.z, &p.vz, b.length[2])] {
        move_all(pos, w, drift, R::of(l));
    }
}

/// `pos[i] = Slabs::moved(pos[i], vel[i], drift, length)` for every i, in
/// blocks of 8: a block whose moves all stay inside [0, L) (nearly all) is
/// written without a branch per particle, which the compiler vectorises; a
/// block with a wrap (or a NaN) takes [`Slabs::moved`] particle by
/// particle. The same arithmetic either way, so the same bits.
#[inline(always)]
pub(super) fn move_all<R: Real>(pos: &mut [R], vel: &[R], drift: R, length: R) {
    const B: usize = 8;
    let mut ps = pos.chunks_exact_mut(B);
    let mut vs = vel.chunks_exact(B);
    for (p, v) in (&mut ps).zip(&mut vs) {
        let mut y = [R::ZERO; B];
        let mut inside = true;
        for k in 0..B {
            y[k] = p[k] + v[k] * drift;
            inside &= (y[k] >= R::ZERO) & (y[k] < length);
        }
        if inside {
            p.copy_from_slice(&y);
        } else {
            for k in 0..B {
                p[k] = Slabs::moved(p[k], v[k], drift, length);
            }
        }
    }
    for (x, &w) in ps.into_remainder().iter_mut().zip(vs.remainder()) {
        *x = Slabs::moved(*x, w, drift, length);
    }
}

/// The thermostat's kicks of one stream stage.
#[derive(Clone, Copy, Debug)]
pub struct Kick {
    pub seed: u64,
    pub step: u32,
    /// The trajectory's ensemble index.
    pub traj: u32,
    /// 0 for the stream of a step, 1 for the half stream that synchronises
    /// a sample (a different block of the same counters).
    pub block: u32,
    /// √(ξ² τ): the standard deviation of each component's kick.
    pub sd: f64,
    /// How the normals are drawn ([`Normals`]).
    pub normals: Normals,
}

/// Box–Muller as [`rng::normal_pair`], with the inlined cos and sin of the
/// collide stage ([`cos_sin_turn`], within 1e-15 of libm).
#[inline(always)]
fn normal_pair(a: u32, b: u32) -> (f64, f64) {
    let r = (-2.0 * rng::u01_open0(a).ln()).sqrt();
    let (c, s) = cos_sin_turn(rng::u01(b));
    (r * c, r * s)
}

/// Kicks every velocity of one trajectory: particle i (in its storage
/// order) draws block `block` of (Kick, step, traj, i), whose first three
/// words are its three normals by the ziggurat ([`Ziggurat::normal`]; the
/// fourth word and blocks block + 2, block + 4, … feed the rare slow path,
/// [`Extra`]). Returns the kinetic energy added, Σ ((w + δ)² − w²)/2.
/// Where the CPU has AVX2, the blocks of 8 particles are made at once
/// ([`Sequence::block_x8`]): the same words, so the same bits.
pub fn kick<R: Real>(p: &mut Particles<R>, k: &Kick) -> f64 {
    if k.normals == Normals::BoxMuller {
        let sd = R::of(k.sd);
        return kick_box_muller(p, k, |_| sd);
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { kick_avx2(p, k) };
    }
    let seq = Sequence::new(k.seed, Purpose::Kick, k.step, k.traj, 0);
    let sd = R::of(k.sd);
    kick_with(p, k, seq, |first| blocks_one_by_one(&seq, first, k.block), |_| sd)
}

/// Uniform shear over τ in the flow's frame (docs/method.md §13; `shear`.rs):
/// V_x ← V_x − γ V_y with the strain γ = a τ, the exact solution of
/// dV_x/dt = −a V_y (V_y fixed); returns the kinetic energy it adds,
/// Σ (V_x′² − V_x²)/2, in f64.
pub fn shear<R: Real>(p: &mut Particles<R>, strain: f64) -> f64 {
    let g = R::of(strain);
    let mut added = 0.0;
    for (x, &y) in p.vx.iter_mut().zip(&p.vy) {
        let before = x.f64();
        *x -= g * y;
        added += 0.5 * (x.f64() - before) * (x.f64() + before);
    }
    added
}

/// A mixture's kicks (docs/method.md §12): the same normals as [`kick`],
/// particle i's scaled by `scale[species]` (1/√m_k: every particle's
/// momentum gets the variance ξ²τ, its stored w = √m v the variance ξ²τ/m_k).
pub fn kick_species<R: Real>(p: &mut Particles<R>, k: &Kick, scale: &[f64]) -> f64 {
    let seq = Sequence::new(k.seed, Purpose::Kick, k.step, k.traj, 0);
    let sds: Vec<R> = scale.iter().map(|s| R::of(k.sd * s)).collect();
    let kinds = std::mem::take(&mut p.species);
    let sd = |i: usize| sds[kinds[i] as usize];
    let added = if k.normals == Normals::BoxMuller {
        kick_box_muller(p, k, sd)
    } else {
        kick_with(p, k, seq, |first| blocks_one_by_one(&seq, first, k.block), sd)
    };
    p.species = kinds;
    added
}

/// Block `block` of particles first, …, first + 7, one Philox call each.
#[inline(always)]
fn blocks_one_by_one(seq: &Sequence, first: u32, block: u32) -> [[u32; 4]; 8] {
    std::array::from_fn(|l| seq.with_index(first + l as u32).block(block))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn kick_avx2<R: Real>(p: &mut Particles<R>, k: &Kick) -> f64 {
    let seq = Sequence::new(k.seed, Purpose::Kick, k.step, k.traj, 0);
    let sd = R::of(k.sd);
    kick_with(
        p,
        k,
        seq,
        |first| {
            // SAFETY: this function runs only where the CPU has AVX2.
            let w = unsafe { seq.block_x8(first, k.block) };
            std::array::from_fn(|l| [w[0][l], w[1][l], w[2][l], w[3][l]])
        },
        |_| sd,
    )
}

/// One particle's kick from the words `r` of its block (word q for
/// component q < D, the fourth and further blocks for the slow path,
/// [`Extra`]; disks, D = 2, leave the third word unused); returns the energy
/// it adds, Σ ((w + δ)² − w²)/2 in f64.
#[inline(always)]
fn kick_particle<R: Real, const D: usize>(
    z: &Ziggurat,
    seq: Sequence,
    block: u32,
    r: [u32; 4],
    sd: R,
    v: [&mut R; D],
) -> f64 {
    let mut extra = Extra::new(seq, block, r[3]);
    let mut more = || extra.word();
    let w: [R; D] = std::array::from_fn(|q| *v[q]);
    let mut after = [R::ZERO; D];
    for q in 0..D {
        after[q] = w[q] + sd * R::of(z.normal(r[q], &mut more));
    }
    for (v, a) in v.into_iter().zip(after) {
        *v = a;
    }
    energy_added(w, after)
}

/// Σ ((w + δ)² − w²)/2 of the stored values before (`w`) and after a kick,
/// in f64.
#[inline(always)]
fn energy_added<R: Real, const D: usize>(w: [R; D], after: [R; D]) -> f64 {
    (0..D).map(|q| 0.5 * (after[q].f64() - w[q].f64()) * (after[q].f64() + w[q].f64())).sum::<f64>()
}

/// The GPU kernel's kicks in f64 (its CPU mirror, [`Normals::BoxMuller`]):
/// block `block` of (Kick, step, traj, i), two Box–Muller pairs of which
/// three normals are used (disks: the first pair), scaled by particle i's
/// `sd(i)`.
fn kick_box_muller<R: Real>(p: &mut Particles<R>, k: &Kick, sd: impl Fn(usize) -> R) -> f64 {
    let n = p.vx.len();
    let planar = p.vz.is_empty();
    let (vx, vy, vz) = (&mut p.vx[..n], &mut p.vy[..n], &mut p.vz[..]);
    let mut added = 0.0;
    for i in 0..n {
        let r = Sequence::new(k.seed, Purpose::Kick, k.step, k.traj, i as u32).block(k.block);
        let (a, b) = normal_pair(r[0], r[1]);
        let sd = sd(i);
        if planar {
            let w = [vx[i], vy[i]];
            let after = [w[0] + sd * R::of(a), w[1] + sd * R::of(b)];
            (vx[i], vy[i]) = (after[0], after[1]);
            added += energy_added(w, after);
            continue;
        }
        let (c, _) = normal_pair(r[2], r[3]);
        let w = [vx[i], vy[i], vz[i]];
        let after = [w[0] + sd * R::of(a), w[1] + sd * R::of(b), w[2] + sd * R::of(c)];
        (vx[i], vy[i], vz[i]) = (after[0], after[1], after[2]);
        added += energy_added(w, after);
    }
    added
}

/// [`kick`]'s loop, 8 particles at a time: `blocks(first)` gives the kick
/// blocks of particles first, …, first + 7 of `seq`, `sd(i)` particle i's
/// standard deviation.
#[inline(always)]
fn kick_with<R: Real>(
    p: &mut Particles<R>,
    k: &Kick,
    seq: Sequence,
    blocks: impl Fn(u32) -> [[u32; 4]; 8],
    sd: impl Fn(usize) -> R,
) -> f64 {
    let z: &Ziggurat = &ZIGGURAT;
    let n = p.vx.len();
    let (vx, vy) = (&mut p.vx[..n], &mut p.vy[..n]);
    let mut added = 0.0;
    // One loop per dimension: no branch in the particle loop.
    if p.vz.is_empty() {
        for first in (0..n).step_by(8) {
            let r = blocks(first as u32);
            for (l, r) in r.iter().enumerate().take(n - first) {
                let (i, s) = (first + l, seq.with_index((first + l) as u32));
                added += kick_particle(z, s, k.block, *r, sd(i), [&mut vx[i], &mut vy[i]]);
            }
        }
        return added;
    }
    let vz = &mut p.vz[..n];
    for first in (0..n).step_by(8) {
        let r = blocks(first as u32);
        for (l, r) in r.iter().enumerate().take(n - first) {
            let i = first + l;
            added +=
                kick_particle(z, seq.with_index(i as u32), k.block, *r, sd(i), [&mut vx[i], &mut vy[i], &mut vz[i]]);
        }
    }
    added
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dimension::Dimension;

    fn slabs(length: f64) -> Domain {
        Domain::Slabs(Slabs { cells: 1, width: length, length })
    }

    /// The shear's flight is V_x − γ V_y exactly (V_y, V_z untouched), and
    /// it returns the energy it adds.
    #[test]
    fn shear_flight_is_exact_and_returns_its_work() {
        let mut p =
            Particles { vx: vec![0.5, -1.0, 2.0], vy: vec![1.0, 0.25, -3.0], vz: vec![0.1; 3], ..Default::default() };
        let before = p.kinetic_energy();
        let added = shear(&mut p, 0.2);
        assert_eq!(p.vx, vec![0.5 - 0.2, -1.0 - 0.05, 2.0 + 0.6]);
        assert_eq!((p.vy.clone(), p.vz.clone()), (vec![1.0, 0.25, -3.0], vec![0.1; 3]));
        let change = p.kinetic_energy() - before;
        assert!((added - change).abs() < 1e-12, "{added} vs {change}");
    }

    #[test]
    fn exact_flight_matches_integration() {
        let mut p = Particles {
            x: vec![0.5, 4.9],
            vx: vec![1.0, 2.0],
            vy: vec![0.0, -1.0],
            vz: vec![0.3, 0.0],
            ..Default::default()
        };
        let (g, tau, l) = (0.3, 0.1, 5.0);
        let f = stream(&mut p, StreamMode::MOVE_AND_GROW, tau, g, &slabs(l));
        assert!((f - (2.0 * g * tau).exp()).abs() < 1e-15);
        // ∫0^τ w0 e^{γs} ds = w0 (e^{γτ} − 1)/γ
        let d = ((g * tau).exp() - 1.0) / g;
        assert!((p.x[0] - (0.5 + d)).abs() < 1e-14);
        assert!((p.x[1] - (4.9 + 2.0 * d - 5.0)).abs() < 1e-14, "wrapped: {}", p.x[1]);
        assert!((p.vy[1] + (g * tau).exp()).abs() < 1e-15);
    }

    #[test]
    fn wrap_handles_many_periods() {
        let mut p: Particles =
            Particles { x: vec![0.1], vx: vec![-23.0], vy: vec![0.0], vz: vec![0.0], ..Default::default() };
        stream(&mut p, StreamMode::MOVE_ONLY, 1.0, 0.0, &slabs(1.0));
        assert!((p.x[0] - 0.1).abs() < 1e-12 && (0.0..1.0).contains(&p.x[0]));
    }

    /// In f32 the growth has no systematic error: 1000 steps at the α = 0.9
    /// steady γ multiply the energy by e^{2000γΔs} within 5 × 10⁻⁶, and the
    /// returned factors agree. (Growing by 1 + δ rounded to f32 was off by
    /// −8 × 10⁻⁵ here: γ too small by 2.5 × 10⁻⁵.)
    #[test]
    fn f32_growth_is_unbiased_over_many_steps() {
        let n = 3000;
        let v = |k: usize| (0..n).map(|i| ((i * 7 + k) % 101) as f32 * 0.01 - 0.5).collect::<Vec<f32>>();
        let mut p: Particles<f32> = Particles { x: vec![0.0; n], vx: v(0), vy: v(1), vz: v(2), ..Default::default() };
        let e0 = p.kinetic_energy();
        let (g, tau) = (0.158_319_716_147_514_28, 0.01);
        let mut factor = 1.0;
        for _ in 0..1000 {
            factor *= stream(&mut p, StreamMode::GROW_ONLY, tau, g, &Domain::Single);
        }
        let want = (2.0 * g * tau * 1000.0).exp();
        let got = p.kinetic_energy() / e0;
        assert!((got / want - 1.0).abs() < 5e-6, "energy grew by {got}, exact {want}");
        assert!((factor / want - 1.0).abs() < 5e-6, "tallied {factor}, exact {want}");
    }

    /// The kicks have the variance they are asked for, are independent
    /// between components, and the energy they report is the energy added.
    #[test]
    fn kicks_have_the_requested_variance() {
        let n = 20_003;
        let mut p: Particles = Particles::at_rest(n, 0, false);
        let k = Kick { seed: 5, step: 3, traj: 1, block: 0, sd: 0.3, normals: Normals::Ziggurat };
        let added = kick(&mut p, &k);
        assert!((added - p.kinetic_energy()).abs() < 1e-9);
        let var = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>() / n as f64;
        // The variance of a variance estimate of n normals: 2σ⁴/n; 5 sd.
        let band = 5.0 * (2.0f64 / n as f64).sqrt() * 0.09;
        for v in [&p.vx, &p.vy, &p.vz] {
            assert!((var(v) - 0.09).abs() < band, "{} vs 0.09 ± {band}", var(v));
        }
        let cov = (0..n).map(|i| p.vx[i] * p.vy[i]).sum::<f64>() / n as f64;
        assert!(cov.abs() < 5.0 * 0.09 / (n as f64).sqrt());
        // The portable loop gives the bits of the one `kick` runs (AVX2 here).
        let mut r: Particles = Particles::at_rest(n, 0, false);
        let seq = Sequence::new(k.seed, Purpose::Kick, k.step, k.traj, 0);
        let added_portable = kick_with(&mut r, &k, seq, |first| blocks_one_by_one(&seq, first, k.block), |_| k.sd);
        // A mixture's kicks: the same normals, scaled per species.
        let mut m: Particles = Particles::at_rest(n, 0, false);
        m.species = (0..n).map(|i| (i % 2) as u8).collect();
        kick_species(&mut m, &k, &[1.0, 0.5]);
        assert!((0..n).all(|i| m.vx[i] == p.vx[i] * [1.0, 0.5][i % 2]));
        assert_eq!((added.to_bits(), &r.vx, &r.vz), (added_portable.to_bits(), &p.vx, &p.vz));
        // Another block draws other numbers.
        let mut q: Particles = Particles::at_rest(n, 0, false);
        kick(&mut q, &Kick { block: 1, ..k });
        assert_ne!(p.vx[0], q.vx[0]);
        // Disks take the first two normals (the same bits) and store no v_z;
        // the energy reported is theirs; likewise the Box–Muller mirror.
        let mut d: Particles = Particles::at_rest_in(n, 0, Dimension::Two, false);
        let added = kick(&mut d, &k);
        assert!(d.vz.is_empty() && d.vx == p.vx && d.vy == p.vy);
        assert!((added - d.kinetic_energy()).abs() < 1e-9);
        let (mut b, mut b3): (Particles, Particles) =
            (Particles::at_rest_in(n, 0, Dimension::Two, false), Particles::at_rest(n, 0, false));
        let bm = Kick { normals: Normals::BoxMuller, ..k };
        let added = kick(&mut b, &bm);
        kick(&mut b3, &bm);
        assert!(b.vz.is_empty() && b.vx == b3.vx && b.vy == b3.vy);
        assert!((added - b.kinetic_energy()).abs() < 1e-9);
    }
}
