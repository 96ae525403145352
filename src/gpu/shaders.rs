//! WGSL sources, one file per stage, each prefixed with the shared pieces it
//! uses (WGSL has no include). Validated offline with naga in the tests below.

use crate::plan::Stage;

const PARAMS: &str = include_str!("../../shaders/shared/params.wgsl");
const RNG: &str = include_str!("../../shaders/shared/rng.wgsl");

/// The kernels: stage, entry point (= stage name), source file contents.
pub const KERNELS: [(Stage, &str); 5] = [
    (Stage::Stream, include_str!("../../shaders/stream.wgsl")),
    (Stage::Bin, include_str!("../../shaders/bin.wgsl")),
    (Stage::Collide, include_str!("../../shaders/collide.wgsl")),
    (Stage::Recentre, include_str!("../../shaders/recentre.wgsl")),
    (Stage::Sample, include_str!("../../shaders/sample.wgsl")),
];

/// The complete WGSL module of a stage.
pub fn source(stage: Stage) -> String {
    let body = KERNELS.iter().find(|(s, _)| *s == stage).unwrap().1;
    let mut src = String::from(PARAMS);
    if body.contains("rng_block") {
        src.push_str(RNG);
    }
    src.push_str(body);
    src
}

/// Parses and validates a module with naga; the error names the stage.
pub fn validate(stage: Stage) -> Result<naga::Module, String> {
    let src = source(stage);
    let module =
        naga::front::wgsl::parse_str(&src).map_err(|e| format!("{}.wgsl: {}", stage.name(), e.emit_to_string(&src)))?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
        .validate(&module)
        .map_err(|e| format!("{}.wgsl: {}", stage.name(), e.emit_to_string(&src)))?;
    Ok(module)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shader_validates_with_naga() {
        for (stage, _) in KERNELS {
            let module = validate(stage).unwrap_or_else(|e| panic!("{e}"));
            assert!(
                module.entry_points.iter().any(|e| e.name == stage.name()),
                "{}.wgsl has no entry point `{}`",
                stage.name(),
                stage.name()
            );
        }
    }
}
