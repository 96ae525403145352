//! Stage `bin`: sort the particles of one trajectory by cell (docs/method.md §2).
//!
//! The domain says which cell a position is in ([`Slabs::cell_of`]: for
//! slabs, the layer l = floor(x/Δx) ∈ [0, M)). A counting sort (count, exclusive
//! scan, stable scatter) keeps the particles of a layer contiguous, in their
//! previous relative order, so layer l holds particles offsets[l]..offsets[l+1].
//! Stability makes the result independent of how the sort is parallelised,
//! which a GPU counting sort must reproduce.

use super::stream::move_all;
use super::{Particles, Real};
use crate::domain::{BoxGrid, Slabs};
use std::hint::select_unpredictable;

/// Length of the `counts` scratch of [`bin`] and [`bin_box`] for M cells
/// (the box's histograms; the slabs use M of them).
pub const fn counts_len(m: usize) -> usize {
    BOX_PARTS * m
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

/// The parts of a box's count ([`bin_box`]), each with its histogram in
/// `counts` ([`counts_len`]).
pub const BOX_PARTS: usize = 2;

/// A move from old layer `old` to layer l (of M) as its class
/// w = (l − old + 1) mod M: 0, 1, 2 for the layer below, the same and the
/// one above (periodic), more for a move by more than one layer (for M ≥ 3).
#[inline(always)]
fn class(l: u32, old: u32, mu: u32) -> u32 {
    // l + M + 1 − old ∈ [2, 2M]: two conditional subtractions of M.
    let w = l + mu + 1 - old;
    let w = w.min(w.wrapping_sub(mu));
    w.min(w.wrapping_sub(mu))
}

/// Each particle's layer into `layer`, and for each old layer o the number
/// of its particles in each near class (below, same, above: [`class`]),
/// added to the counts of layers o − 1, o, o + 1; returns how many moved
/// farther, which it leaves to the caller to count. The counts of one old
/// layer are kept in registers, so the loop has no scattered increments
/// and is vectorised (floor_within gives [`Slabs::cell_of`]'s layer).
#[inline(always)]
fn layers_and_near_counts<R: Real>(x: &[R], layer: &mut [u32], offsets: &[u32], count: &mut [u32], inv_dx: R) -> u64 {
    let mu = count.len() as u32;
    let top = (mu - 1) as f64;
    let mut far = 0u64;
    for o in 0..mu {
        let (a, b) = (offsets[o as usize] as usize, offsets[o as usize + 1] as usize);
        let mut near = [0u32; 3];
        for (x, li) in x[a..b].iter().zip(&mut layer[a..b]) {
            let l = floor_within((*x * inv_dx).f64(), top) as u32;
            *li = l;
            let w = class(l, o, mu);
            for (k, c) in near.iter_mut().enumerate() {
                *c += (w == k as u32) as u32;
            }
        }
        let [below, same, above] = near;
        count[((o + mu - 1) % mu) as usize] += below;
        count[o as usize] += same;
        count[((o + 1) % mu) as usize] += above;
        far += (b - a) as u64 - (below + same + above) as u64;
    }
    far
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn layers_and_near_counts_avx2<R: Real>(
    x: &[R],
    layer: &mut [u32],
    offsets: &[u32],
    count: &mut [u32],
    inv_dx: R,
) -> u64 {
    layers_and_near_counts(x, layer, offsets, count, inv_dx)
}

/// Each particle's destination, over its layer in `layer`: the cursor
/// (`count`, at each layer's new offset on entry, at its end on exit) of
/// its layer, walked in the old order (`offsets`, the old binning). Within
/// old layer o (0 < o < M − 1) the cursors of o − 1, o and o + 1 are kept
/// in registers, the other moves (and the end layers' particles) take the
/// cursors in memory: one counter in memory for all chained every
/// increment through store forwarding (docs/performance.md). With AVX2,
/// 8 particles at a time ([`near_destinations_avx2`]); the same values.
fn destinations(layer: &mut [u32], offsets: &[u32], count: &mut [u32]) {
    let mu = count.len() as u32;
    #[cfg(target_arch = "x86_64")]
    let avx2 = std::arch::is_x86_feature_detected!("avx2");
    for o in 0..mu {
        let seg = &mut layer[offsets[o as usize] as usize..offsets[o as usize + 1] as usize];
        if o == 0 || o + 1 >= mu {
            for li in seg.iter_mut() {
                let cur = &mut count[*li as usize];
                *li = *cur;
                *cur += 1;
            }
            continue;
        }
        let o = o as usize;
        let mut near = [count[o - 1], count[o], count[o + 1]];
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: the CPU has AVX2.
            unsafe { near_destinations_avx2(seg, o as u32, &mut near, count) };
            [count[o - 1], count[o], count[o + 1]] = near;
            continue;
        }
        near_destinations(seg, o as u32, &mut near, count);
        [count[o - 1], count[o], count[o + 1]] = near;
    }
}

/// The destinations of particles of old layer o (0 < o < M − 1; their
/// layers in `seg`): from `near`, the cursors of layers o − 1, o, o + 1,
/// or for a farther move from `count`. (Three scalars and selects: indexed
/// as an array, they lived on the stack, and every load waited on the last
/// store.)
#[inline(always)]
fn near_destinations(seg: &mut [u32], o: u32, near: &mut [u32; 3], count: &mut [u32]) {
    let [mut below, mut same, mut above] = *near;
    for li in seg.iter_mut() {
        let d = li.wrapping_sub(o - 1);
        if d > 2 {
            let cur = &mut count[*li as usize];
            *li = *cur;
            *cur += 1;
        } else {
            let other = select_unpredictable(d == 0, below, above);
            *li = select_unpredictable(d == 1, same, other);
            below += (d == 0) as u32;
            same += (d == 1) as u32;
            above += (d == 2) as u32;
        }
    }
    *near = [below, same, above];
}

/// [`near_destinations`] 8 particles at a time in AVX2 registers: lane i
/// of a group with class d_i = l_i − o + 1 ∈ {0, 1, 2} gets cursor d_i plus
/// the number of lanes before it of the same class, read from an exclusive
/// prefix sum of 1 << 10 d_i (three 10-bit counts in one word; a group adds
/// at most 8 to each). A group with a farther move goes through the scalar
/// loop, as does the segment's tail.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn near_destinations_avx2(seg: &mut [u32], o: u32, near: &mut [u32; 3], count: &mut [u32]) {
    use std::arch::x86_64::*;
    let mut groups = seg.chunks_exact_mut(8);
    let first = _mm256_set1_epi32((o - 1) as i32);
    let two = _mm256_set1_epi32(2);
    let field = _mm256_set1_epi32(1023);
    let widths = _mm256_setr_epi32(0, 10, 20, 0, 0, 0, 0, 0);
    let high_half = _mm256_setr_epi32(0, 0, 0, 0, -1, -1, -1, -1);
    let first3 = _mm256_setr_epi32(-1, -1, -1, 0, 0, 0, 0, 0);
    let mut cursors = _mm256_setr_epi32(near[0] as i32, near[1] as i32, near[2] as i32, 0, 0, 0, 0, 0);
    let out = |c: __m256i| {
        let mut w = [0u32; 8];
        // SAFETY: w holds 8 words; storeu takes an unaligned pointer.
        unsafe { _mm256_storeu_si256(w.as_mut_ptr().cast(), c) };
        [w[0], w[1], w[2]]
    };
    for g in &mut groups {
        // SAFETY: g holds 8 words; loadu/storeu take unaligned pointers.
        let l = unsafe { _mm256_loadu_si256(g.as_ptr().cast()) };
        let d = _mm256_sub_epi32(l, first);
        let is_near = _mm256_cmpeq_epi32(_mm256_min_epu32(d, two), d);
        if _mm256_movemask_ps(_mm256_castsi256_ps(is_near)) != 0xff {
            let mut n = out(cursors);
            near_destinations(g, o, &mut n, count);
            cursors = _mm256_setr_epi32(n[0] as i32, n[1] as i32, n[2] as i32, 0, 0, 0, 0, 0);
            continue;
        }
        let shift = _mm256_permutevar8x32_epi32(widths, d);
        let one = _mm256_sllv_epi32(_mm256_set1_epi32(1), shift);
        // Inclusive prefix sum: within each half, then the low half's total on the high half.
        let mut x = _mm256_add_epi32(one, _mm256_slli_si256::<4>(one));
        x = _mm256_add_epi32(x, _mm256_slli_si256::<8>(x));
        x = _mm256_add_epi32(x, _mm256_and_si256(_mm256_permutevar8x32_epi32(x, _mm256_set1_epi32(3)), high_half));
        let before = _mm256_and_si256(_mm256_srlv_epi32(_mm256_sub_epi32(x, one), shift), field);
        let dest = _mm256_add_epi32(_mm256_permutevar8x32_epi32(cursors, d), before);
        // SAFETY: as the load.
        unsafe { _mm256_storeu_si256(g.as_mut_ptr().cast(), dest) };
        let total = _mm256_permutevar8x32_epi32(x, _mm256_set1_epi32(7));
        let per_class = _mm256_and_si256(_mm256_and_si256(_mm256_srlv_epi32(total, widths), field), first3);
        cursors = _mm256_add_epi32(cursors, per_class);
    }
    let mut n = out(cursors);
    near_destinations(groups.into_remainder(), o, &mut n, count);
    *near = n;
}

/// Re-bins `p` into `scratch` and swaps them. `offsets` (length M+1) holds the
/// previous binning on entry and the new one on exit; `counts` (length
/// [`counts_len`]`(M)`) and `layer` (length N) are scratch. Returns the
/// number of particles that moved by more than one layer since the previous
/// binning (periodic distance; none for M ≤ 3).
///
/// The same three phases as `shaders/bin.wgsl` (count, exclusive scan,
/// stable scatter in the previous order). The input is sorted by old layer
/// and a particle of old layer o mostly lands in o − 1, o or o + 1, so the
/// count ([`layers_and_near_counts`]; with fewer than 3 layers those
/// three are not distinct, and each particle still counts once) and
/// the destinations ([`destinations`]) keep those three layers' counters
/// in registers while they walk layer o; only the longer moves go through
/// the counters in memory.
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
    let mu = m as u32;
    let count = &mut counts[..m];
    count.fill(0);
    #[cfg(target_arch = "x86_64")]
    let far = if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        unsafe { layers_and_near_counts_avx2(&p.x, layer, offsets, count, inv_dx) }
    } else {
        layers_and_near_counts(&p.x, layer, offsets, count, inv_dx)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let far = layers_and_near_counts(&p.x, layer, offsets, count, inv_dx);
    // The moves the near counts do not hold: the farther ones (none with
    // M ≤ 3, whose three near layers cover every layer, the same one more
    // than once with M < 3, each particle in one class).
    if far > 0 {
        for o in 0..mu {
            let (a, b) = (offsets[o as usize] as usize, offsets[o as usize + 1] as usize);
            for &l in &layer[a..b] {
                count[l as usize] += (class(l, o, mu) > 2) as u32;
            }
        }
    }
    // Exclusive scan: each layer's write cursor, over its count.
    let mut acc = 0u32;
    for c in count.iter_mut() {
        (*c, acc) = (acc, acc + *c);
    }
    debug_assert_eq!(acc as usize, n);
    // Stable scatter: each particle's destination from its layer's cursor
    // (stored over its layer index), walking the old layers in order.
    destinations(layer, offsets, count);
    // The cursors end at their layers' ends: the new offsets.
    offsets[0] = 0;
    offsets[1..].copy_from_slice(count);
    // Every array permuted on its own. (One loop moving all four arrays
    // kept ten pointers live and reloaded one from the stack every
    // particle: a quarter of the stage, by perf.)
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
    if !p.vz.is_empty() {
        // Spheres (disks store no v_z).
        permute(&p.vz, &mut scratch.vz);
    }
    if p.is_rough() {
        // The spins follow their particles.
        permute(&p.sx, &mut scratch.sx);
        permute(&p.sy, &mut scratch.sy);
        permute(&p.sz, &mut scratch.sz);
    }
    // So do a mixture's species.
    permute_kinds(dest, &p.species, &mut scratch.species);
    std::mem::swap(p, scratch);
    far
}

/// K arrays permuted in one pass: value i of each to position dest[i].
#[inline(always)]
fn permute_together<R: Real, const K: usize>(dest: &[u32], mut arrays: [(&[R], &mut [R]); K]) {
    let n = dest.len();
    assert!(arrays.iter().all(|(from, to)| from.len() == n && to.len() == n));
    debug_assert!(dest.iter().all(|&j| (j as usize) < n));
    for (i, &j) in dest.iter().enumerate() {
        for (from, to) in arrays.iter_mut() {
            // SAFETY: i < n = every array's length (asserted); j < n: the
            // destinations are the cursors' values, each below its cell's
            // end offset (checked in debug builds).
            unsafe { *to.get_unchecked_mut(j as usize) = *from.get_unchecked(i) };
        }
    }
}

/// A mixture's species indices permuted as the particles (nothing for one component).
fn permute_kinds(dest: &[u32], from: &[u8], to: &mut [u8]) {
    if from.is_empty() {
        return;
    }
    for (&j, &k) in dest.iter().zip(from) {
        to[j as usize] = k;
    }
}

/// `s` cut into runs of the `lens` given (all empty for an empty `s`: a planar box's z).
fn split_by<'a, T>(mut s: &'a mut [T], lens: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(lens.len());
    for &len in lens {
        let len = if s.is_empty() { 0 } else { len };
        let (mine, rest) = std::mem::take(&mut s).split_at_mut(len);
        out.push(mine);
        s = rest;
    }
    out
}

/// What a box's count needs to find a cell: the inverse widths, the top
/// cell on each axis, the grid's strides and the multi-cell-move test's
/// bounds (see [`bin_box`]).
#[derive(Clone, Copy)]
struct Axes<R> {
    inv: [R; 3],
    top: [f64; 3],
    nx: i32,
    ny: i32,
    span: [i32; 3],
    width: [u32; 3],
}

impl<R: Real> Axes<R> {
    /// |d| ≥ 2 and |d| ≤ n − 2 for the change d of a coordinate on axis a.
    #[inline(always)]
    fn far(&self, d: i32, a: usize) -> bool {
        ((d + 1) as u32 > 2) & ((d + self.span[a]) as u32 <= self.width[a])
    }

    /// The cells of one old cell's particles (at coordinates `from`) into
    /// `out`, and how many moved by more than one cell; z empty for a
    /// planar box. No histogram here, so the loop is vectorised; the caller
    /// counts `out` in a second loop over these few words.
    #[inline(always)]
    fn cells(&self, x: &[R], y: &[R], z: &[R], out: &mut [u32], from: [i32; 3]) -> u64 {
        let (inv, top, nx, ny) = (self.inv, self.top, self.nx, self.ny);
        let mut jumps = 0u64;
        if z.is_empty() {
            for ((o, x), y) in out.iter_mut().zip(x).zip(y) {
                let (i, j) = (floor_within((*x * inv[0]).f64(), top[0]), floor_within((*y * inv[1]).f64(), top[1]));
                *o = (i + nx * j) as u32;
                jumps += (self.far(i - from[0], 0) | self.far(j - from[1], 1)) as u64;
            }
            return jumps;
        }
        for (((o, x), y), z) in out.iter_mut().zip(x).zip(y).zip(z) {
            let c = [*x, *y, *z];
            let [i, j, k] = [0, 1, 2].map(|a| floor_within((c[a] * inv[a]).f64(), top[a]));
            *o = (i + nx * (j + ny * k)) as u32;
            jumps += (self.far(i - from[0], 0) | self.far(j - from[1], 1) | self.far(k - from[2], 2)) as u64;
        }
        jumps
    }

    /// [`Self::cells`] compiled for AVX2: the same values.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn cells_avx2(&self, x: &[R], y: &[R], z: &[R], out: &mut [u32], from: [i32; 3]) -> u64 {
        self.cells(x, y, z, out, from)
    }
}

/// The same for a box: particle i's cell from (x, y, z), or (x, y) in a
/// planar box ([`BoxGrid::cell_of`]), the same exclusive scan and stable order. Returns
/// the moves by more than one cell along any axis (periodic distance, as for
/// slabs; an axis of 3 or fewer cells has none; with Lees–Edwards
/// boundaries y and z only).
///
/// A box has many cells (10⁴ in the SPARTA deck), so the scatter is split
/// for the caches: the count (in [`BOX_PARTS`] runs of whole cells, each
/// with its histogram) stores each particle's cell in `cell`, the cursors
/// then turn it into the particle's destination, and the arrays are
/// permuted a kind at a time (the positions in one pass, the velocities in
/// another: docs/performance.md, "The CPU engine's traffic"). With
/// `parallel` the parts and the kinds are spread over the current rayon
/// pool; the result does not depend on it.
/// (The closures take their captures by value: by reference, the count
/// reloaded them after every histogram store and took 2.7 times as long.)
///
/// With `drift`, the count first moves each cell's positions by
/// x ← x + w·drift (wrapped) as the stream stage would ([`super::fuses_stream`]:
/// the stream fused into bin, each particle's positions read once).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
pub fn bin_box<R: Real>(
    p: &mut Particles<R>,
    scratch: &mut Particles<R>,
    offsets: &mut [u32],
    counts: &mut [u32],
    cell: &mut [u32],
    grid: &BoxGrid,
    drift: Option<R>,
    parallel: bool,
) -> u64 {
    let m = offsets.len() - 1;
    let n = p.x.len();
    let hist = &mut counts[..BOX_PARTS * m];
    hist.iter_mut().for_each(|c| *c = 0);
    let inv = grid.inv_width::<R>();
    let old = &*offsets;
    let length = grid.length.map(R::of);
    // A planar box stores no z (its one layer of cells: k = 0).
    let nz = if grid.is_planar() { 0 } else { n };
    let Particles { x, y, z, vx, vy, vz, .. } = &mut *p;
    let (vx, vy, vz) = (&vx[..n], &vy[..n], &vz[..nz]);
    // The parts: runs of whole cells with about n/BOX_PARTS particles each.
    let mut bounds = [0usize; BOX_PARTS + 1];
    for (q, b) in bounds.iter_mut().enumerate().skip(1) {
        *b = if q == BOX_PARTS { m } else { old.partition_point(|&o| (o as usize) < q * n / BOX_PARTS).min(m) };
    }
    let lens: [usize; BOX_PARTS] = std::array::from_fn(|q| (old[bounds[q + 1]] - old[bounds[q]]) as usize);
    let (mut xs, mut ys, mut zs) =
        (split_by(&mut x[..n], &lens), split_by(&mut y[..n], &lens), split_by(&mut z[..nz], &lens));
    let mut parts: Vec<_> = split_parts(&mut cell[..n], hist, &lens, m)
        .into_iter()
        .enumerate()
        .map(|(q, (c, h))| {
            let pos = [std::mem::take(&mut xs[q]), std::mem::take(&mut ys[q]), std::mem::take(&mut zs[q])];
            (bounds[q]..bounds[q + 1], c, h, pos)
        })
        .collect();
    let [nx, ny, _] = grid.cells.map(|c| c as i32);
    let top = grid.cells.map(|c| (c - 1) as f64);
    // |d| ≥ 2 and |d| ≤ n − 2 for the change d of a coordinate on an axis of n cells.
    let (mut span, mut width) = (grid.cells.map(|c| c as i32 - 2), grid.cells.map(|c| (2 * c as i32 - 4) as u32));
    if grid.lees_edwards().is_some() {
        // Sheared: x moves with the flow and jumps by δ at a y crossing, so
        // only y and z count (d + span wraps above width = 0: never far).
        (span[0], width[0]) = (-(1 << 30), 0);
    }
    let axes = Axes { inv, top, nx, ny, span, width };
    #[cfg(target_arch = "x86_64")]
    let avx2 = std::arch::is_x86_feature_detected!("avx2");
    // Count: the part's cells, its histogram and its multi-cell moves.
    type Part<'a, R> = (std::ops::Range<usize>, &'a mut [u32], &'a mut [u32], [&'a mut [R]; 3]);
    let count = move |(cells, buf, hist, [px, py, pz]): &mut Part<'_, R>| -> u64 {
        let base = old[cells.start] as usize;
        let mut jumps = 0u64;
        for was in cells.clone() {
            let from = grid.coordinates(was as u32).map(|c| c as i32);
            let (a, b) = (old[was] as usize, old[was + 1] as usize);
            let out = &mut buf[a - base..b - base];
            let (xs, ys) = (&mut px[a - base..b - base], &mut py[a - base..b - base]);
            let zs = if pz.is_empty() { &mut pz[..0] } else { &mut pz[a - base..b - base] };
            if let Some(d) = drift {
                // The stream stage's moves, each axis as `stream` does them.
                move_all(xs, &vx[a..b], d, length[0]);
                move_all(ys, &vy[a..b], d, length[1]);
                if !zs.is_empty() {
                    move_all(zs, &vz[a..b], d, length[2]);
                }
            }
            let (xs, ys, zs) = (&*xs, &*ys, &*zs);
            #[cfg(target_arch = "x86_64")]
            {
                jumps += if avx2 {
                    // SAFETY: the CPU has AVX2.
                    unsafe { axes.cells_avx2(xs, ys, zs, out, from) }
                } else {
                    axes.cells(xs, ys, zs, out, from)
                };
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                jumps += axes.cells(xs, ys, zs, out, from);
            }
            for &l in out.iter() {
                hist[l as usize] += 1;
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
    drop(parts);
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
    // The arrays permuted a kind at a time: the positions, the velocities,
    // the spins, each kind's two or three arrays in one pass (box3d's bin
    // 30.5 → 23 ms against one array a pass, measured; all six in one pass
    // 25 ms). A mixture's species first (after the others, its call took
    // the box's permutations 3 % more instructions, measured).
    let dest = &cell[..n];
    permute_kinds(dest, &p.species, &mut scratch.species);
    let Particles { x, y, z, vx, vy, vz, sx, sy, sz, .. } = &*p;
    let t = &mut *scratch;
    let mut kinds = vec![
        vec![(x, &mut t.x), (y, &mut t.y), (z, &mut t.z)],
        vec![(vx, &mut t.vx), (vy, &mut t.vy), (vz, &mut t.vz)],
        vec![(sx, &mut t.sx), (sy, &mut t.sy), (sz, &mut t.sz)],
    ];
    // A planar box stores no z, disks no v_z, smooth spheres no spins.
    kinds.iter_mut().for_each(|k| k.retain(|(from, _)| !from.is_empty()));
    kinds.retain(|k| !k.is_empty());
    let permute = |kind: Vec<(&Vec<R>, &mut Vec<R>)>| {
        let arrays: Vec<_> = kind.into_iter().map(|(from, to)| (&from[..n], &mut to[..n])).collect();
        match arrays.len() {
            1 => permute_together::<R, 1>(dest, arrays.try_into().ok().unwrap()),
            2 => permute_together::<R, 2>(dest, arrays.try_into().ok().unwrap()),
            _ => permute_together::<R, 3>(dest, arrays.try_into().ok().unwrap()),
        }
    };
    if parallel {
        use rayon::prelude::*;
        kinds.into_par_iter().for_each(permute);
    } else {
        kinds.into_iter().for_each(permute);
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

    /// Against a plain stable sort by layer, for M = 1 … 9 (fewer than three
    /// layers take the memory counters only), with near and far moves from
    /// every layer and positions on and past the ends.
    #[test]
    fn matches_a_stable_sort_for_any_layer_count() {
        for m in 1..=9u32 {
            let slabs = Slabs { cells: m, width: 0.5, length: 0.5 * m as f64 };
            let n = 300usize;
            // Binned into layers by old position; each particle then moves.
            let old: Vec<u32> = (0..n).map(|i| (i * m as usize / n) as u32).collect();
            let mut offsets = vec![0u32; m as usize + 1];
            for &o in &old {
                offsets[o as usize + 1] += 1;
            }
            for l in 0..m as usize {
                offsets[l + 1] += offsets[l];
            }
            let x: Vec<f64> = (0..n)
                .map(|i| {
                    let step = [0.0, 0.5, -0.5, 0.0, 1.5, 0.0, -1.0, 0.0, 0.1][i % 9];
                    let x = (old[i] as f64 + 0.5) * 0.5 + step;
                    let x = x.rem_euclid(slabs.length);
                    if i == 7 { slabs.length } else { x }
                })
                .collect();
            let mut p: Particles =
                Particles { x: x.clone(), vx: (0..n).map(|i| i as f64).collect(), ..Particles::at_rest(n, 1, false) };
            let mut s = Particles::at_rest(n, 1, false);
            let (mut cnt, mut lay) = (vec![0; counts_len(m as usize)], vec![0; n]);
            let jumps = bin(&mut p, &mut s, &mut offsets, &mut cnt, &mut lay, &slabs);
            let layer_of = |x: f64| Slabs::cell_of(x, 1.0 / slabs.width, m);
            let mut want: Vec<usize> = (0..n).collect();
            want.sort_by_key(|&i| layer_of(x[i]));
            assert_eq!(p.vx, want.iter().map(|&i| i as f64).collect::<Vec<_>>(), "M = {m}");
            for (l, &o) in offsets.iter().enumerate() {
                let k = want.iter().filter(|&&i| (layer_of(x[i]) as usize) < l).count();
                assert_eq!(o as usize, k, "M = {m}, offset {l}");
            }
            let far = (0..n)
                .filter(|&i| {
                    let d = layer_of(x[i]).abs_diff(old[i]);
                    d.min(m - d) > 1
                })
                .count();
            assert_eq!(jumps as usize, if m > 3 { far } else { 0 }, "M = {m}");
            if m > 4 {
                assert!(far > 0, "M = {m}: the test moves some particles far");
            }
        }
    }

    /// The AVX2 destinations are the scalar ones: groups all near, with
    /// farther moves, and a tail, from an interior old layer.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_destinations_are_the_scalar_ones() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let (o, m) = (5u32, 12usize);
        // Mostly near (4, 5, 6); every 29th particle far; 203 = 25 groups and a tail.
        let seg: Vec<u32> =
            (0..203u32).map(|i| if i % 29 == 3 { (i * 7) % m as u32 } else { 4 + (i * i + i / 3) % 3 }).collect();
        let count: Vec<u32> = (0..m as u32).map(|l| 1000 * l).collect();
        let (mut a, mut b) = (seg.clone(), seg.clone());
        let (mut na, mut nb) = ([4000, 5000, 6000], [4000, 5000, 6000]);
        let (mut ca, mut cb) = (count.clone(), count.clone());
        near_destinations(&mut a, o, &mut na, &mut ca);
        // SAFETY: the CPU has AVX2.
        unsafe { near_destinations_avx2(&mut b, o, &mut nb, &mut cb) };
        assert_eq!((a, na, ca), (b, nb, cb));
        assert!(seg.iter().any(|&l| !(4..=6).contains(&l)), "the test has farther moves");
    }

    /// A box's cells found by the vectorised loop are the scalar ones (and
    /// `BoxGrid::cell_of`'s), positions outside the box and NaN clamped as
    /// there, with the multi-cell moves counted; 3D and planar.
    #[test]
    fn a_box_count_finds_cell_of_with_and_without_avx2() {
        let grid = BoxGrid::new([5, 4, 3], [1.0, 0.8, 0.6]);
        let n = 203;
        let c = |i: usize, a: usize| match i % 41 {
            7 => f64::NAN,
            11 => -0.3,
            13 => 9.0,
            _ => ((i * (7 + 3 * a) + a) % 97) as f64 / 97.0 * grid.length[a],
        };
        let [x, y, z]: [Vec<f64>; 3] = std::array::from_fn(|a| (0..n).map(|i| c(i, a)).collect());
        let [nx, ny, _] = grid.cells.map(|c| c as i32);
        let axes = Axes {
            inv: grid.inv_width::<f64>(),
            top: grid.cells.map(|c| (c - 1) as f64),
            nx,
            ny,
            span: grid.cells.map(|c| c as i32 - 2),
            width: grid.cells.map(|c| (2 * c as i32 - 4) as u32),
        };
        let from = [2, 1, 1];
        for zs in [&z[..], &z[..0]] {
            let mut out = vec![0; n];
            let jumps = axes.cells(&x, &y, zs, &mut out, from);
            for i in 0..n {
                let want = grid.cell_of([x[i], y[i], if zs.is_empty() { 0.0 } else { z[i] }], axes.inv);
                assert_eq!(out[i], want, "particle {i}");
            }
            assert!(jumps > 0 && jumps < n as u64, "{jumps}");
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                let mut wide = vec![0; n];
                // SAFETY: the CPU has AVX2.
                let wide_jumps = unsafe { axes.cells_avx2(&x, &y, zs, &mut wide, from) };
                assert_eq!((wide, wide_jumps), (out, jumps));
            }
        }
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
        let jumps = bin_box(&mut p, &mut s, &mut off, &mut cnt, &mut lay, &grid, None, false);
        assert_eq!(off, vec![0, 2, 3, 4, 6]);
        assert_eq!(p.vx, vec![1.0, 3.0, 5.0, 2.0, 0.0, 4.0]);
        assert_eq!(jumps, 1);
        assert_eq!(Domain::Box(grid).cells(), 4);
        // 2 × 2 × 1: y splits each half in x; cell i + 2j.
        let mut p = mk(vec![0.1, 0.9, 0.9, 0.1, 0.1, 0.1]);
        let grid = BoxGrid::new([2, 2, 1], [4.0, 1.0, 1.0]);
        let (mut off, mut cnt) = (vec![0, 6, 6, 6, 6], vec![0; counts_len(4)]);
        bin_box(&mut p, &mut s, &mut off, &mut cnt, &mut lay, &grid, None, false);
        assert_eq!(off, vec![0, 2, 4, 5, 6]);
        assert_eq!(p.vx, vec![3.0, 5.0, 0.0, 4.0, 1.0, 2.0]);
        assert_eq!(p.y, vec![0.1, 0.1, 0.1, 0.1, 0.9, 0.9]);
    }

    /// A planar box of disks (x, y and two velocities stored) bins as the
    /// box of spheres with the same cells one layer deep: the same offsets,
    /// order and multi-cell moves.
    #[test]
    fn a_planar_box_bins_as_a_box_one_cell_deep() {
        let n = 400;
        let u = |i: usize, k: u32| {
            crate::rng::u01(crate::rng::Sequence::new(7, crate::rng::Purpose::InitPosition, k, 0, i as u32).block(0)[0])
        };
        let planar = BoxGrid::planar([6, 5], [3.0, 2.5]);
        let deep = BoxGrid::new([6, 5, 1], [3.0, 2.5, 1.0]);
        let mut disks: Particles = Particles::at_rest_in(n, 2, crate::dimension::Dimension::Two, false);
        let mut spheres: Particles = Particles::at_rest(n, 3, false);
        for i in 0..n {
            (disks.x[i], disks.y[i], disks.vx[i], disks.vy[i]) = (3.0 * u(i, 0), 2.5 * u(i, 1), i as f64, -(i as f64));
            (spheres.x[i], spheres.y[i], spheres.z[i]) = (disks.x[i], disks.y[i], u(i, 2));
            (spheres.vx[i], spheres.vy[i]) = (disks.vx[i], disks.vy[i]);
        }
        // Stored as if all had started in cell 0: many multi-cell moves.
        let mut start = vec![n as u32; 31];
        start[0] = 0;
        let run = |p: &mut Particles, g: &BoxGrid| {
            let (mut s, mut off) = (p.same_shape(), start.clone());
            let (mut cnt, mut lay) = (vec![0; counts_len(30)], vec![0; n]);
            let jumps = bin_box(p, &mut s, &mut off, &mut cnt, &mut lay, g, None, false);
            (off, jumps)
        };
        let (a, b) = (run(&mut disks, &planar), run(&mut spheres, &deep));
        assert_eq!(a, b);
        assert!(a.1 > 0, "the test has multi-cell moves");
        assert_eq!((disks.vx, disks.vy, disks.x, disks.y), (spheres.vx, spheres.vy, spheres.x, spheres.y));
        assert!(disks.z.is_empty() && disks.vz.is_empty());
    }
}
