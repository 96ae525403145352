//! `#[repr(C)]` structs shared with the kernels. Each names its WGSL twin in
//! `shaders/shared/params.wgsl` (or the kernel file), field for field.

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
    pub _pad: [u32; 3],
}

/// One step's dispatch parameters. Twin of `StepParams` in
/// `shaders/shared/params.wgsl`; stored at 256-byte strides and bound with a
/// dynamic offset, one slot per step of a submission.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct StepParams {
    pub step: u32,
    pub growth: f32,
    pub drift: f32,
    pub flags: u32,
}

/// `StepParams::flags`: move x.
pub const STREAM_MOVE: u32 = 1;
/// `StepParams::flags`: grow velocities.
pub const STREAM_GROW: u32 = 2;

/// Per (trajectory, layer) sums of the sample kernel. Twin of `LayerSample`
/// in `shaders/sample.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct LayerSample {
    pub momentum: [f32; 3],
    pub kinetic: f32,
    pub w4: f32,
    pub count: u32,
    pub _pad: [u32; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_match_the_wgsl_layout() {
        assert_eq!(std::mem::size_of::<RunParams>(), 48);
        assert_eq!(std::mem::size_of::<StepParams>(), 16);
        // vec3<f32> + f32 packs into 16 bytes; the struct is 32 bytes, align 16.
        assert_eq!(std::mem::size_of::<LayerSample>(), 32);
    }
}
