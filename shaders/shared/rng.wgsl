// Philox4x32-10, the counter-based generator of src/rng/mod.rs (its twin):
// the same (seed, purpose, step, trajectory, index, block) gives the same
// four words on the CPU and here.

// The PURPOSE_* ids come from the generated constants (src/gpu/shaders.rs,
// from `granwgpu::rng::Purpose`).

// mulhilo(a, b), the (high, low) words of the 64-bit product a·b, comes
// from shared/mulhilo.wgsl (16-bit limbs) or shared/mulhilo_int64.wgsl
// (a 64-bit multiply), by the GPU engine's Philox variant.

fn philox4x32_10(ctr: vec4<u32>, key: vec2<u32>) -> vec4<u32> {
    var c = ctr;
    var k = key;
    for (var r = 0u; r < 10u; r = r + 1u) {
        if (r > 0u) {
            k = k + vec2<u32>(0x9e3779b9u, 0xbb67ae85u);
        }
        let p0 = mulhilo(0xd2511f53u, c.x);
        let p1 = mulhilo(0xcd9e8d57u, c.z);
        c = vec4<u32>(p1.x ^ c.y ^ k.x, p1.y, p0.x ^ c.w ^ k.y, p0.y);
    }
    return c;
}

// Block `block` of the stream (purpose, step, traj, index); see src/rng/mod.rs.
fn rng_block(purpose: u32, step: u32, traj: u32, index: u32, block: u32) -> vec4<u32> {
    return philox4x32_10(vec4<u32>(step, traj, index, (purpose << 24u) | block), vec2<u32>(run.seed_lo, run.seed_hi));
}

// Uniform in [0, 1) with 24 bits (exact in f32; equal to rng::u01).
fn u01(u: u32) -> f32 {
    return f32(u >> 8u) * (1.0 / 16777216.0);
}

// Uniform integer in [0, n) (equal to rng::index).
fn rng_index(u: u32, n: u32) -> u32 {
    return mulhilo(u, n).x;
}

// Two standard normals from two words, Box–Muller (equal to rng::normal_pair
// up to f32 round-off): √(−2 ln u) (cos 2πu′, sin 2πu′), u ∈ (0, 1].
fn normal_pair(a: u32, b: u32) -> vec2<f32> {
    let r = sqrt(-2.0 * log(f32((a >> 8u) + 1u) * (1.0 / 16777216.0)));
    let phi = 6.283185307179586 * u01(b);
    return r * vec2<f32>(cos(phi), sin(phi));
}
