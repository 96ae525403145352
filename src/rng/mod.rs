//! Counter-based random numbers: Philox4x32-10 (Salmon et al., SC'11).
//!
//! There is no generator state. Every random number is a pure function of
//! `(seed, purpose, step, trajectory, index, block)`, so the CPU engine and a
//! GPU kernel that evaluates the same function draw the very same numbers no
//! matter how the work is split across threads or workgroups. This is what makes
//! a run bitwise independent of the thread count.
//!
//! Counter layout (four 32-bit words), key = the 64-bit seed:
//!
//! | word | meaning                                                  |
//! |------|----------------------------------------------------------|
//! | c0   | step number (0 for initial conditions)                   |
//! | c1   | trajectory index                                         |
//! | c2   | cell (cell) or particle index, by purpose               |
//! | c3   | `purpose << 24 \| block` (block < 2^24 within a stream)   |
//!
//! All purposes are listed in [`Purpose`], so two stages can never read the same
//! stream by accident. Normal numbers come from [`ziggurat`].

pub mod ziggurat;

/// Why a random number is drawn. The discriminant is part of the counter.
#[repr(u32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    /// Initial velocities, keyed by particle.
    InitVelocity = 1,
    /// Initial positions, keyed by particle.
    InitPosition = 2,
    /// NTC candidate selection (pair indices and acceptance), keyed by cell;
    /// block = candidate number.
    CollideSelect = 3,
    /// Collision geometry (the impact direction), keyed by cell;
    /// block = candidate number.
    CollideScatter = 4,
    /// Owed collisions of a pair whose |g| exceeded g_max, keyed by cell;
    /// block = MAX_OWED × candidate + owed collision number.
    CollideOwed = 6,
    /// The white-noise thermostat's kicks, keyed by particle (storage
    /// position); block 0 for a step's stream, 1 for a sample's half
    /// stream, and blocks 2, 4, … (3, 5, …) for their ziggurat's slow path.
    Kick = 7,
    /// Initial spins of rough spheres, keyed by particle.
    InitSpin = 8,
    /// The parametric bootstrap of the sweep fits and its synthetic sweeps
    /// (host only): step = replicate, trajectory = synthetic sweep, index =
    /// size, block = measured quantity.
    Bootstrap = 9,
}

impl Purpose {
    pub const ALL: [Purpose; 8] = [
        Purpose::InitVelocity,
        Purpose::InitPosition,
        Purpose::CollideSelect,
        Purpose::CollideScatter,
        Purpose::CollideOwed,
        Purpose::Kick,
        Purpose::InitSpin,
        Purpose::Bootstrap,
    ];

    /// The name of its constant in the generated WGSL prefix (`src/gpu/shaders.rs`).
    pub fn wgsl_name(self) -> &'static str {
        match self {
            Purpose::InitVelocity => "PURPOSE_INIT_VELOCITY",
            Purpose::InitPosition => "PURPOSE_INIT_POSITION",
            Purpose::CollideSelect => "PURPOSE_COLLIDE_SELECT",
            Purpose::CollideScatter => "PURPOSE_COLLIDE_SCATTER",
            Purpose::CollideOwed => "PURPOSE_COLLIDE_OWED",
            Purpose::Kick => "PURPOSE_KICK",
            Purpose::InitSpin => "PURPOSE_INIT_SPIN",
            Purpose::Bootstrap => "PURPOSE_BOOTSTRAP",
        }
    }
}

/// How the white-noise kicks draw a particle's three normals from its block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Normals {
    /// The ziggurat ([`ziggurat`]): the CPU engine's, one word per normal.
    #[default]
    Ziggurat,
    /// Box–Muller ([`normal_pair`]) on two pairs of words: the GPU
    /// kernel's (in f32; its CPU mirror in f64).
    BoxMuller,
}

/// Largest block number a single sequence may use (the low 24 bits of c3).
pub const MAX_BLOCK: u32 = (1 << 24) - 1;

/// Most owed collisions the collide stage makes up for one candidate.
pub const MAX_OWED: u32 = 4;

/// Most NTC candidates one cell may draw in one step: candidate c reads
/// block c of its collide sequences and its owed collisions blocks
/// MAX_OWED c + e, which must stay within [`MAX_BLOCK`]. A cell asking for
/// more has diverged (`cpu::Diverged`); a scene whose expected count comes
/// near it is refused when it is resolved (the candidate budget, `scene.rs`).
pub const MAX_CANDIDATES: u32 = (MAX_BLOCK + 1) / MAX_OWED;

const M0: u32 = 0xD251_1F53;
const M1: u32 = 0xCD9E_8D57;
const W0: u32 = 0x9E37_79B9;
const W1: u32 = 0xBB67_AE85;

#[inline(always)]
fn mulhilo(a: u32, b: u32) -> (u32, u32) {
    let p = (a as u64) * (b as u64);
    ((p >> 32) as u32, p as u32)
}

/// One Philox4x32 bijection with 10 rounds. Mirrored in `shaders/shared/rng.wgsl`.
#[inline(always)]
pub fn philox4x32_10(ctr: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = ctr;
    let mut k = key;
    for r in 0..10 {
        if r > 0 {
            k[0] = k[0].wrapping_add(W0);
            k[1] = k[1].wrapping_add(W1);
        }
        let (hi0, lo0) = mulhilo(M0, c[0]);
        let (hi1, lo1) = mulhilo(M1, c[2]);
        c = [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0];
    }
    c
}

/// [`philox4x32_10`] of 8 counters at once in AVX2 registers (`ctr[w]` is
/// word w of the 8 lanes): the same bits per lane. Each 32 × 32 → 64
/// multiply is two `vpmuludq`, of the even lanes and of the odd ones
/// shifted down, whose high and low halves are blended back into lanes.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub unsafe fn philox4x32_10_x8(ctr: [[u32; 8]; 4], key: [u32; 2]) -> [[u32; 8]; 4] {
    use std::arch::x86_64::*;
    // SAFETY: [u32; 8] and __m256i have the same size; loadu/storeu take
    // unaligned pointers.
    let load = |w: &[u32; 8]| unsafe { _mm256_loadu_si256(w.as_ptr().cast()) };
    let mut c = [load(&ctr[0]), load(&ctr[1]), load(&ctr[2]), load(&ctr[3])];
    let (m0, m1) = (_mm256_set1_epi32(M0 as i32), _mm256_set1_epi32(M1 as i32));
    let (mut k0, mut k1) = (_mm256_set1_epi32(key[0] as i32), _mm256_set1_epi32(key[1] as i32));
    let (w0, w1) = (_mm256_set1_epi32(W0 as i32), _mm256_set1_epi32(W1 as i32));
    // (high, low) words of m·a per lane.
    let mulhilo = |m: __m256i, a: __m256i| {
        let even = _mm256_mul_epu32(m, a);
        let odd = _mm256_mul_epu32(m, _mm256_srli_epi64::<32>(a));
        let hi = _mm256_blend_epi32::<0b1010_1010>(_mm256_srli_epi64::<32>(even), odd);
        let lo = _mm256_blend_epi32::<0b1010_1010>(even, _mm256_slli_epi64::<32>(odd));
        (hi, lo)
    };
    for r in 0..10 {
        if r > 0 {
            k0 = _mm256_add_epi32(k0, w0);
            k1 = _mm256_add_epi32(k1, w1);
        }
        let (hi0, lo0) = mulhilo(m0, c[0]);
        let (hi1, lo1) = mulhilo(m1, c[2]);
        c = [
            _mm256_xor_si256(_mm256_xor_si256(hi1, c[1]), k0),
            lo1,
            _mm256_xor_si256(_mm256_xor_si256(hi0, c[3]), k1),
            lo0,
        ];
    }
    let mut out = [[0u32; 8]; 4];
    for (o, v) in out.iter_mut().zip(c) {
        // SAFETY: as the loads.
        unsafe { _mm256_storeu_si256(o.as_mut_ptr().cast(), v) };
    }
    out
}

/// A keyed sequence of blocks: everything but the block number is fixed.
/// (Not to be confused with the `stream` stage, the free flight.)
#[derive(Clone, Copy, Debug)]
pub struct Sequence {
    key: [u32; 2],
    c0: u32,
    c1: u32,
    c2: u32,
    c3: u32,
}

impl Sequence {
    /// The sequence for `purpose` at `step`, trajectory `traj`, cell or particle `index`.
    #[inline]
    pub fn new(seed: u64, purpose: Purpose, step: u32, traj: u32, index: u32) -> Self {
        Sequence { key: [seed as u32, (seed >> 32) as u32], c0: step, c1: traj, c2: index, c3: (purpose as u32) << 24 }
    }

    /// Block `block` of the sequences of indices index, …, index + 7
    /// (otherwise this one's): `[w][l]` is word w of index + l.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub unsafe fn block_x8(&self, index: u32, block: u32) -> [[u32; 8]; 4] {
        debug_assert!(block <= MAX_BLOCK);
        let c2 = std::array::from_fn(|l| index.wrapping_add(l as u32));
        // SAFETY: the caller's.
        unsafe { philox4x32_10_x8([[self.c0; 8], [self.c1; 8], c2, [self.c3 | block; 8]], self.key) }
    }

    /// This sequence with another index.
    #[inline(always)]
    pub fn with_index(&self, index: u32) -> Self {
        Sequence { c2: index, ..*self }
    }

    /// Four independent 32-bit words of block `block` (≤ [`MAX_BLOCK`]: a
    /// larger block would spill into the purpose bits; the collide stage's
    /// candidate budget keeps every block it asks for below it).
    #[inline]
    pub fn block(&self, block: u32) -> [u32; 4] {
        debug_assert!(block <= MAX_BLOCK);
        philox4x32_10([self.c0, self.c1, self.c2, self.c3 | block], self.key)
    }
}

/// Uniform in [0, 1) with 24 random bits: exactly representable in f32, so the
/// GPU (f32) and the CPU (f64) see the same value.
#[inline(always)]
pub fn u01(u: u32) -> f64 {
    (u >> 8) as f64 * (1.0 / 16_777_216.0)
}

/// Uniform in (0, 1] with 24 random bits (safe for `ln`).
#[inline(always)]
pub fn u01_open0(u: u32) -> f64 {
    ((u >> 8) + 1) as f64 * (1.0 / 16_777_216.0)
}

/// Uniform integer in [0, n): the high word of `u * n` (Lemire's method without
/// rejection; bias < n / 2^32, irrelevant for n < 10^6).
#[inline(always)]
pub fn index(u: u32, n: u32) -> u32 {
    ((u as u64 * n as u64) >> 32) as u32
}

/// Two independent standard normals from two words (Box–Muller).
#[inline]
pub fn normal_pair(a: u32, b: u32) -> (f64, f64) {
    let r = (-2.0 * u01_open0(a).ln()).sqrt();
    let phi = std::f64::consts::TAU * u01(b);
    (r * phi.cos(), r * phi.sin())
}

/// (cos 2πu, sin 2πu) for u ∈ [0, 1), to within 1e-15 of libm and inlined
/// (libm's `sin_cos` was a tenth of a column step). With q = round(4u) and
/// a = (4u − q) π/2 ∈ [−π/4, π/4], 2πu = qπ/2 + a: the Taylor series of
/// sin a and cos a to a¹⁵ and a¹⁶ (next terms < 5e-17), then q quarter turns.
#[inline(always)]
pub fn cos_sin_turn(u: f64) -> (f64, f64) {
    let t = 4.0 * u;
    let q = (t + 0.5) as i64; // t ≥ 0: round to nearest without a libm call
    let a = (t - q as f64) * std::f64::consts::FRAC_PI_2;
    let z = a * a;
    let s = a
        * (1.0
            + z * (-1.0 / 6.0
                + z * (1.0 / 120.0
                    + z * (-1.0 / 5040.0
                        + z * (1.0 / 362_880.0
                            + z * (-1.0 / 39_916_800.0
                                + z * (1.0 / 6_227_020_800.0 + z * (-1.0 / 1_307_674_368_000.0))))))));
    let c = 1.0
        + z * (-0.5
            + z * (1.0 / 24.0
                + z * (-1.0 / 720.0
                    + z * (1.0 / 40_320.0
                        + z * (-1.0 / 3_628_800.0
                            + z * (1.0 / 479_001_600.0
                                + z * (-1.0 / 87_178_291_200.0 + z * (1.0 / 20_922_789_888_000.0))))))));
    // Rotate (c, s) by q quarter turns, without a branch on q.
    let k = (q & 3) as usize;
    ([c, -s, -c, s][k], [s, c, -s, -c][k])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cos_sin_turn_matches_libm() {
        // Every 24-bit u the engine can draw, in steps of 7 (and the ends).
        let mut worst = 0.0f64;
        for k in (0..1u32 << 24).step_by(7).chain([(1 << 24) - 1]) {
            let u = k as f64 / 16_777_216.0;
            let (c, s) = cos_sin_turn(u);
            let (s0, c0) = (std::f64::consts::TAU * u).sin_cos();
            worst = worst.max((c - c0).abs()).max((s - s0).abs());
        }
        assert!(worst < 1e-15, "worst error {worst:e}");
    }

    /// Known-answer vectors of Random123 (kat_vectors, philox4x32 10 rounds).
    #[test]
    fn philox_known_answers() {
        assert_eq!(philox4x32_10([0, 0, 0, 0], [0, 0]), [0x6627_e8d5, 0xe169_c58d, 0xbc57_ac4c, 0x9b00_dbd8]);
        assert_eq!(philox4x32_10([u32::MAX; 4], [u32::MAX; 2]), [0x408f_276d, 0x41c8_3b0e, 0xa20b_c7c6, 0x6d54_51fd]);
        assert_eq!(
            philox4x32_10([0x243f_6a88, 0x85a3_08d3, 0x1319_8a2e, 0x0370_7344], [0xa409_3822, 0x299f_31d0]),
            [0xd16c_fe09, 0x94fd_cceb, 0x5001_e420, 0x2412_6ea1]
        );
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn eight_lanes_are_eight_blocks() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let s = Sequence::new(0x1234_5678_9abc, Purpose::Kick, 17, 3, 0);
        // SAFETY: the CPU has AVX2.
        let lanes = unsafe { s.block_x8(u32::MAX - 3, 5) };
        for l in 0..8u32 {
            let one = s.with_index((u32::MAX - 3).wrapping_add(l)).block(5);
            assert_eq!(one, std::array::from_fn(|w| lanes[w][l as usize]));
        }
    }

    #[test]
    fn uniforms_in_range_and_unbiased() {
        let s = Sequence::new(7, Purpose::CollideSelect, 3, 1, 2);
        let n = 200_000u32;
        let mut sum = 0.0;
        let mut counts = [0u32; 7];
        for b in 0..n / 4 {
            for w in s.block(b) {
                let u = u01(w);
                assert!((0.0..1.0).contains(&u));
                assert!(u01_open0(w) > 0.0 && u01_open0(w) <= 1.0);
                sum += u;
                counts[index(w, 7) as usize] += 1;
            }
        }
        // mean of n uniforms: sd = 1/sqrt(12 n) = 6.5e-4; allow 5 sd.
        assert!((sum / n as f64 - 0.5).abs() < 5.0 * (1.0 / (12.0 * n as f64)).sqrt());
        // each bin: binomial sd = sqrt(n p (1-p)) ≈ 156; allow 5 sd.
        for c in counts {
            assert!((c as f64 - n as f64 / 7.0).abs() < 5.0 * 156.0, "{counts:?}");
        }
    }

    #[test]
    fn purposes_are_distinct_streams() {
        let a = Sequence::new(1, Purpose::CollideSelect, 5, 0, 0).block(0);
        let b = Sequence::new(1, Purpose::CollideScatter, 5, 0, 0).block(0);
        assert_ne!(a, b);
    }
}
