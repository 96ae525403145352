//! `#[repr(C)]` structs shared with the kernels. Each names its WGSL twin in
//! `shaders/shared/params.wgsl` (or the kernel file), field for field; the
//! test `repr_c_structs_match_their_wgsl_twins` (`shaders.rs`) compares their
//! offsets with naga's layout. The constants here are written into the WGSL
//! prefix by `shaders::constants`.

use bytemuck::{Pod, Zeroable};

/// Constants of a run. Twin of `RunParams` in `shaders/shared/params.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct RunParams {
    pub n: u32,
    pub m: u32,
    pub trajectories: u32,
    pub seed_lo: u32,
    pub seed_hi: u32,
    pub alpha: f32,
    pub inv_dx: f32,
    pub length: f32,
    pub candidate_factor: f32,
    /// The ensemble index of the batch's first trajectory: the RNG key of
    /// batch trajectory t is `first_trajectory + t` (a shard's offset).
    pub first_trajectory: u32,
    /// Rough spheres' η_t = (1 + β)κ/(2(1 + κ)); 0 for smooth ones, whose
    /// kernels then run the smooth rule and touch no spins.
    pub eta_t: f32,
    /// η_t/κ.
    pub spin: f32,
    /// κ.
    pub inertia: f32,
    /// The position components stored: 0 (one cell), 1 (slabs: x) or 3 (a
    /// box: x here, y and z in their own buffer).
    pub dims: u32,
    /// A box's cells per axis (n_x, n_y, n_z); (M, 1, 1) otherwise.
    pub nx: u32,
    pub ny: u32,
    pub nz: u32,
    /// A box's L_y, L_z and 1/Δy, 1/Δz (0 otherwise).
    pub length_y: f32,
    pub length_z: f32,
    pub inv_dy: f32,
    pub inv_dz: f32,
    /// 1.0, opaque to the shader compiler: the sample kernel's compensated
    /// sums multiply by it so that their error terms, (a + x) − a − x in
    /// exact arithmetic, are not simplified to 0.
    pub one: f32,
    /// A mixture's K species (0 for one component): the species table
    /// holds K entries (1/√m_k, √m_k, m_k, 0), then K × K pair rules
    /// (σ_kl^{d−1}, c_kl, c_lk, (μ_kl/2)(1 − α_kl²)) (`species::PairRule`).
    pub species: u32,
    pub _pad: u32,
}

/// One step's dispatch parameters. Twin of `StepParams` in
/// `shaders/shared/params.wgsl`; stored at 256-byte strides and bound with a
/// dynamic offset, one slot per step of a submission.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct StepParams {
    pub step: u32,
    /// e^{γτ} − 1: the kernel grows w as w + w δ (see `Real::grow`).
    pub growth_m1: f32,
    pub drift: f32,
    pub flags: u32,
    /// √(ξ² τ): the thermostat's kick per component (STREAM_KICK).
    pub kick_sd: f32,
    /// The kicks' RNG block: 0 in a step, 1 in a sample's half stream.
    pub kick_block: u32,
    /// With [`STREAM_NEXT`]: the next step's e^{γτ} − 1 and drift, for
    /// the flight that this step's collide applies (NEXT_MOVE, NEXT_GROW).
    pub next_growth_m1: f32,
    pub next_drift: f32,
    /// With [`STREAM_SHEAR`]: the strain a τ of the stream's uniform shear,
    /// w_x −= a τ w_y.
    pub strain: f32,
    /// With [`STREAM_SHEAR`] in a box: the Lees–Edwards images' offset
    /// δ = a L_y t mod L_x at the flight's end (`domain::LeesEdwards`).
    pub shift: f32,
    pub _pad: [u32; 2],
}

/// One dispatch's part of the bin stage. Twin of `BinPart` in
/// `shaders/shared/params.wgsl`; stored at [`super::resources::SLOT`]
/// strides, one slot per dispatch of the stage.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct BinPart {
    /// [`BIN_ALL`], [`BIN_COUNT`], [`BIN_SCAN`] or [`BIN_SCATTER`].
    pub phase: u32,
    /// Chunks [first, end) of 256 particles.
    pub first: u32,
    pub end: u32,
    pub _pad: u32,
}

/// `BinPart::phase`: count, scan and scatter in one dispatch.
pub const BIN_ALL: u32 = 0;
/// `BinPart::phase`: count chunks [first, end) (the first part zeroes the cursors).
pub const BIN_COUNT: u32 = 1;
/// `BinPart::phase`: the exclusive scan.
pub const BIN_SCAN: u32 = 2;
/// `BinPart::phase`: scatter chunks [first, end).
pub const BIN_SCATTER: u32 = 3;
/// Chunks of 256 particles one bin dispatch counts or scatters (so that
/// no invocation loops more than ~2¹⁵ times in a dispatch).
pub const BIN_CHUNKS: u32 = 128;

/// Invocations per workgroup of the stream kernel (one per particle).
pub const STREAM_WORKGROUP: u32 = 256;

/// `StepParams::flags`: move x.
pub const STREAM_MOVE: u32 = 1;
/// `StepParams::flags`: grow velocities (and spins).
pub const STREAM_GROW: u32 = 2;
/// `StepParams::flags`: kick velocities (the white-noise thermostat).
pub const STREAM_KICK: u32 = 4;
/// `StepParams::flags`: this step's stream is fused into its bin (the
/// variant `GRANWGPU_FUSE_STREAM`): bin applies the flight (STREAM_MOVE,
/// STREAM_GROW) to each particle as it reads it, and no stream pass runs.
pub const STREAM_FUSED: u32 = 8;
/// `StepParams::flags`: this step's collide applies the next step's flight
/// (the variant `GRANWGPU_STREAM_IN_COLLIDE`) to the particles it writes
/// back, with NEXT_MOVE, NEXT_GROW, `next_drift` and `next_growth_m1`, and
/// counts them into the next bin's cells (the cursor buffer) and jumps.
pub const STREAM_NEXT: u32 = 16;
/// `StepParams::flags` with STREAM_NEXT: the next step's flight moves x.
pub const NEXT_MOVE: u32 = 32;
/// `StepParams::flags` with STREAM_NEXT: the next step's flight grows w.
pub const NEXT_GROW: u32 = 64;
/// `StepParams::flags`: this step's stream ran in the last step's collide,
/// which also counted this bin's cells: bin takes those counts (no stream,
/// no count pass).
pub const BIN_COUNTED: u32 = 128;

/// `StepParams::flags`: the stream shears the velocities, w_x −= strain · w_y
/// (uniform shear flow, docs/method.md §13).
pub const STREAM_SHEAR: u32 = 256;

/// A sheared gas's sums per (trajectory, cell) in the sample kernel's
/// `stress` buffer: Σ w_a w_b (xx, yy, zz, xy, xz, yz), Σ w_a³ and Σ w_a⁴
/// (x, y, z each).
pub const STRESS_SUMS: u32 = 12;

/// Per trajectory sums of the sample kernel's variant `REDUCE`. Twin of
/// `TrajSums` in `shaders/sample.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct TrajSums {
    /// (hi, lo) of Σ w (3 components), Σ w²/2, Σ |w|⁴, Σ s², Σ s⁴,
    /// Σ |w|² s², the energy lost and the rotational energy lost: each sum
    /// is hi + lo.
    pub sums: [[f32; 2]; 10],
    /// (lo, hi) 32-bit words of the collisions and of the g_max raises.
    pub collisions: [u32; 2],
    pub raises: [u32; 2],
    /// The first cell with a particle whose w² is not finite (u32::MAX: none).
    pub bad_cell: u32,
    pub _pad: u32,
}

/// Per (trajectory, layer) sums of the sample kernel. Twin of `CellSample`
/// in `shaders/sample.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct CellSample {
    pub momentum: [f32; 3],
    pub kinetic: f32,
    pub w4: f32,
    pub count: u32,
    /// Rough spheres: Σ s², Σ s⁴, Σ |w|² s² (0 for smooth ones).
    pub s2: f32,
    pub s4: f32,
    pub w2s2: f32,
    pub _pad: [u32; 3],
}
