// Parameter structs shared by every kernel.
// Twins: `RunParams` and `StepParams` in src/gpu/params.rs (keep them in step).

// Constants of a run. Twin of `granwgpu::gpu::params::RunParams`.
struct RunParams {
    // Particles per trajectory N.
    n: u32,
    // Layers M.
    m: u32,
    // Trajectories in the batch.
    trajectories: u32,
    // RNG key: the 64-bit seed as (low, high) words.
    seed_lo: u32,
    seed_hi: u32,
    // Restitution α.
    alpha: f32,
    // 1/Δx.
    inv_dx: f32,
    // L_x.
    length: f32,
    // π Δs / (2 N̄_c): NTC candidates = N_c (N_c − 1) g_max × this.
    candidate_factor: f32,
    // Ensemble index of the batch's first trajectory: batch trajectory t
    // draws the random numbers of trajectory first_trajectory + t.
    first_trajectory: u32,
    // Rough spheres: η_t = (1 + β)κ/(2(1 + κ)), η_t/κ and κ; eta_t = 0 for
    // smooth ones (their kernels then touch no spins).
    eta_t: f32,
    spin: f32,
    inertia: f32,
    // Position components stored: 0, 1 (x) or 3 (a box: x with w, y and z
    // in the `yz` buffers).
    dims: u32,
    // A box's cells per axis; (M, 1, 1) otherwise.
    nx: u32,
    ny: u32,
    nz: u32,
    // A box's L_y, L_z, 1/Δy, 1/Δz (0 otherwise).
    length_y: f32,
    length_z: f32,
    inv_dy: f32,
    inv_dz: f32,
    // 1.0, which the compiler cannot know: a multiply by it keeps a
    // compensated sum's error terms from being folded away.
    one: f32,
    // A mixture's K species (0 for one component): its table holds K
    // entries (1/√m_k, √m_k, m_k, 0), then the K × K pair rules
    // (σ_kl^{d−1}, c_kl, c_lk, (μ_kl/2)(1 − α_kl²)) at K + k K + l.
    species: u32,
    _pad2: u32,
}

// What one dispatch of one step needs. Twin of `granwgpu::gpu::params::StepParams`.
struct StepParams {
    // Step number (the RNG counter word c0).
    step: u32,
    // e^{γτ} − 1 of the stream: w grows as w + w δ (f32 holds δ to 6e-8 of
    // itself, 1 + δ only to 6e-8 of 1: a bias of γ; see `Real::grow`).
    growth_m1: f32,
    // Drift (e^{γτ} − 1)/γ of the flight (τ when γ = 0).
    drift: f32,
    // STREAM_MOVE: move x; STREAM_GROW: grow velocities (and spins);
    // STREAM_KICK: the thermostat's kicks.
    flags: u32,
    // √(ξ² τ), the kick's standard deviation per component.
    kick_sd: f32,
    // The kicks' RNG block (0 in a step, 1 in a sample's half stream).
    kick_block: u32,
    // With STREAM_NEXT in its flags: the next step's e^{γτ} − 1 and drift,
    // for the flight this step's collide applies (NEXT_MOVE, NEXT_GROW).
    next_growth_m1: f32,
    next_drift: f32,
    // With STREAM_SHEAR in its flags: the strain a τ of the uniform shear,
    // w_x −= strain · w_y.
    strain: f32,
    // With STREAM_SHEAR in a box: the Lees–Edwards images' offset
    // δ = a L_y t mod L_x at the flight's end.
    shift: f32,
    _pad7: u32,
    _pad8: u32,
}

// One dispatch's part of the bin stage. Twin of `granwgpu::gpu::params::BinPart`.
struct BinPart {
    // BIN_ALL, BIN_COUNT, BIN_SCAN or BIN_SCATTER.
    phase: u32,
    // The chunks [first, end) of WG particles it counts or scatters.
    first: u32,
    end: u32,
    _pad5: u32,
}

// A particle: (x, w_x, w_y, w_z); in a box its (y, z) in a parallel
// `vec2<f32>` buffer. Twins of the CPU structure of arrays
// `granwgpu::cpu::Particles`.
// A rough sphere's spin s = (σ/2) ω in the xyz of a vec4 (w unused), in
// buffers parallel to the particles. Twin of `Particles::{sx, sy, sz}`.
