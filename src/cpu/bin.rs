//! Stage `bin`: sort the particles of one trajectory by layer (SPEC §2.2).
//!
//! Layer index l = floor(x/Δx) ∈ [0, M). A counting sort (count, exclusive
//! scan, stable scatter) keeps the particles of a layer contiguous, in their
//! previous relative order, so layer l holds particles offsets[l]..offsets[l+1].
//! Stability makes the result independent of how the sort is parallelised,
//! which a GPU counting sort must reproduce.

use super::{Particles, Real};

/// Layer of position x (clamped: x < L_x holds after the stream wrap, but
/// x/Δx may round up to M).
#[inline(always)]
pub fn layer_of<R: Real>(x: R, inv_dx: R, m: u32) -> u32 {
    ((x * inv_dx).f64() as u32).min(m - 1)
}

/// Re-bins `p` into `scratch` and swaps them. `offsets` (length M+1) holds the
/// previous binning on entry and the new one on exit; `counts` (length M) and
/// `layer` (length N) are scratch. Returns the number of particles that moved
/// by more than one layer since the previous binning (periodic distance).
///
/// Index loops on purpose: the same shape as `shaders/bin.wgsl`.
#[allow(clippy::needless_range_loop)]
pub fn bin<R: Real>(
    p: &mut Particles<R>,
    scratch: &mut Particles<R>,
    offsets: &mut [u32],
    counts: &mut [u32],
    layer: &mut [u32],
    inv_dx: R,
) -> u64 {
    let m = counts.len() as u32;
    let n = p.x.len();
    counts.iter_mut().for_each(|c| *c = 0);
    let mut jumps = 0u64;
    // Count, and compare with the old layer (known from the old offsets).
    for old in 0..m as usize {
        for i in offsets[old] as usize..offsets[old + 1] as usize {
            let l = layer_of(p.x[i], inv_dx, m);
            layer[i] = l;
            counts[l as usize] += 1;
            let d = (l as i64 - old as i64).unsigned_abs();
            if d > 1 && m as u64 - d > 1 {
                jumps += 1;
            }
        }
    }
    // Exclusive scan.
    let mut acc = 0u32;
    for (l, c) in counts.iter_mut().enumerate() {
        offsets[l] = acc;
        acc += *c;
        *c = offsets[l]; // reuse as the write cursor
    }
    offsets[m as usize] = acc;
    debug_assert_eq!(acc as usize, n);
    // Stable scatter.
    for i in 0..n {
        let l = layer[i] as usize;
        let j = counts[l] as usize;
        counts[l] += 1;
        scratch.x[j] = p.x[i];
        scratch.vx[j] = p.vx[i];
        scratch.vy[j] = p.vy[i];
        scratch.vz[j] = p.vz[i];
    }
    std::mem::swap(p, scratch);
    jumps
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counting_sort_is_stable_and_counts_jumps() {
        // 4 layers of width 1; all particles start binned in layer 0.
        let x = vec![3.5, 0.2, 2.1, 0.9, 3.9, 1.5];
        let mut p: Particles =
            Particles { vx: (0..6).map(|i| i as f64).collect(), vy: vec![0.0; 6], vz: vec![0.0; 6], x };
        let mut s = Particles::zeros(6);
        let mut off = vec![0, 6, 6, 6, 6];
        let mut cnt = vec![0; 4];
        let mut lay = vec![0; 6];
        let jumps = bin(&mut p, &mut s, &mut off, &mut cnt, &mut lay, 1.0);
        assert_eq!(off, vec![0, 2, 3, 4, 6]);
        // Stable: original indices in order within each layer.
        assert_eq!(p.vx, vec![1.0, 3.0, 5.0, 2.0, 0.0, 4.0]);
        // From layer 0: to 2 is a jump; to 3 is a periodic neighbour.
        assert_eq!(jumps, 1);
    }
}
