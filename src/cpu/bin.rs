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

/// Length of the `counts` scratch of [`bin`] for M layers: the cursors of
/// the particle array's two halves and SUB sub-histograms for each half.
pub const fn counts_len(m: usize) -> usize {
    (2 * SUB + 2) * m
}

/// ⌊v⌋ clamped to [0, top] (`top` a whole number below 2³¹), as
/// [`Slabs::cell_of`] computes it (`(v as u32).min(top)`, NaN to 0), in
/// three instructions: the clamp in floating point, then a truncation that
/// needs no range or NaN handling.
#[inline(always)]
fn floor_within(v: f64, top: f64) -> i32 {
    let c = v.max(0.0).min(top);
    // SAFETY: c is finite (f64::max returns 0 for a NaN v) and in [0, top],
    // which i32 represents.
    unsafe { c.to_int_unchecked::<i32>() }
}

/// `cell` cut into runs of the `lens` given and `hist` into as many runs of
/// `m`: each part of [`bin_box`] with its own histogram.
fn split_parts<'a>(
    mut cell: &'a mut [u32],
    mut hist: &'a mut [u32],
    lens: &[usize],
    m: usize,
) -> Vec<(&'a mut [u32], &'a mut [u32])> {
    let mut parts = Vec::with_capacity(lens.len());
    for &len in lens {
        let (mine, rest) = std::mem::take(&mut cell).split_at_mut(len);
        let (h, hr) = std::mem::take(&mut hist).split_at_mut(m);
        parts.push((mine, h));
        (cell, hist) = (rest, hr);
    }
    parts
}

/// The parts of a box's count ([`bin_box`]), each with its histogram (at
/// most 2 SUB + 2: the box uses the slabs' `counts`).
pub const BOX_PARTS: usize = 2;

/// The exclusive scan of the summed sub-histograms `sub` (SUB of M counts
/// for each half of the particles): the offsets of the M cells (and the
/// total N at `offsets[M]`), and each cell's write cursors for the first
/// half's particles (at its offset) and the second's (after the first's).
#[inline(always)]
fn scan(offsets: &mut [u32], cursors: &mut [u32], sub: &[u32], n: usize) {
    let m = cursors.len() / 2;
    let mut acc = 0u32;
    for l in 0..m {
        offsets[l] = acc;
        cursors[l] = acc;
        acc += (0..SUB).map(|q| sub[q * m + l]).sum::<u32>();
        cursors[m + l] = acc;
        acc += (SUB..2 * SUB).map(|q| sub[q * m + l]).sum::<u32>();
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
    let (counts, sub) = counts[..counts_len(m)].split_at_mut(2 * m);
    sub.iter_mut().for_each(|c| *c = 0);
    let half = n / 2;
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
            let h = ((a + i) >= half) as usize;
            sub[(h * SUB + (a + i) % SUB) * m + l as usize] += 1;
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
    // Stable scatter: each particle's destination from its layer's cursor
    // (stored over its layer index), then every array permuted on its own.
    // (One loop moving all four arrays kept ten pointers live and reloaded
    // one from the stack every particle: a quarter of the stage, by perf.)
    // The two halves of the particles have their own cursors, the second's
    // after the first's in each layer (the same stable order), and are walked
    // together: consecutive particles share a layer, so one cursor chained
    // every increment through store forwarding.
    let (c0, c1) = counts.split_at_mut(m);
    let (lo, hi) = layer[..n].split_at_mut(half);
    let next = |c: &mut [u32], l: &mut u32| {
        let cur = &mut c[*l as usize];
        *l = *cur;
        *cur += 1;
    };
    for (l0, l1) in lo.iter_mut().zip(hi.iter_mut()) {
        next(c0, l0);
        next(c1, l1);
    }
    if let Some(last) = hi.get_mut(half..).and_then(|r| r.first_mut()) {
        next(c1, last);
    }
    let dest = &layer[..n];
    debug_assert!(dest.iter().all(|&j| (j as usize) < n));
    let permute = |from: &[R], to: &mut [R]| {
        let to = &mut to[..n];
        for (&j, &v) in dest.iter().zip(&from[..n]) {
            // SAFETY: the destinations are the cursors' values, each below
            // its layer's end offset, so below n (checked in debug builds);
            // the bounds check cost the column's bin 6 % (measured).
            unsafe { *to.get_unchecked_mut(j as usize) = v };
        }
    };
    permute(&p.x, &mut scratch.x);
    permute(&p.vx, &mut scratch.vx);
    permute(&p.vy, &mut scratch.vy);
    permute(&p.vz, &mut scratch.vz);
    if p.is_rough() {
        // The spins follow their particles.
        permute(&p.sx, &mut scratch.sx);
        permute(&p.sy, &mut scratch.sy);
        permute(&p.sz, &mut scratch.sz);
    }
    std::mem::swap(p, scratch);
    jumps
}

/// The same for a box: particle i's cell from (x, y, z)
/// ([`BoxGrid::cell_of`]), the same exclusive scan and stable order. Returns
/// the moves by more than one cell along any axis (periodic distance, as for
/// slabs; an axis of 3 or fewer cells has none).
///
/// A box has many cells (10⁴ in the SPARTA deck), so the scatter is split
/// for the caches: the count (in [`BOX_PARTS`] runs of whole cells, each
/// with its histogram) stores each particle's cell in `cell`, the cursors
/// then turn it into the particle's destination, and each array is
/// permuted on its own (one write stream per cell, where moving three
/// arrays at once keeps three per cell in flight: 1.8 against 1.0 ms per
/// array of 10⁶ in a microbenchmark, docs/performance.md). With `parallel`
/// the parts and the arrays are spread over the current rayon pool; the
/// result does not depend on it.
/// (The closures take their captures by value: by reference, the count
/// reloaded them after every histogram store and took 2.7 times as long.)
#[inline(never)]
pub fn bin_box<R: Real>(
    p: &mut Particles<R>,
    scratch: &mut Particles<R>,
    offsets: &mut [u32],
    counts: &mut [u32],
    cell: &mut [u32],
    grid: &BoxGrid,
    parallel: bool,
) -> u64 {
    let m = offsets.len() - 1;
    let n = p.x.len();
    let hist = &mut counts[..BOX_PARTS * m];
    hist.iter_mut().for_each(|c| *c = 0);
    let inv = grid.inv_width::<R>();
    let old = &*offsets;
    let (x, y, z) = (&p.x[..n], &p.y[..n], &p.z[..n]);
    // The parts: runs of whole cells with about n/BOX_PARTS particles each.
    let mut bounds = [0usize; BOX_PARTS + 1];
    for (q, b) in bounds.iter_mut().enumerate().skip(1) {
        *b = if q == BOX_PARTS { m } else { old.partition_point(|&o| (o as usize) < q * n / BOX_PARTS).min(m) };
    }
    let lens: [usize; BOX_PARTS] = std::array::from_fn(|q| (old[bounds[q + 1]] - old[bounds[q]]) as usize);
    let mut parts: Vec<_> = split_parts(&mut cell[..n], hist, &lens, m)
        .into_iter()
        .enumerate()
        .map(|(q, (c, h))| (bounds[q]..bounds[q + 1], c, h))
        .collect();
    let [nx, ny, _] = grid.cells.map(|c| c as i32);
    let top = grid.cells.map(|c| (c - 1) as f64);
    // |d| ≥ 2 and |d| ≤ n − 2 for the change d of a coordinate on an axis of n cells.
    let (span, width) = (grid.cells.map(|c| c as i32 - 2), grid.cells.map(|c| (2 * c as i32 - 4) as u32));
    let far = move |d: i32, a: usize| ((d + 1) as u32 > 2) & ((d + span[a]) as u32 <= width[a]);
    // Count: the part's cells, its histogram and its multi-cell moves.
    let count = move |(cells, buf, hist): &mut (std::ops::Range<usize>, &mut [u32], &mut [u32])| -> u64 {
        let base = old[cells.start] as usize;
        let mut jumps = 0u64;
        for was in cells.clone() {
            let [fx, fy, fz] = grid.coordinates(was as u32).map(|c| c as i32);
            let (a, b) = (old[was] as usize, old[was + 1] as usize);
            let out = &mut buf[a - base..b - base];
            for (((o, x), y), z) in out.iter_mut().zip(&x[a..b]).zip(&y[a..b]).zip(&z[a..b]) {
                let c = [*x, *y, *z];
                let [i, j, k] = [0, 1, 2].map(|a| floor_within((c[a] * inv[a]).f64(), top[a]));
                let l = (i + nx * (j + ny * k)) as u32;
                *o = l;
                hist[l as usize] += 1;
                jumps += (far(i - fx, 0) | far(j - fy, 1) | far(k - fz, 2)) as u64;
            }
        }
        jumps
    };
    let jumps: u64 = if parallel {
        use rayon::prelude::*;
        parts.par_iter_mut().map(count).sum()
    } else {
        parts.iter_mut().map(count).sum()
    };
    // Offsets, and each part's cursor in each cell (over its histogram).
    let mut acc = 0u32;
    for l in 0..m {
        offsets[l] = acc;
        for q in 0..BOX_PARTS {
            let c = hist[q * m + l];
            hist[q * m + l] = acc;
            acc += c;
        }
    }
    offsets[m] = acc;
    debug_assert_eq!(acc as usize, n);
    // Each particle's destination (stable: parts in order, each in order).
    let dest = |(cells, cur): (&mut [u32], &mut [u32])| {
        for c in cells.iter_mut() {
            let l = *c as usize;
            *c = cur[l];
            cur[l] += 1;
        }
    };
    let parts = split_parts(&mut cell[..n], hist, &lens, m);
    if parallel {
        use rayon::prelude::*;
        parts.into_par_iter().for_each(dest);
    } else {
        parts.into_iter().for_each(dest);
    }
    // Every array permuted on its own.
    let dest = &cell[..n];
    let permute = |(from, to): (&Vec<R>, &mut Vec<R>)| {
        let to = &mut to[..n];
        for (&j, &v) in dest.iter().zip(&from[..n]) {
            to[j as usize] = v;
        }
    };
    let Particles { x, y, z, vx, vy, vz, sx, sy, sz } = &*p;
    let t = &mut *scratch;
    let mut arrays =
        vec![(x, &mut t.x), (y, &mut t.y), (z, &mut t.z), (vx, &mut t.vx), (vy, &mut t.vy), (vz, &mut t.vz)];
    if !sx.is_empty() {
        arrays.extend([(sx, &mut t.sx), (sy, &mut t.sy), (sz, &mut t.sz)]);
    }
    if parallel {
        use rayon::prelude::*;
        arrays.into_par_iter().for_each(permute);
    } else {
        arrays.into_iter().for_each(permute);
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
        let jumps = bin_box(&mut p, &mut s, &mut off, &mut cnt, &mut lay, &grid, false);
        assert_eq!(off, vec![0, 2, 3, 4, 6]);
        assert_eq!(p.vx, vec![1.0, 3.0, 5.0, 2.0, 0.0, 4.0]);
        assert_eq!(jumps, 1);
        assert_eq!(Domain::Box(grid).cells(), 4);
        // 2 × 2 × 1: y splits each half in x; cell i + 2j.
        let mut p = mk(vec![0.1, 0.9, 0.9, 0.1, 0.1, 0.1]);
        let grid = BoxGrid::new([2, 2, 1], [4.0, 1.0, 1.0]);
        let (mut off, mut cnt) = (vec![0, 6, 6, 6, 6], vec![0; counts_len(4)]);
        bin_box(&mut p, &mut s, &mut off, &mut cnt, &mut lay, &grid, false);
        assert_eq!(off, vec![0, 2, 4, 5, 6]);
        assert_eq!(p.vx, vec![3.0, 5.0, 0.0, 4.0, 1.0, 2.0]);
        assert_eq!(p.y, vec![0.1, 0.1, 0.1, 0.1, 0.9, 0.9]);
    }
}
