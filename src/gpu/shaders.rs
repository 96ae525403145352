//! WGSL sources, one file per stage, each prefixed with the constants
//! generated from their Rust definitions and the shared pieces it uses (WGSL
//! has no include). Validated offline with naga in the tests below, which
//! also compare every `#[repr(C)]` struct of [`super::params`] with naga's
//! layout of its WGSL twin.

use super::PhiloxMultiply;
use crate::plan::Stage;
use crate::rng::{MAX_CANDIDATES, MAX_OWED, Purpose};
use std::fmt::Write as _;

const PARAMS: &str = include_str!("../../shaders/shared/params.wgsl");
const RNG: &str = include_str!("../../shaders/shared/rng.wgsl");
const MULHILO: &str = include_str!("../../shaders/shared/mulhilo.wgsl");
const MULHILO_INT64: &str = include_str!("../../shaders/shared/mulhilo_int64.wgsl");
const FLIGHT: &str = include_str!("../../shaders/shared/flight.wgsl");
const OFFSETS: &str = include_str!("../../shaders/shared/offsets.wgsl");
const LAYER: &str = include_str!("../../shaders/shared/layer.wgsl");

/// The kernels: stage, entry point (= stage name), source file contents.
pub const KERNELS: [(Stage, &str); 5] = [
    (Stage::Stream, include_str!("../../shaders/stream.wgsl")),
    (Stage::Bin, include_str!("../../shaders/bin.wgsl")),
    (Stage::Collide, include_str!("../../shaders/collide.wgsl")),
    (Stage::Recentre, include_str!("../../shaders/recentre.wgsl")),
    (Stage::Sample, include_str!("../../shaders/sample.wgsl")),
];

/// The WGSL constants that must equal Rust ones, written from them: the
/// collide stage's candidate budget, the bin kernel's cell limit and
/// part phases, the stream kernel's workgroup size and flag bits, and the
/// RNG purpose ids.
pub fn constants() -> String {
    let mut s = String::from("// Generated from the Rust constants by src/gpu/shaders.rs.\n");
    let u32s = [
        ("MAX_OWED", MAX_OWED),
        ("MAX_CANDIDATES", MAX_CANDIDATES),
        ("MAX_CELLS", super::MAX_CELLS),
        ("STREAM_WORKGROUP", super::params::STREAM_WORKGROUP),
        ("STREAM_MOVE", super::params::STREAM_MOVE),
        ("STREAM_GROW", super::params::STREAM_GROW),
        ("STREAM_KICK", super::params::STREAM_KICK),
        ("STREAM_FUSED", super::params::STREAM_FUSED),
        ("STREAM_NEXT", super::params::STREAM_NEXT),
        ("NEXT_MOVE", super::params::NEXT_MOVE),
        ("NEXT_GROW", super::params::NEXT_GROW),
        ("BIN_COUNTED", super::params::BIN_COUNTED),
        ("STREAM_SHEAR", super::params::STREAM_SHEAR),
        ("STRESS_SUMS", super::params::STRESS_SUMS),
        ("BIN_ALL", super::params::BIN_ALL),
        ("BIN_COUNT", super::params::BIN_COUNT),
        ("BIN_SCAN", super::params::BIN_SCAN),
        ("BIN_SCATTER", super::params::BIN_SCATTER),
        ("MAX_SPECIES", crate::species::MAX_SPECIES as u32),
    ];
    for (name, v) in u32s.into_iter().chain(Purpose::ALL.map(|p| (p.wgsl_name(), p as u32))) {
        writeln!(s, "const {name}: u32 = {v}u;").unwrap();
    }
    s
}

/// Bytes of workgroup memory of the collide kernel with `local` particles
/// held per cell, `cells` cells per workgroup, rough or smooth, one
/// component or a mixture (its arrays in `shaders/collide.wgsl`; a test
/// holds this to naga's layout).
pub fn collide_workgroup_bytes(local: u32, cells: u32, rough: bool, mixed: bool) -> u32 {
    let spin = if rough { 256 } else { 1 };
    let k = crate::species::MAX_SPECIES as u32;
    // The species per particle, the pair counts and the energy changes.
    let species = if mixed { 4 * local + 4 * k * k + 4 * k } else { 12 };
    cells * (16 * local + 16 * spin + 2 * 16 * 32 + 4 + 3 * 4 + species)
}

/// The complete WGSL module of a stage, with the Philox rounds' multiply
/// of the variant `philox`.
pub fn source(stage: Stage, philox: PhiloxMultiply) -> String {
    let body = KERNELS.iter().find(|(s, _)| *s == stage).unwrap().1;
    let mut src = constants();
    src.push_str(PARAMS);
    if body.contains("flown(") || body.contains("flown_next(") || body.contains("flight(") {
        src.push_str(FLIGHT);
    }
    if body.contains("layer_of(") {
        src.push_str(LAYER);
    }
    if body.contains("cell_of_particle(") {
        src.push_str(OFFSETS);
    }
    if body.contains("rng_block") {
        src.push_str(match philox {
            PhiloxMultiply::Limbs => MULHILO,
            PhiloxMultiply::Int64 => MULHILO_INT64,
        });
        src.push_str(RNG);
    }
    src.push_str(body);
    src
}

/// Parses and validates a stage's module (default variants) with naga; the
/// error names the stage.
pub fn validate(stage: Stage) -> Result<naga::Module, String> {
    validate_with(stage, PhiloxMultiply::Limbs)
}

/// The same with the Philox variant `philox` (int64 validated with the
/// shader-int64 capability).
pub fn validate_with(stage: Stage, philox: PhiloxMultiply) -> Result<naga::Module, String> {
    let src = source(stage, philox);
    let module =
        naga::front::wgsl::parse_str(&src).map_err(|e| format!("{}.wgsl: {}", stage.name(), e.emit_to_string(&src)))?;
    let caps = match philox {
        PhiloxMultiply::Limbs => naga::valid::Capabilities::empty(),
        PhiloxMultiply::Int64 => naga::valid::Capabilities::SHADER_INT64,
    };
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), caps)
        .validate(&module)
        .map_err(|e| format!("{}.wgsl: {}", stage.name(), e.emit_to_string(&src)))?;
    Ok(module)
}

#[cfg(test)]
mod tests {
    use super::super::params::{BinPart, CellSample, RunParams, StepParams, TrajSums};
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn every_shader_validates_with_naga() {
        for (stage, philox) in KERNELS.iter().flat_map(|&(s, _)| PhiloxMultiply::ALL.map(|p| (s, p))) {
            let module = validate_with(stage, philox).unwrap_or_else(|e| panic!("{philox:?}: {e}"));
            assert!(
                module.entry_points.iter().any(|e| e.name == stage.name()),
                "{}.wgsl has no entry point `{}`",
                stage.name(),
                stage.name()
            );
        }
    }

    /// Bytes of workgroup memory of a stage's kernel with the given pipeline constants.
    fn workgroup_bytes(stage: Stage, constants: &[(&str, f64)]) -> u32 {
        let module = validate(stage).unwrap();
        let info = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .unwrap();
        let mut c = naga::back::PipelineConstants::default();
        for &(k, v) in constants {
            c.insert(k.to_string(), v);
        }
        let (m, _) = naga::back::pipeline_constants::process_overrides(&module, &info, None, &c).unwrap();
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(m.to_ctx()).unwrap();
        m.global_variables
            .iter()
            .filter(|(_, g)| g.space == naga::AddressSpace::WorkGroup)
            .map(|(_, g)| layouter[g.ty].size)
            .sum::<u32>()
    }

    /// The collide pipeline for smooth spheres (`ROUGH` = false, the host's
    /// choice without roughness) keeps 4 KiB less workgroup memory than the
    /// rough one, which stays within WebGPU's default 16 KiB.
    #[test]
    fn smooth_collide_pipeline_drops_the_spin_cache() {
        let (smooth, rough) =
            (workgroup_bytes(Stage::Collide, &[("ROUGH", 0.0)]), workgroup_bytes(Stage::Collide, &[("ROUGH", 1.0)]));
        assert!(rough <= 16384, "rough collide: {rough} bytes of workgroup memory");
        let mixed = workgroup_bytes(Stage::Collide, &[("ROUGH", 0.0), ("MIXED", 1.0)]);
        assert!(mixed <= 16384, "a mixture's collide: {mixed} bytes of workgroup memory");
        assert_eq!(rough - smooth, 255 * 16, "smooth {smooth}, rough {rough}");
        // GRANWGPU_COLLIDE_LOCAL: 16 bytes (a vec3's stride) less per particle
        // not held; GRANWGPU_COLLIDE_CELLS: that many times the arrays.
        for local in crate::gpu::COLLIDE_LOCAL {
            let bytes = workgroup_bytes(Stage::Collide, &[("ROUGH", 0.0), ("MAX_LOCAL", local as f64)]);
            assert_eq!(smooth - bytes, (512 - local) * 16, "MAX_LOCAL = {local}");
            for cells in crate::gpu::COLLIDE_CELLS {
                for (rough, mixed) in [(false, false), (true, false), (false, true)] {
                    let c = [
                        ("ROUGH", rough as u8 as f64),
                        ("MAX_LOCAL", local as f64),
                        ("CELLS", cells as f64),
                        ("MIXED", mixed as u8 as f64),
                    ];
                    let bytes = collide_workgroup_bytes(local, cells, rough, mixed);
                    assert_eq!(workgroup_bytes(Stage::Collide, &c), bytes, "{c:?}");
                }
            }
        }
    }

    /// Every bin variant stays within WebGPU's default 16 KiB of workgroup memory.
    #[test]
    fn bin_fits_the_default_workgroup_memory() {
        for v in crate::gpu::BinScatter::ALL {
            let bytes = workgroup_bytes(Stage::Bin, &[("SCATTER", v.constant())]);
            assert!(bytes <= 16384, "bin {}: {bytes} bytes of workgroup memory", v.name());
        }
    }

    /// The shader files define none of the generated constants themselves
    /// (naga would reject a second definition; this names the file).
    #[test]
    fn generated_constants_are_defined_only_in_rust() {
        let names: Vec<String> = constants()
            .lines()
            .filter_map(|l| l.strip_prefix("const ").and_then(|l| l.split(':').next()).map(str::to_string))
            .collect();
        assert!(names.len() >= 11, "{names:?}");
        assert!(constants().contains(&format!("const MAX_CANDIDATES: u32 = {MAX_CANDIDATES}u;")));
        for (stage, body) in KERNELS.iter().map(|(s, b)| (s.name(), *b)).chain([("params", PARAMS), ("rng", RNG)]) {
            for n in &names {
                assert!(!body.contains(&format!("const {n}:")), "{stage}.wgsl defines {n}: it is generated");
            }
        }
    }

    /// (member name, offset) of a WGSL struct as naga lays it out, padding
    /// members (names starting with `_`) left out, and its size.
    fn wgsl_layout(module: &naga::Module, name: &str) -> (Vec<(String, u32)>, u32) {
        let ty = module.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).map(|(_, t)| t);
        let Some(naga::Type { inner: naga::TypeInner::Struct { members, span }, .. }) = ty else {
            panic!("no struct {name} in the module")
        };
        let fields = members
            .iter()
            .filter_map(|m| {
                let n = m.name.clone().unwrap();
                (!n.starts_with('_')).then_some((n, m.offset))
            })
            .collect();
        (fields, *span)
    }

    macro_rules! rust_layout {
        ($t:ty; $($f:ident),*) => {
            (vec![$((stringify!($f).to_string(), offset_of!($t, $f) as u32)),*], size_of::<$t>() as u32)
        };
    }

    /// Every `#[repr(C)]` struct shared with the kernels has its WGSL twin's
    /// member offsets and size, as naga computes them.
    #[test]
    fn repr_c_structs_match_their_wgsl_twins() {
        let collide = validate(Stage::Collide).unwrap();
        let sample = validate(Stage::Sample).unwrap();
        let run = rust_layout!(RunParams; n, m, trajectories, seed_lo, seed_hi, alpha, inv_dx, length, candidate_factor, first_trajectory, eta_t, spin, inertia, dims, nx, ny, nz, length_y, length_z, inv_dy, inv_dz, one, species);
        assert_eq!(wgsl_layout(&collide, "RunParams"), run, "RunParams");
        let step = rust_layout!(StepParams; step, growth_m1, drift, flags, kick_sd, kick_block, next_growth_m1, next_drift, strain, shift);
        assert_eq!(wgsl_layout(&collide, "StepParams"), step, "StepParams");
        let layer = rust_layout!(CellSample; momentum, kinetic, w4, count, s2, s4, w2s2);
        assert_eq!(wgsl_layout(&sample, "CellSample"), layer, "CellSample");
        let traj = rust_layout!(TrajSums; sums, collisions, raises, bad_cell);
        assert_eq!(wgsl_layout(&sample, "TrajSums"), traj, "TrajSums");
        let part = rust_layout!(BinPart; phase, first, end);
        assert_eq!(wgsl_layout(&validate(Stage::Bin).unwrap(), "BinPart"), part, "BinPart");
    }
}
