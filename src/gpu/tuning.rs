//! Kernel variants that change the GPU engine's speed, not its particles.
//!
//! Which variant is fastest depends on the card (workgroup-memory latency,
//! barrier cost, occupancy), so they are chosen at run time, by environment
//! variables, for `granwgpu bench` and `scripts/gpu-check.sh` to compare on
//! real hardware. Every variant gives the same particles in the same order:
//! `tests/gpu.rs` holds each to the CPU engine. One changes the rounding of
//! what is read back, not the particles: `GRANWGPU_SAMPLE_REDUCE`, whose
//! per-trajectory sums agree with the default's within f32 round-off.
//!
//! - `GRANWGPU_BIN_SCATTER` = `serial` (default) | `run` | `sorted` | `scan`: how `bin`
//!   ranks the particles of a chunk within their cells (the WGSL pipeline
//!   constant `SCATTER` in `shaders/bin.wgsl`, which describes each).
//! - `GRANWGPU_ZERO_WORKGROUP_MEMORY` = `1` (default) | `0`: whether wgpu
//!   zero-fills workgroup memory when each workgroup starts, as WebGPU
//!   requires. Every kernel writes its workgroup memory before it reads it, so
//!   `0` only skips work (collide starts ~10⁵ workgroups per step of the
//!   paper's scene with 1000 trajectories, each with 9 KiB of workgroup memory).
//! - `GRANWGPU_PHILOX` = `limbs` (default) | `int64`: how the Philox
//!   rounds form their 32 × 32 → 64-bit products: from 16-bit limbs (four
//!   multiplies and the carries, in any WGSL) or by one 64-bit multiply (the
//!   adapter's shader-int64 feature, which `granwgpu devices` lists; asked
//!   for without it, the engine refuses to start and says so). The same
//!   words either way, so the same results bit for bit.
//! - `GRANWGPU_FUSE_STREAM` = `0` (default) | `1`: whether a step's stream
//!   runs inside its bin (slabs of smooth spheres, steps without kicks):
//!   bin's count and scatter each apply the flight to the particle they
//!   read (`shaders/shared/flight.wgsl`, the stream kernel's own code), so
//!   the stream pass, 32 bytes a particle-step of the traffic model's ~120,
//!   and its dispatch are gone, for some arithmetic done twice.
//! - `GRANWGPU_STREAM_IN_COLLIDE` = `0` (default) | `1`: whether a
//!   step's collide also applies the next step's flight to the particles
//!   it writes back and counts them into the next bin's cells, where that
//!   stream comes right after it (slabs of smooth spheres; the two steps in
//!   one submission of one advance, no recentre or sample between, no
//!   kicks in that stream). That bin then only scans the counts and
//!   scatters: the stream pass and bin's count pass (its 16-byte read) are
//!   gone, and the step moves 64 bytes a particle-step with
//!   `GRANWGPU_BIN_OLD_CELL=offsets` (`STREAM_NEXT` in
//!   `shaders/collide.wgsl`). The other steps stream as the variables
//!   above say (a stream pass, or fused into bin).
//! - `GRANWGPU_COLLIDE_LOCAL` = `512` (default) | `256` | `128`: the most
//!   particles of a cell whose velocities collide holds in workgroup memory
//!   (a larger cell is updated in storage, slower but the same): 9 KiB of
//!   workgroup memory per smooth workgroup at 512, 5 at 256, 3 at 128, so
//!   more workgroups resident on a GPU where memory limits them (the paper
//!   scene's cells hold 100 on average).
//! - `GRANWGPU_COLLIDE_CELLS` = `1` (default) | `2` | `4`: cells per
//!   collide workgroup, each with its own 32 invocations and its slice of
//!   the workgroup memory (so that many times the memory: with
//!   `GRANWGPU_COLLIDE_LOCAL=128`, 2 cells take 6 KiB). A GPU that caps
//!   resident workgroups per multiprocessor (32 on an H100) holds only 32 ×
//!   32 invocations of one-cell workgroups, half its threads.
//! - `GRANWGPU_BIN_OLD_CELL` = `index` (default) | `offsets`: how `bin`'s
//!   count knows each particle's old cell, for the count of multi-cell
//!   moves: from a per-particle cell index that the scatter stores (4
//!   bytes written, 4 read, per particle-step), or from the last bin's
//!   offsets, which the count reads before the scan overwrites them (a
//!   short walk over the cached offsets, bisection beyond 8 cells), with no
//!   index stored: the traffic model's bytes less by 8, the buffer's 4 bytes
//!   a particle gone (`OLD_FROM_OFFSETS` in `shaders/bin.wgsl`).
//! - `GRANWGPU_COLLIDE_LANES` = `0` (default) | `1`: whether collide's
//!   32 invocations decide their candidates' accept/reject from the round's
//!   starting velocities and collide the disjoint accepted pairs at once,
//!   with invocation 0 redoing in order only the candidates that an earlier
//!   one may have changed (`LANES` in `shaders/collide.wgsl`, whose header
//!   says which and why the numbers stay the same); cells beyond
//!   `GRANWGPU_COLLIDE_LOCAL` stay serial. Four barriers per round of 32
//!   candidates instead of two.
//! - `GRANWGPU_SAMPLE_REDUCE` = `0` (default) | `1`: whether a sample
//!   that needs no per-cell sums (no profiles, modes or grid observables)
//!   is added up per trajectory on the device (`REDUCE` in
//!   `shaders/sample.wgsl`, compensated f32 sums as exact as the host's
//!   f64 ones), so that T records come back instead of T M cells' sums
//!   and tallies. The sums round differently from the cells' f32 sums
//!   added in f64 (both within f32 round-off of the exact sums), so not
//!   bit for bit the default.
//! - `GRANWGPU_OVERLAP_SAMPLE` = `1` (default) | `0`: whether a run's
//!   next interval is submitted before the host waits for a sample's
//!   numbers ([`crate::engine::Engine::sample_then_advance`]), so that the
//!   device computes while the host reads and adds up the sample; `0`
//!   waits for the sample first, as every interval did before (the same
//!   commands in the same order either way: for the device run to measure
//!   the gap it closes).
//! - `GRANWGPU_SHADER_CHECKS` = `1` (default) | `0`: whether wgpu adds its
//!   runtime checks to the kernels (bounds checks where the driver has none,
//!   loop bounding, guarded integer division). `0` trusts the kernels: every
//!   index they form is within its buffer (the parity tests run with the
//!   checks on, where an out-of-range access would be clamped and show as a
//!   difference), every loop ends (bounded by N, M or the candidate budget),
//!   and every divisor is a cell count of at least 1. A bet on speed, for
//!   the device run to measure.

/// How `bin` ranks the particles of a chunk within their cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BinScatter {
    /// Invocation 0 walks the chunk; a workgroup-memory cursor load and store per particle.
    #[default]
    Serial,
    /// The same walk with the cursor of a run of equal cells in a register.
    Run,
    /// A bitonic sort of (cell, index) keys by all invocations, then ranks by binary search.
    Sorted,
    /// A prefix sum of packed one-hot cell classes by all invocations (chunks within 12 cells).
    Scan,
}

impl BinScatter {
    pub const ALL: [BinScatter; 4] = [BinScatter::Serial, BinScatter::Run, BinScatter::Sorted, BinScatter::Scan];

    pub fn name(self) -> &'static str {
        match self {
            BinScatter::Serial => "serial",
            BinScatter::Run => "run",
            BinScatter::Sorted => "sorted",
            BinScatter::Scan => "scan",
        }
    }

    /// The value of the WGSL constant `SCATTER`.
    pub fn constant(self) -> f64 {
        match self {
            BinScatter::Serial => 0.0,
            BinScatter::Run => 1.0,
            BinScatter::Sorted => 2.0,
            BinScatter::Scan => 3.0,
        }
    }
}

/// How the Philox rounds multiply (`shaders/shared/mulhilo*.wgsl`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PhiloxMultiply {
    /// 16-bit limbs: four 32-bit multiplies and the carries.
    #[default]
    Limbs,
    /// One 64-bit multiply (needs the adapter's shader-int64 feature).
    Int64,
}

impl PhiloxMultiply {
    pub const ALL: [PhiloxMultiply; 2] = [PhiloxMultiply::Limbs, PhiloxMultiply::Int64];

    pub fn name(self) -> &'static str {
        match self {
            PhiloxMultiply::Limbs => "limbs",
            PhiloxMultiply::Int64 => "int64",
        }
    }
}

/// The GPU engine's kernel variants (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GpuTuning {
    /// Default [`BinScatter::Serial`]; `GRANWGPU_BIN_SCATTER`.
    pub bin_scatter: BinScatter,
    /// Default true; `GRANWGPU_ZERO_WORKGROUP_MEMORY`.
    pub zero_workgroup_memory: bool,
    /// Default true; `GRANWGPU_SHADER_CHECKS`.
    pub shader_checks: bool,
    /// Default [`PhiloxMultiply::Limbs`]; `GRANWGPU_PHILOX`.
    pub philox: PhiloxMultiply,
    /// Default false; `GRANWGPU_FUSE_STREAM`.
    pub fuse_stream: bool,
    /// Default false; `GRANWGPU_STREAM_IN_COLLIDE`.
    pub stream_in_collide: bool,
    /// Default 512; `GRANWGPU_COLLIDE_LOCAL` (one of [`COLLIDE_LOCAL`]).
    pub collide_local: u32,
    /// Default 1; `GRANWGPU_COLLIDE_CELLS` (one of [`COLLIDE_CELLS`]).
    pub collide_cells: u32,
    /// Default false (a stored index); `GRANWGPU_BIN_OLD_CELL=offsets`.
    pub old_cell_from_offsets: bool,
    /// Default false; `GRANWGPU_COLLIDE_LANES`.
    pub collide_lanes: bool,
    /// Default false; `GRANWGPU_SAMPLE_REDUCE`.
    pub reduce_sample: bool,
    /// Default true; `GRANWGPU_OVERLAP_SAMPLE`.
    pub overlap_sample: bool,
}

/// The values `GRANWGPU_COLLIDE_CELLS` may take.
pub const COLLIDE_CELLS: [u32; 3] = [1, 2, 4];

/// The values `GRANWGPU_COLLIDE_LOCAL` may take.
pub const COLLIDE_LOCAL: [u32; 3] = [512, 256, 128];

impl Default for GpuTuning {
    fn default() -> Self {
        GpuTuning {
            bin_scatter: BinScatter::Serial,
            zero_workgroup_memory: true,
            shader_checks: true,
            philox: PhiloxMultiply::Limbs,
            fuse_stream: false,
            stream_in_collide: false,
            collide_local: 512,
            collide_cells: 1,
            old_cell_from_offsets: false,
            collide_lanes: false,
            reduce_sample: false,
            overlap_sample: true,
        }
    }
}

impl GpuTuning {
    /// The variants the environment asks for; an unknown value is an error
    /// that lists the valid ones.
    pub fn from_env() -> anyhow::Result<Self> {
        Self::from_lookup(env_variant)
    }

    /// The variants of a run: the scene's `[gpu]` table
    /// (`execution.gpu_variants`), each overridden by its environment
    /// variable where that is set, over the defaults.
    pub fn from_setup(setup: &crate::scene::Setup) -> anyhow::Result<Self> {
        let scene = &setup.execution.gpu_variants;
        Self::from_lookup(|key| env_variant(key).or_else(|| scene.get(key).map(|v| (format!("gpu.{key}"), v.clone()))))
    }

    /// The variants from `get(key)` = (the name to report, the value), for
    /// each key of [`crate::scene::GPU_VARIANTS`]; `None`: the default.
    pub fn from_lookup(get: impl Fn(&'static str) -> Option<(String, String)>) -> anyhow::Result<Self> {
        let mut t = GpuTuning::default();
        let flag = |key: &'static str, default: bool| match get(key) {
            Some((name, v)) => switch(&name, Some(&v), default),
            None => Ok(default),
        };
        let size = |key: &'static str, values: &[u32]| match get(key) {
            Some((name, v)) => one_of(&name, Some(&v), values),
            None => Ok(values[0]),
        };
        if let Some((name, v)) = get("bin_scatter") {
            t.bin_scatter = bin_scatter(&name, Some(&v))?;
        }
        t.zero_workgroup_memory = flag("zero_workgroup_memory", true)?;
        t.shader_checks = flag("shader_checks", true)?;
        if let Some((name, v)) = get("philox") {
            t.philox = philox_named(&name, Some(&v))?;
        }
        t.fuse_stream = flag("fuse_stream", false)?;
        t.stream_in_collide = flag("stream_in_collide", false)?;
        t.collide_local = size("collide_local", &COLLIDE_LOCAL)?;
        t.collide_cells = size("collide_cells", &COLLIDE_CELLS)?;
        if let Some((name, v)) = get("bin_old_cell") {
            t.old_cell_from_offsets = old_cell_named(&name, Some(&v))?;
        }
        t.collide_lanes = flag("collide_lanes", false)?;
        t.reduce_sample = flag("sample_reduce", false)?;
        t.overlap_sample = flag("overlap_sample", true)?;
        Ok(t)
    }

    /// [`Self::from_env`] on given values of the first two variables (`None`: unset).
    pub fn from_vars(bin_scatter: Option<&str>, zero: Option<&str>) -> anyhow::Result<Self> {
        let values = [("bin_scatter", bin_scatter), ("zero_workgroup_memory", zero)];
        Self::from_lookup(|key| {
            let v = values.iter().find(|(k, _)| *k == key).and_then(|(_, v)| *v)?;
            Some((env_name(key), v.to_string()))
        })
    }

    /// A note for the engine's name, `None` for the defaults.
    pub fn describe(&self) -> Option<String> {
        let mut parts = Vec::new();
        if self.bin_scatter != BinScatter::Serial {
            parts.push(format!("bin scatter {}", self.bin_scatter.name()));
        }
        if !self.zero_workgroup_memory {
            parts.push("workgroup memory not zero-filled".to_string());
        }
        if !self.shader_checks {
            parts.push("shader runtime checks off".to_string());
        }
        if self.philox != PhiloxMultiply::Limbs {
            parts.push(format!("philox {}", self.philox.name()));
        }
        if self.fuse_stream {
            parts.push("stream fused into bin".to_string());
        }
        if self.stream_in_collide {
            parts.push("next stream and count in collide".to_string());
        }
        if self.collide_local != 512 {
            parts.push(format!("collide local {}", self.collide_local));
        }
        if self.collide_cells != 1 {
            parts.push(format!("collide cells {}", self.collide_cells));
        }
        if self.old_cell_from_offsets {
            parts.push("bin old cell from offsets".to_string());
        }
        if self.collide_lanes {
            parts.push("collide lanes decide".to_string());
        }
        if self.reduce_sample {
            parts.push("sample reduced on the device".to_string());
        }
        if !self.overlap_sample {
            parts.push("sample not overlapped".to_string());
        }
        (!parts.is_empty()).then(|| parts.join(", "))
    }
}

/// The environment variable of a variant: `GRANWGPU_` and its key in capitals.
pub fn env_name(key: &str) -> String {
    format!("GRANWGPU_{}", key.to_uppercase())
}

/// A variant's environment variable, where it is set and not empty: (its name, its value).
fn env_variant(key: &'static str) -> Option<(String, String)> {
    let name = env_name(key);
    std::env::var(&name).ok().filter(|v| !v.trim().is_empty()).map(|v| (name, v))
}

/// `bin_scatter` (unset or empty: serial, the default).
fn bin_scatter(name: &str, value: Option<&str>) -> anyhow::Result<BinScatter> {
    match value.map(str::trim).filter(|v| !v.is_empty()) {
        None => Ok(BinScatter::default()),
        Some(v) => BinScatter::ALL
            .into_iter()
            .find(|b| b.name() == v)
            .ok_or_else(|| anyhow::anyhow!("{name}={v:?} is not a bin variant: use serial, run, sorted or scan")),
    }
}

/// The Philox variant named `name` (unset or empty: limbs, the default).
fn philox_named(name: &str, value: Option<&str>) -> anyhow::Result<PhiloxMultiply> {
    match value.map(str::trim).filter(|v| !v.is_empty()) {
        None => Ok(PhiloxMultiply::default()),
        Some(v) => PhiloxMultiply::ALL
            .into_iter()
            .find(|p| p.name() == v)
            .ok_or_else(|| anyhow::anyhow!("{name}={v:?} is not a Philox variant: use limbs or int64")),
    }
}

/// Whether the old cell comes from the offsets (unset or empty: index, the default).
fn old_cell_named(name: &str, value: Option<&str>) -> anyhow::Result<bool> {
    match value.map(str::trim).filter(|v| !v.is_empty()) {
        None | Some("index") => Ok(false),
        Some("offsets") => Ok(true),
        Some(v) => anyhow::bail!("{name}={v:?} is not a bin variant: use index (the default) or offsets"),
    }
}

/// A variable that takes one of `values` (unset or empty: the first, the default).
fn one_of(name: &str, value: Option<&str>, values: &[u32]) -> anyhow::Result<u32> {
    match value.map(str::trim).filter(|v| !v.is_empty()) {
        None => Ok(values[0]),
        Some(v) => v.parse().ok().filter(|n| values.contains(n)).ok_or_else(|| {
            let list: Vec<String> = values.iter().map(|n| n.to_string()).collect();
            anyhow::anyhow!(
                "{name}={v:?} is not a collide variant: use {} (the default), {}",
                list[0],
                list[1..].join(", ")
            )
        }),
    }
}

/// A 1/0 variable (unset or empty: `default`).
fn switch(name: &str, value: Option<&str>, default: bool) -> anyhow::Result<bool> {
    match value.map(str::trim).filter(|v| !v.is_empty()) {
        None => Ok(default),
        Some("1") | Some("true") => Ok(true),
        Some("0") | Some("false") => Ok(false),
        Some(v) if default => anyhow::bail!("{name}={v:?}: use 1 (the default) or 0"),
        Some(v) => anyhow::bail!("{name}={v:?}: use 0 (the default) or 1"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lookup asks for exactly the scene's variant names, and what it
    /// gives is applied (the scene's `[gpu]` and the environment share it).
    #[test]
    fn the_lookup_reads_every_scene_variant() {
        let asked = std::cell::RefCell::new(Vec::new());
        let t = GpuTuning::from_lookup(|key| {
            asked.borrow_mut().push(key);
            match key {
                "fuse_stream" => Some(("gpu.fuse_stream".into(), "1".into())),
                "collide_cells" => Some(("gpu.collide_cells".into(), "2".into())),
                "bin_scatter" => Some(("gpu.bin_scatter".into(), "scan".into())),
                _ => None,
            }
        })
        .unwrap();
        assert_eq!(
            t,
            GpuTuning { fuse_stream: true, collide_cells: 2, bin_scatter: BinScatter::Scan, ..GpuTuning::default() }
        );
        let mut asked = asked.into_inner();
        asked.sort();
        let mut names = crate::scene::GPU_VARIANTS.to_vec();
        names.sort();
        assert_eq!(asked, names);
        let e = GpuTuning::from_lookup(|k| (k == "philox").then(|| ("gpu.philox".into(), "u64".into()))).unwrap_err();
        assert!(e.to_string().contains("gpu.philox=\"u64\""), "{e}");
    }

    #[test]
    fn tuning_from_the_environment_and_its_errors() {
        assert_eq!(GpuTuning::from_vars(None, None).unwrap(), GpuTuning::default());
        assert_eq!(GpuTuning::default().describe(), None);
        let t = GpuTuning::from_vars(Some("sorted"), Some("0")).unwrap();
        assert_eq!(
            t,
            GpuTuning { bin_scatter: BinScatter::Sorted, zero_workgroup_memory: false, ..GpuTuning::default() }
        );
        assert_eq!(t.describe().unwrap(), "bin scatter sorted, workgroup memory not zero-filled");
        assert_eq!(GpuTuning::from_vars(Some(" run "), Some("")).unwrap().bin_scatter, BinScatter::Run);
        let e = GpuTuning::from_vars(Some("bitonic"), None).unwrap_err().to_string();
        assert!(e.contains("GRANWGPU_BIN_SCATTER") && e.contains("serial, run, sorted or scan"), "{e}");
        let e = GpuTuning::from_vars(None, Some("yes")).unwrap_err().to_string();
        assert!(e.contains("GRANWGPU_ZERO_WORKGROUP_MEMORY"), "{e}");
        assert!(!switch("GRANWGPU_SHADER_CHECKS", Some("0"), true).unwrap());
        let e = switch("GRANWGPU_SHADER_CHECKS", Some("off"), true).unwrap_err().to_string();
        assert!(e.contains("GRANWGPU_SHADER_CHECKS=\"off\""), "{e}");
        let off = GpuTuning { shader_checks: false, ..GpuTuning::default() };
        assert_eq!(off.describe().unwrap(), "shader runtime checks off");
        assert_eq!(philox_named("GRANWGPU_PHILOX", Some(" int64")).unwrap(), PhiloxMultiply::Int64);
        assert_eq!(philox_named("GRANWGPU_PHILOX", Some("")).unwrap(), PhiloxMultiply::Limbs);
        let e = philox_named("GRANWGPU_PHILOX", Some("u64")).unwrap_err().to_string();
        assert!(e.contains("GRANWGPU_PHILOX=\"u64\"") && e.contains("limbs or int64"), "{e}");
        let i = GpuTuning { philox: PhiloxMultiply::Int64, ..GpuTuning::default() };
        assert_eq!(i.describe().unwrap(), "philox int64");
        assert!(switch("GRANWGPU_FUSE_STREAM", Some("1"), false).unwrap());
        assert!(!switch("GRANWGPU_FUSE_STREAM", None, false).unwrap());
        let e = switch("GRANWGPU_FUSE_STREAM", Some("yes"), false).unwrap_err().to_string();
        assert!(e.contains("GRANWGPU_FUSE_STREAM=\"yes\"") && e.contains("0 (the default) or 1"), "{e}");
        let f = GpuTuning { fuse_stream: true, ..GpuTuning::default() };
        assert_eq!(f.describe().unwrap(), "stream fused into bin");
        let n = GpuTuning { stream_in_collide: true, ..f };
        assert_eq!(n.describe().unwrap(), "stream fused into bin, next stream and count in collide");
        assert_eq!(one_of("GRANWGPU_COLLIDE_LOCAL", Some("256"), &COLLIDE_LOCAL).unwrap(), 256);
        assert_eq!(one_of("GRANWGPU_COLLIDE_LOCAL", None, &COLLIDE_LOCAL).unwrap(), 512);
        let e = one_of("GRANWGPU_COLLIDE_LOCAL", Some("300"), &COLLIDE_LOCAL).unwrap_err().to_string();
        assert!(e.contains("GRANWGPU_COLLIDE_LOCAL=\"300\"") && e.contains("512 (the default), 256, 128"), "{e}");
        let e = one_of("GRANWGPU_COLLIDE_CELLS", Some("3"), &COLLIDE_CELLS).unwrap_err().to_string();
        assert!(e.contains("GRANWGPU_COLLIDE_CELLS=\"3\"") && e.contains("1 (the default), 2, 4"), "{e}");
        assert_eq!(one_of("GRANWGPU_COLLIDE_CELLS", Some("2"), &COLLIDE_CELLS).unwrap(), 2);
        let c2 = GpuTuning { collide_cells: 2, ..GpuTuning::default() };
        assert_eq!(c2.describe().unwrap(), "collide cells 2");
        let c = GpuTuning { collide_local: 128, ..GpuTuning::default() };
        assert_eq!(c.describe().unwrap(), "collide local 128");
        let o = GpuTuning { overlap_sample: false, ..GpuTuning::default() };
        assert_eq!(o.describe().unwrap(), "sample not overlapped");
        let l = GpuTuning { collide_lanes: true, ..GpuTuning::default() };
        assert_eq!(l.describe().unwrap(), "collide lanes decide");
        assert!(
            old_cell_named("GRANWGPU_BIN_OLD_CELL", Some(" offsets")).unwrap()
                && !old_cell_named("GRANWGPU_BIN_OLD_CELL", None).unwrap()
                && !old_cell_named("GRANWGPU_BIN_OLD_CELL", Some("index")).unwrap()
        );
        let e = old_cell_named("GRANWGPU_BIN_OLD_CELL", Some("bisect")).unwrap_err().to_string();
        assert!(e.contains("GRANWGPU_BIN_OLD_CELL=\"bisect\"") && e.contains("index (the default) or offsets"), "{e}");
        let o = GpuTuning { old_cell_from_offsets: true, ..GpuTuning::default() };
        assert_eq!(o.describe().unwrap(), "bin old cell from offsets");
        let r = GpuTuning { reduce_sample: true, ..GpuTuning::default() };
        assert_eq!(r.describe().unwrap(), "sample reduced on the device");
    }
}
