//! Standard normal numbers by the ziggurat method (Marsaglia & Tsang, J.
//! Stat. Softw. 5(8), 2000), on the counter-based words of [`super`].
//!
//! The density ∝ f(x) = e^{−x²/2} on x ≥ 0 is covered by 256 layers of
//! equal area v (Doornik's 2005 constants): layer 0 is the base strip
//! [0, v/f(r)) × [0, f(r)] with the tail beyond r = 3.6542…; layer i ≥ 1 is
//! [0, x_i) × [f(x_i), f(x_{i−1})] (x_0 = 0, x_255 = r). One 32-bit word u
//! picks the layer i (its low 8 bits), the sign (bit 8) and a 23-bit j, and
//! x = j · x_i / 2²³ is the result whenever j < k_i = 2²³ x_{i−1}/x_i, the
//! part of the layer under the curve for sure: 98.5 % of draws, one word, an
//! integer compare and a multiply (with 128 layers 97.2 %, and the slow path
//! cost a kick 9 % more, measured). Otherwise ([`Ziggurat::slow`]) x lies in the layer's wedge,
//! accepted if a uniform height under the layer falls under f(x), or in the
//! tail, sampled by Marsaglia's exponential method; a rejection starts a new
//! layer. The method is exact: the numbers are N(0, 1) up to the 23-bit
//! resolution of the words. (The GPU engine draws its kicks by Box–Muller,
//! [`super::normal_pair`]: on a GPU the transcendentals are cheap and the
//! ziggurat's rare slow path would stall whole warps.)

use super::{Sequence, u01, u01_open0};
use std::sync::LazyLock;

/// Layers of the ziggurat.
pub const LAYERS: usize = 256;
/// The start of the tail, r (the 256-layer value, Doornik 2005).
pub const R: f64 = 3.654_152_885_361_009;
/// The area of each layer, v.
const V: f64 = 4.928_673_233_99e-3;
/// Most tries of the slow path's two loops (the wedge's and the tail's):
/// the last candidate is returned after them. Never reached in practice: a try fails with
/// probability below 1 % (the wedge's, with the next word off the fast
/// path) or 8 % (the tail's), so 16 in a row happen less than once in
/// 10¹⁷ normals.
pub const TRIES: u32 = 16;
/// 2²³, the range of the 23-bit j.
const M: f64 = 8_388_608.0;
/// The bits below j: the layer (8) and the sign (1).
const SHIFT: u32 = 9;
/// The sign bit.
const SIGN: u32 = 1 << 8;

/// The ziggurat's tables.
#[derive(Clone, Debug)]
pub struct Ziggurat {
    /// k_i: j below it is inside the curve.
    pub k: [u32; LAYERS],
    /// w_i = x_i / 2²³ (w_0 = (v/f(r))/2²³).
    pub w: [f64; LAYERS],
    /// f_i = f(x_i) (f_0 = 1).
    pub f: [f64; LAYERS],
}

impl Ziggurat {
    fn new() -> Self {
        let (mut k, mut w, mut f) = ([0u32; LAYERS], [0.0; LAYERS], [0.0; LAYERS]);
        let q = V / (-0.5 * R * R).exp();
        k[0] = (R / q * M) as u32;
        k[1] = 0;
        w[0] = q / M;
        w[LAYERS - 1] = R / M;
        f[0] = 1.0;
        f[LAYERS - 1] = (-0.5 * R * R).exp();
        let (mut x, mut prev) = (R, R);
        for i in (1..LAYERS - 1).rev() {
            // x_i from x_{i+1}: the layer above has area v.
            x = (-2.0 * (V / x + (-0.5 * x * x).exp()).ln()).sqrt();
            k[i + 1] = (x / prev * M) as u32;
            prev = x;
            f[i] = (-0.5 * x * x).exp();
            w[i] = x / M;
        }
        Ziggurat { k, w, f }
    }

    /// A standard normal from the word `u`, drawing further words from
    /// `more` in the rare slow path (1.5 % of calls).
    #[inline(always)]
    pub fn normal(&self, u: u32, more: &mut impl FnMut() -> u32) -> f64 {
        let i = (u & (LAYERS as u32 - 1)) as usize;
        let j = u >> SHIFT;
        let x = if j < self.k[i] { j as f64 * self.w[i] } else { self.slow(i, j, more) };
        // The sign from bit 8, without a branch (it is a coin flip).
        f64::from_bits(x.to_bits() ^ (((u & SIGN) as u64) << (63 - 8)))
    }

    /// |x| when (i, j) is not inside the curve for sure: the wedge or the
    /// tail, retried with new words until one is accepted.
    #[cold]
    #[inline(never)]
    pub fn slow(&self, mut i: usize, mut j: u32, more: &mut impl FnMut() -> u32) -> f64 {
        for _ in 0..TRIES {
            let x = j as f64 * self.w[i];
            if i == 0 {
                // The tail x > r: x = r + a with a exponential of rate r,
                // kept with probability e^{−a²/2} (Marsaglia 1964).
                let mut a = 0.0;
                for _ in 0..TRIES {
                    a = -u01_open0(more()).ln() / R;
                    let b = -u01_open0(more()).ln();
                    if b + b >= a * a {
                        break;
                    }
                }
                return R + a;
            }
            if self.f[i] + u01(more()) * (self.f[i - 1] - self.f[i]) < (-0.5 * x * x).exp() {
                return x;
            }
            let u = more();
            (i, j) = ((u & (LAYERS as u32 - 1)) as usize, u >> SHIFT);
            if j < self.k[i] {
                break;
            }
        }
        j as f64 * self.w[i]
    }
}

/// The words of the slow path for one use of a sequence: `first` (a spare
/// word of the block the fast path read), then the words of blocks
/// base + 2, base + 4, … of the same sequence (stride 2: the kicks' two
/// kinds of block, 0 and 1, draw from disjoint blocks).
#[derive(Clone, Copy, Debug)]
pub struct Extra {
    seq: Sequence,
    block: u32,
    words: [u32; 4],
    used: usize,
}

impl Extra {
    #[inline(always)]
    pub fn new(seq: Sequence, base: u32, first: u32) -> Self {
        Extra { seq, block: base, words: [0, 0, 0, first], used: 3 }
    }

    pub fn word(&mut self) -> u32 {
        if self.used == 4 {
            self.block += 2;
            self.words = self.seq.block(self.block);
            self.used = 0;
        }
        self.used += 1;
        self.words[self.used - 1]
    }
}

/// The tables, computed once.
pub static ZIGGURAT: LazyLock<Ziggurat> = LazyLock::new(Ziggurat::new);

#[cfg(test)]
mod tests {
    use super::super::Purpose;
    use super::*;

    /// The tables close: every layer has area v (the top one to the
    /// digits of r and v), and the widths increase to r.
    #[test]
    fn tables_are_consistent() {
        let z = &*ZIGGURAT;
        for i in 1..LAYERS {
            assert!(i == LAYERS - 1 || (z.w[i] < z.w[i + 1] && z.f[i] > z.f[i + 1]));
            // Layer i spans heights f_i..f_{i−1} over [0, x_i).
            let area = z.w[i] * M * (z.f[i - 1] - z.f[i]);
            // Layer 1 closes the recurrence: r and v, given to 12–17 digits,
            // leave it 1.0 × 10⁻⁹ too small (a bias far below any test's).
            let tol = if i == 1 { 2e-9 } else { 1e-12 };
            assert!((area / V - 1.0).abs() < tol, "layer {i}: area {area} against {V}");
        }
        assert_eq!(z.k[1], 0);
        // The base strip: its rectangle plus the tail is v.
        assert!((z.w[0] * M * z.f[LAYERS - 1] / V - 1.0).abs() < 1e-12);
    }

    /// The moments to the sixth of 10⁷ normals (each within 5 of its
    /// standard errors: the variance of x^n's mean is (⟨x^{2n}⟩ − ⟨x^n⟩²)/n),
    /// the tail beyond r populated as e^{−x²/2} says, and a Kolmogorov–Smirnov
    /// test against Φ (statrs) at the 10⁻³ level.
    #[test]
    fn normals_have_the_right_distribution() {
        use statrs::distribution::{ContinuousCDF, Normal};
        let n = 10_000_000usize;
        let z = &*ZIGGURAT;
        let mut xs = Vec::with_capacity(n);
        for i in 0..(n / 3) as u32 + 1 {
            let s = Sequence::new(11, Purpose::Kick, 1, 2, i);
            let r = s.block(0);
            let mut extra = Extra::new(s, 0, r[3]);
            for &u in &r[..3] {
                xs.push(z.normal(u, &mut || extra.word()));
            }
        }
        xs.truncate(n);
        // ⟨x^m⟩ for m = 1..6 and the exact (2m−1)!! for even m.
        let exact = [0.0, 1.0, 0.0, 3.0, 0.0, 15.0, 0.0, 105.0, 0.0, 945.0, 0.0, 10395.0];
        for m in 1..=6usize {
            let mean = xs.iter().map(|x| x.powi(m as i32)).sum::<f64>() / n as f64;
            let var = exact[2 * m - 1] - exact[m - 1] * exact[m - 1];
            let se = (var / n as f64).sqrt();
            assert!((mean - exact[m - 1]).abs() < 5.0 * se, "<x^{m}> = {mean}, exact {} ± {se}", exact[m - 1]);
        }
        let tail = xs.iter().filter(|x| x.abs() > R).count() as f64;
        let p = 2.0 * (1.0 - Normal::standard().cdf(R));
        let se = (n as f64 * p * (1.0 - p)).sqrt();
        assert!((tail - n as f64 * p).abs() < 5.0 * se, "{tail} beyond r, expected {}", n as f64 * p);
        xs.sort_by(f64::total_cmp);
        let phi = Normal::standard();
        let d = xs
            .iter()
            .enumerate()
            .map(|(k, &x)| {
                let c = phi.cdf(x);
                (c - k as f64 / n as f64).abs().max((c - (k + 1) as f64 / n as f64).abs())
            })
            .fold(0.0, f64::max);
        // P(√n D > 1.949) = 10⁻³ (Kolmogorov's distribution).
        assert!(d * (n as f64).sqrt() < 1.949, "KS distance {d} at n = {n}");
    }
}
