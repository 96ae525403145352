//! Stage `bin`: sort the particles of one trajectory by cell (docs/method.md §2).
//!
//! The domain says which cell a position is in ([`Slabs::cell_of`]: for
//! slabs, the layer l = floor(x/Δx) ∈ [0, M)). A counting sort (count, exclusive
//! scan, stable scatter) keeps the particles of a layer contiguous, in their
//! previous relative order, so layer l holds particles offsets[l]..offsets[l+1].
//! Stability makes the result independent of how the sort is parallelised,
//! which a GPU counting sort must reproduce.

use super::{Particles, Real};
use crate::domain::{BoxGrid, Slabs};

/// Sub-histograms of the count: particle i is counted in histogram i mod
/// SUB. Consecutive particles mostly share a layer (the input is sorted), and
/// one histogram would chain every `count[l] += 1` through the same memory
/// cell, waiting on store forwarding each time; SUB of them do not.
pub const SUB: usize = 4;

/// Length of the `counts` scratch of [`bin`] for M layers: the cursors and
/// the SUB sub-histograms.
pub const fn counts_len(m: usize) -> usize {
    (SUB + 1) * m
}

/// The exclusive scan of the summed sub-histograms `sub` (SUB of M
/// counts): the offsets of the M cells (and the total N at `offsets[M]`),
/// and each cell's write cursor at its offset.
#[inline(always)]
fn scan(offsets: &mut [u32], cursors: &mut [u32], sub: &[u32], n: usize) {
    let m = cursors.len();
    let mut acc = 0u32;
    for l in 0..m {
        offsets[l] = acc;
        cursors[l] = acc;
        acc += (0..SUB).map(|q| sub[q * m + l]).sum::<u32>();
    }
    offsets[m] = acc;
    debug_assert_eq!(acc as usize, n);
}

/// Re-bins `p` into `scratch` and swaps them. `offsets` (length M+1) holds the
/// previous binning on entry and the new one on exit; `counts` (length
/// [`counts_len`]`(M)`) and `layer` (length N) are scratch. Returns the
/// number of particles that moved by more than one layer since the previous
/// binning (periodic distance).
///
/// The same three phases as `shaders/bin.wgsl` (count, exclusive scan, stable
/// scatter in the previous order); the count's sub-histograms play the part
/// of the kernel's atomic counters.
#[allow(clippy::needless_range_loop)]
pub fn bin<R: Real>(
    p: &mut Particles<R>,
    scratch: &mut Particles<R>,
    offsets: &mut [u32],
    counts: &mut [u32],
    layer: &mut [u32],
    slabs: &Slabs,
) -> u64 {
    let inv_dx = slabs.inv_width::<R>();
    let m = offsets.len() - 1;
    let n = p.x.len();
    let (counts, sub) = counts[..counts_len(m)].split_at_mut(m);
    sub.iter_mut().for_each(|c| *c = 0);
    let mut jumps = 0u64;
    // Count, and compare with the old layer (known from the old offsets).
    // A move by more than one layer (periodic distance d > 1) is one with
    // w = (l − old + 1) mod M > 2; M ≤ 3 has no such moves.
    let mu = m as u32;
    for old in 0..mu {
        let (a, b) = (offsets[old as usize] as usize, offsets[old as usize + 1] as usize);
        for (i, (x, li)) in p.x[a..b].iter().zip(&mut layer[a..b]).enumerate() {
            let l = Slabs::cell_of(*x, inv_dx, mu);
            *li = l;
            sub[((a + i) % SUB) * m + l as usize] += 1;
            let mut w = l + mu + 1 - old;
            if w >= mu {
                w -= mu;
            }
            if w >= mu {
                w -= mu;
            }
            jumps += (w > 2) as u64;
        }
    }
    if m <= 3 {
        jumps = 0;
    }
    // Exclusive scan of the summed sub-histograms.
    scan(offsets, counts, sub, n);
    // Stable scatter. Every array re-sliced to length n: one bounds check
    // per particle, and the compiler keeps the pointers in registers.
    let (layer, x, vx, vy, vz) = (&layer[..n], &p.x[..n], &p.vx[..n], &p.vy[..n], &p.vz[..n]);
    let (sx, svx, svy, svz) = (&mut scratch.x[..n], &mut scratch.vx[..n], &mut scratch.vy[..n], &mut scratch.vz[..n]);
    let counts = &mut counts[..m];
    for (i, &l) in layer.iter().enumerate() {
        let c = &mut counts[l as usize];
        let j = *c as usize;
        *c += 1;
        assert!(j < n);
        sx[j] = x[i];
        svx[j] = vx[i];
        svy[j] = vy[i];
        svz[j] = vz[i];
    }
    if p.is_rough() {
        // The spins follow their particles: the same stable scatter again
        // (a second pass keeps the smooth loop as it was).
        counts[..m].copy_from_slice(&offsets[..m]);
        let (ox, oy, oz) = (&p.sx[..n], &p.sy[..n], &p.sz[..n]);
        let (dx, dy, dz) = (&mut scratch.sx[..n], &mut scratch.sy[..n], &mut scratch.sz[..n]);
        for i in 0..n {
            let l = layer[i] as usize;
            let j = counts[l] as usize;
            counts[l] += 1;
            dx[j] = ox[i];
            dy[j] = oy[i];
            dz[j] = oz[i];
        }
    }
    std::mem::swap(p, scratch);
    jumps
}

/// The same for a box: particle i's cell from (x, y, z)
/// ([`BoxGrid::cell_of`]), the same scan and stable scatter, positions,
/// velocities and spins each in their own pass. Returns the moves by more
/// than one cell along any axis (periodic distance, as for slabs; an axis of
/// 3 or fewer cells has none).
#[allow(clippy::needless_range_loop)]
#[inline(never)]
pub fn bin_box<R: Real>(
    p: &mut Particles<R>,
    scratch: &mut Particles<R>,
    offsets: &mut [u32],
    counts: &mut [u32],
    cell: &mut [u32],
    grid: &BoxGrid,
) -> u64 {
    let m = offsets.len() - 1;
    let n = p.x.len();
    let inv = grid.inv_width::<R>();
    let (counts, sub) = counts[..counts_len(m)].split_at_mut(m);
    sub.iter_mut().for_each(|c| *c = 0);
    let mut jumps = 0u64;
    for old in 0..m as u32 {
        let (a, b) = (offsets[old as usize] as usize, offsets[old as usize + 1] as usize);
        let was = grid.coordinates(old);
        for i in a..b {
            let l = grid.cell_of([p.x[i], p.y[i], p.z[i]], inv);
            cell[i] = l;
            sub[(i % SUB) * m + l as usize] += 1;
            let now = grid.coordinates(l);
            jumps += (0..3).any(|k| {
                let nk = grid.cells[k];
                let d = (now[k] + nk - was[k]) % nk;
                nk > 3 && d > 1 && d < nk - 1
            }) as u64;
        }
    }
    scan(offsets, counts, sub, n);
    let offsets = &*offsets;
    let cell = &*cell;
    let mut scatter = |from: [&[R]; 3], to: [&mut [R]; 3]| {
        counts[..m].copy_from_slice(&offsets[..m]);
        let ([f0, f1, f2], [t0, t1, t2]) = (from, to);
        for i in 0..n {
            let l = cell[i] as usize;
            let j = counts[l] as usize;
            counts[l] += 1;
            (t0[j], t1[j], t2[j]) = (f0[i], f1[i], f2[i]);
        }
    };
    scatter([&p.x, &p.y, &p.z], [&mut scratch.x, &mut scratch.y, &mut scratch.z]);
    scatter([&p.vx, &p.vy, &p.vz], [&mut scratch.vx, &mut scratch.vy, &mut scratch.vz]);
    if p.is_rough() {
        scatter([&p.sx, &p.sy, &p.sz], [&mut scratch.sx, &mut scratch.sy, &mut scratch.sz]);
    }
    std::mem::swap(p, scratch);
    jumps
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::Domain;

    const SLABS: Slabs = Slabs { cells: 4, width: 1.0, length: 4.0 };

    #[test]
    fn counting_sort_is_stable_and_counts_jumps() {
        // 4 layers of width 1; all particles start binned in layer 0.
        let x = vec![3.5, 0.2, 2.1, 0.9, 3.9, 1.5];
        let mut p: Particles = Particles {
            vx: (0..6).map(|i| i as f64).collect(),
            vy: vec![0.0; 6],
            vz: vec![0.0; 6],
            x,
            ..Default::default()
        };
        let mut s = Particles::at_rest(6, 1, false);
        let mut off = vec![0, 6, 6, 6, 6];
        let mut cnt = vec![0; counts_len(4)];
        let mut lay = vec![0; 6];
        let jumps = bin(&mut p, &mut s, &mut off, &mut cnt, &mut lay, &SLABS);
        assert_eq!(off, vec![0, 2, 3, 4, 6]);
        // Stable: original indices in order within each layer.
        assert_eq!(p.vx, vec![1.0, 3.0, 5.0, 2.0, 0.0, 4.0]);
        // From layer 0: to 2 is a jump; to 3 is a periodic neighbour.
        assert_eq!(jumps, 1);
    }

    /// Rough spheres: the spins are permuted with their particles.
    #[test]
    fn spins_follow_their_particles() {
        let x = vec![3.5, 0.2, 2.1, 0.9, 3.9, 1.5];
        let mut p: Particles = Particles { x, ..Particles::at_rest(6, 1, true) };
        for i in 0..6 {
            (p.vx[i], p.sx[i], p.sy[i], p.sz[i]) = (i as f64, 10.0 + i as f64, 20.0 + i as f64, -(i as f64));
        }
        let mut s = Particles::at_rest(6, 1, true);
        let (mut off, mut cnt, mut lay) = (vec![0, 6, 6, 6, 6], vec![0; counts_len(4)], vec![0; 6]);
        bin(&mut p, &mut s, &mut off, &mut cnt, &mut lay, &SLABS);
        for i in 0..6 {
            let k = p.vx[i];
            assert_eq!((p.sx[i], p.sy[i], p.sz[i]), (10.0 + k, 20.0 + k, -k));
        }
    }

    /// A box one cell across bins exactly as the slabs of its x cells; a
    /// full box sorts by cell (x fastest, then y, then z), stably.
    #[test]
    fn a_box_bins_like_slabs_and_sorts_by_cell() {
        let x = vec![3.5, 0.2, 2.1, 0.9, 3.9, 1.5];
        let mk = |y: Vec<f64>| {
            let mut p: Particles = Particles::at_rest(6, 3, false);
            (p.x, p.y, p.z) = (x.clone(), y, vec![0.5; 6]);
            p.vx = (0..6).map(|i| i as f64).collect();
            p
        };
        let (mut p, mut s) = (mk(vec![0.5; 6]), Particles::at_rest(6, 3, false));
        let (mut off, mut cnt, mut lay) = (vec![0, 6, 6, 6, 6], vec![0; counts_len(4)], vec![0; 6]);
        let grid = BoxGrid::new([4, 1, 1], [4.0, 1.0, 1.0]);
        let jumps = bin_box(&mut p, &mut s, &mut off, &mut cnt, &mut lay, &grid);
        assert_eq!(off, vec![0, 2, 3, 4, 6]);
        assert_eq!(p.vx, vec![1.0, 3.0, 5.0, 2.0, 0.0, 4.0]);
        assert_eq!(jumps, 1);
        assert_eq!(Domain::Box(grid).cells(), 4);
        // 2 × 2 × 1: y splits each half in x; cell i + 2j.
        let mut p = mk(vec![0.1, 0.9, 0.9, 0.1, 0.1, 0.1]);
        let grid = BoxGrid::new([2, 2, 1], [4.0, 1.0, 1.0]);
        let (mut off, mut cnt) = (vec![0, 6, 6, 6, 6], vec![0; counts_len(4)]);
        bin_box(&mut p, &mut s, &mut off, &mut cnt, &mut lay, &grid);
        assert_eq!(off, vec![0, 2, 4, 5, 6]);
        assert_eq!(p.vx, vec![3.0, 5.0, 0.0, 4.0, 1.0, 2.0]);
        assert_eq!(p.y, vec![0.1, 0.1, 0.1, 0.1, 0.9, 0.9]);
    }
}
