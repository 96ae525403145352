//! The GPU engine's buffers and, per stage, its binding table: one list of
//! (binding number, access, buffer) that makes both the bind-group layout
//! and the bind groups, and that a test holds to the `@group(0)
//! @binding(n)` declarations of each WGSL kernel as naga reads them.

use super::params::{
    BIN_ALL, BIN_CHUNKS, BIN_COUNT, BIN_SCAN, BIN_SCATTER, BinPart, CellSample, RunParams, StepParams, TrajSums,
};
use crate::plan::Stage;
use crate::scene::Setup;

/// Steps encoded per submission (slots of the step-parameter buffer).
pub const STEPS_PER_SUBMIT: usize = 64;
/// Stride of the step-parameter slots (the dynamic-offset alignment).
pub const SLOT: u64 = 256;

/// How a kernel sees a binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Uniform,
    /// A uniform bound at a per-step dynamic offset (one [`SLOT`] per step).
    UniformDynamic,
    Read,
    ReadWrite,
}

/// Which buffer a binding holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Res {
    /// [`RunParams`].
    Run,
    /// [`StepParams`] slots.
    Step,
    /// [`BinPart`] slots, one per dispatch of the bin stage.
    BinParts,
    /// The current particle buffer (the one the last bin stage wrote).
    Particles,
    /// The other particle buffer (what the bin stage writes).
    ParticlesOut,
    /// The current spin buffer (rough spheres; a 16-byte stand-in when smooth).
    Spins,
    /// The other spin buffer (what the bin stage writes).
    SpinsOut,
    /// The current (y, z) buffer (a box; a 16-byte stand-in otherwise).
    Yz,
    /// The other (y, z) buffer (what the bin stage writes).
    YzOut,
    /// The bin stage's global cursors (more cells than workgroup memory
    /// holds), which also take the counts a collide makes for the next bin
    /// (`GRANWGPU_STREAM_IN_COLLIDE`); a 16-byte stand-in otherwise.
    Cursors,
    Offsets,
    CellIndex,
    Jumps,
    Gmax,
    Remainder,
    Collisions,
    Loss,
    Raises,
    Samples,
    /// T [`TrajSums`] (the sample kernel's variant `REDUCE`).
    Reduced,
    /// A mixture's current species indices, one u32 per particle (a
    /// 16-byte stand-in for one component).
    Kinds,
    /// The other species buffer (what the bin stage writes).
    KindsOut,
    /// A mixture's species table ([`super::params::RunParams::species`]).
    SpeciesTable,
    /// A mixture's per-cell tallies: K K pair-class collisions, then K
    /// energy changes (f32 bits), per (trajectory, cell).
    SpeciesTally,
    /// A sheared gas's per-cell sums Σ w_a w_b (xx, yy, zz, xy, xz, yz),
    /// per (trajectory, cell); a 16-byte stand-in otherwise.
    Stress,
}

/// The binding table of a stage: (binding, access, buffer), group 0.
pub fn bindings(stage: Stage) -> &'static [(u32, Access, Res)] {
    use Access::*;
    match stage {
        Stage::Stream => &[
            (0, Uniform, Res::Run),
            (1, UniformDynamic, Res::Step),
            (2, ReadWrite, Res::Particles),
            (3, ReadWrite, Res::Spins),
            (4, ReadWrite, Res::Yz),
            (5, Read, Res::Kinds),
            (6, Read, Res::SpeciesTable),
        ],
        Stage::Bin => &[
            (0, Uniform, Res::Run),
            (1, UniformDynamic, Res::Step),
            (2, Read, Res::Particles),
            (3, ReadWrite, Res::ParticlesOut),
            (4, ReadWrite, Res::Offsets),
            (5, ReadWrite, Res::CellIndex),
            (6, ReadWrite, Res::Jumps),
            (7, Read, Res::Spins),
            (8, ReadWrite, Res::SpinsOut),
            (9, Read, Res::Yz),
            (10, ReadWrite, Res::YzOut),
            (11, ReadWrite, Res::Cursors),
            (12, UniformDynamic, Res::BinParts),
            (13, Read, Res::Kinds),
            (14, ReadWrite, Res::KindsOut),
        ],
        Stage::Collide => &[
            (0, Uniform, Res::Run),
            (1, UniformDynamic, Res::Step),
            (2, ReadWrite, Res::Particles),
            (3, Read, Res::Offsets),
            (4, ReadWrite, Res::Gmax),
            (5, ReadWrite, Res::Remainder),
            (6, ReadWrite, Res::Collisions),
            (7, ReadWrite, Res::Loss),
            (8, ReadWrite, Res::Raises),
            (9, ReadWrite, Res::Spins),
            (10, ReadWrite, Res::Cursors),
            (11, ReadWrite, Res::Jumps),
            (12, Read, Res::Kinds),
            (13, Read, Res::SpeciesTable),
            (14, ReadWrite, Res::SpeciesTally),
        ],
        Stage::Recentre => &[
            (0, Uniform, Res::Run),
            (2, ReadWrite, Res::Particles),
            (3, Read, Res::Kinds),
            (4, Read, Res::SpeciesTable),
        ],
        Stage::Sample => &[
            (0, Uniform, Res::Run),
            (2, Read, Res::Particles),
            (3, Read, Res::Offsets),
            (4, ReadWrite, Res::Samples),
            (5, Read, Res::Spins),
            (6, ReadWrite, Res::Reduced),
            (7, Read, Res::Collisions),
            (8, Read, Res::Loss),
            (9, Read, Res::Raises),
            (10, Read, Res::Kinds),
            (11, ReadWrite, Res::Stress),
        ],
    }
}

/// The dispatches of the bin stage: one [`BIN_ALL`] where the cursors fit
/// workgroup memory (at most MAX_CELLS cells and BIN_CHUNKS chunks of 256
/// particles); otherwise counts of BIN_CHUNKS chunks each, the scan, and
/// scatters of BIN_CHUNKS chunks each, in order.
pub fn bin_parts(s: &Setup) -> Vec<BinPart> {
    let part = |phase, first, end| BinPart { phase, first, end, _pad: 0 };
    if !Buffers::global_cursors(s) {
        return vec![part(BIN_ALL, 0, 0)];
    }
    let chunks = s.physics.particles.div_ceil(256);
    let ranges: Vec<(u32, u32)> =
        (0..chunks.div_ceil(BIN_CHUNKS)).map(|r| (r * BIN_CHUNKS, ((r + 1) * BIN_CHUNKS).min(chunks))).collect();
    let mut parts: Vec<BinPart> = ranges.iter().map(|&(a, b)| part(BIN_COUNT, a, b)).collect();
    parts.push(part(BIN_SCAN, 0, 0));
    parts.extend(ranges.iter().map(|&(a, b)| part(BIN_SCATTER, a, b)));
    parts
}

/// What a sample reads back, in order, with the bytes of each: the cell
/// sums (per species for a mixture), the collisions, the losses
/// (translational, then rotational for rough spheres), the g_max raises,
/// the multi-cell jumps and a mixture's species tallies; or, where the
/// sample kernel reduces (`reduce`), the per-trajectory sums and the jumps;
/// then, where the scene asks for the velocity marginals, the particles.
pub fn sample_reads(s: &Setup, reduce: bool) -> Vec<(Res, u64)> {
    let mut reads = counter_reads(s, reduce);
    if s.observation.velocity_pdf {
        let (n, t) = (s.physics.particles as u64, s.execution.trajectories as u64);
        reads.push((Res::Particles, t * n * 16));
    }
    reads
}

/// [`sample_reads`] but the particles.
fn counter_reads(s: &Setup, reduce: bool) -> Vec<(Res, u64)> {
    let (m, t) = (s.domain.cells() as u64, s.execution.trajectories as u64);
    let losses = if s.physics.roughness.is_some() { 2 } else { 1 };
    if reduce {
        return vec![(Res::Reduced, t * size_of::<TrajSums>() as u64), (Res::Jumps, t * 4)];
    }
    let mut reads = vec![
        (Res::Samples, Buffers::sample_bytes(s)),
        (Res::Collisions, t * m * 4),
        (Res::Loss, losses * t * m * 4),
        (Res::Raises, t * m * 4),
        (Res::Jumps, t * 4),
    ];
    if s.physics.mixture.is_some() {
        reads.push((Res::SpeciesTally, Buffers::species_tally_bytes(s)));
    }
    if s.physics.shear.is_some() {
        reads.push((Res::Stress, Buffers::stress_bytes(s)));
    }
    reads
}

/// A mixture's K (1 for one component): the cell samples per cell.
fn species_count(s: &Setup) -> u64 {
    s.physics.mixture.as_ref().map_or(1, |m| m.len() as u64)
}

/// Words of a mixture's tallies per (trajectory, cell): K K + K.
pub fn species_tally_words(k: u64) -> u64 {
    k * k + k
}

/// The most storage buffers one stage binds (the bin stage's).
pub fn storage_bindings_needed() -> u32 {
    Stage::ALL
        .iter()
        .map(|&s| bindings(s).iter().filter(|b| matches!(b.1, Access::Read | Access::ReadWrite)).count() as u32)
        .max()
        .unwrap_or(0)
}

/// The device buffers of a batch of T trajectories of N particles in M cells.
pub struct Buffers {
    pub run: wgpu::Buffer,
    pub step: wgpu::Buffer,
    /// The bin stage's parts ([`bin_parts`]), one [`SLOT`] each.
    pub bin_parts: wgpu::Buffer,
    /// Two particle buffers, one `vec4<f32>` (x, w) per particle: the bin
    /// stage reads one and writes the other.
    pub particles: [wgpu::Buffer; 2],
    /// Two spin buffers, one `vec4<f32>` (s, 0) per particle, swapped with
    /// the particle buffers (rough spheres; 16 bytes each when smooth).
    pub spins: [wgpu::Buffer; 2],
    /// Two (y, z) buffers of a box, one `vec2<f32>` per particle, swapped
    /// with the particle buffers (16 bytes each for other domains).
    pub yz: [wgpu::Buffer; 2],
    /// T M bin cursors in global memory when the bin stage runs in parts
    /// ([`Buffers::global_cursors`]) or a collide counts the next bin's
    /// cells (`counts`; 16 bytes otherwise).
    pub cursors: wgpu::Buffer,
    /// T (M + 1) cell offsets.
    pub offsets: wgpu::Buffer,
    /// T N cell indices in the current order (a stand-in where bin finds
    /// the old cells from the offsets).
    pub cell_index: wgpu::Buffer,
    /// T multi-cell crossing counts.
    pub jumps: wgpu::Buffer,
    /// T M each: g_max, candidate remainder, collisions, energy lost, g_max
    /// raises; for rough spheres the energy lost is 2 T M long, the
    /// translational loss then the rotational one.
    pub gmax: wgpu::Buffer,
    pub remainder: wgpu::Buffer,
    pub collisions: wgpu::Buffer,
    pub loss: wgpu::Buffer,
    pub raises: wgpu::Buffer,
    /// T M [`CellSample`]s.
    pub samples: wgpu::Buffer,
    /// T [`TrajSums`].
    pub reduced: wgpu::Buffer,
    /// A mixture's species indices, swapped with the particle buffers
    /// (16 bytes each for one component).
    pub kinds: [wgpu::Buffer; 2],
    /// A mixture's species table (16 bytes for one component).
    pub species_table: wgpu::Buffer,
    /// T M (K K + K) species tallies (16 bytes for one component).
    pub species_tally: wgpu::Buffer,
    /// T M × 6 stress sums of a sheared gas (16 bytes otherwise).
    pub stress: wgpu::Buffer,
}

impl Buffers {
    /// The bytes of all the buffers.
    pub fn bytes(&self) -> u64 {
        let b = self;
        [
            &b.run,
            &b.step,
            &b.bin_parts,
            &b.offsets,
            &b.cell_index,
            &b.jumps,
            &b.gmax,
            &b.remainder,
            &b.collisions,
            &b.loss,
        ]
        .into_iter()
        .chain([&b.raises, &b.samples, &b.reduced, &b.species_table, &b.species_tally, &b.stress])
        .chain(&b.kinds)
        .chain(&b.particles)
        .chain(&b.spins)
        .chain(&b.yz)
        .chain([&b.cursors])
        .map(|x| x.size())
        .sum()
    }
}

fn storage(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size.max(16),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

fn uniform(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl Buffers {
    /// Bytes of one particle buffer.
    pub fn particle_bytes(s: &Setup) -> u64 {
        s.execution.trajectories as u64 * s.physics.particles as u64 * 16
    }

    /// Bytes of one species buffer (0 for one component).
    pub fn kind_bytes(s: &Setup) -> u64 {
        if s.physics.mixture.is_some() { s.execution.trajectories as u64 * s.physics.particles as u64 * 4 } else { 0 }
    }

    /// Bytes of the cell samples: T M [`CellSample`]s, T M K for a mixture.
    pub fn sample_bytes(s: &Setup) -> u64 {
        let (m, t) = (s.domain.cells() as u64, s.execution.trajectories as u64);
        t * m * species_count(s) * size_of::<CellSample>() as u64
    }

    /// Bytes of a mixture's species tallies (0 for one component).
    pub fn species_tally_bytes(s: &Setup) -> u64 {
        let (m, t) = (s.domain.cells() as u64, s.execution.trajectories as u64);
        if s.physics.mixture.is_some() { t * m * species_tally_words(species_count(s)) * 4 } else { 0 }
    }

    /// Bytes of a sheared gas's stress sums, 6 f32 per cell (0 otherwise).
    pub fn stress_bytes(s: &Setup) -> u64 {
        let (m, t) = (s.domain.cells() as u64, s.execution.trajectories as u64);
        if s.physics.shear.is_some() { t * m * 4 * super::params::STRESS_SUMS as u64 } else { 0 }
    }

    /// Bytes of one spin buffer (0 for smooth spheres).
    pub fn spin_bytes(s: &Setup) -> u64 {
        if s.physics.roughness.is_some() { Self::particle_bytes(s) } else { 0 }
    }

    /// The largest storage buffer per trajectory: what it holds and its
    /// bytes (the particles, or for a grid of many cells the cell samples).
    pub fn largest_per_trajectory(s: &Setup) -> (&'static str, u64) {
        let (n, m) = (s.physics.particles as u64, s.domain.cells() as u64);
        let losses = if s.physics.roughness.is_some() { 2 } else { 1 };
        [
            ("particles", n * 16),
            ("cell samples", m * species_count(s) * size_of::<CellSample>() as u64),
            ("species tallies", m * species_tally_words(species_count(s)) * 4),
            ("cell losses", losses * m * 4),
            ("cell offsets", (m + 1) * 4),
        ]
        .into_iter()
        .max_by_key(|x| x.1)
        .unwrap()
    }

    /// Bytes of one (y, z) buffer (0 outside a box).
    pub fn yz_bytes(s: &Setup) -> u64 {
        if s.domain.grid().is_some() { Self::particle_bytes(s) / 2 } else { 0 }
    }

    /// Whether the bin stage keeps its cursors in global memory (and runs
    /// in several dispatches, [`bin_parts`]).
    pub fn global_cursors(s: &Setup) -> bool {
        s.domain.cells() > super::MAX_CELLS || s.physics.particles.div_ceil(256) > BIN_CHUNKS
    }

    /// `cell_index`: whether bin stores each particle's cell (the variant
    /// `GRANWGPU_BIN_OLD_CELL=index`; a stand-in otherwise); `counts`:
    /// whether a collide may count the next bin's cells (the variant
    /// `GRANWGPU_STREAM_IN_COLLIDE`, where it applies).
    pub fn new(device: &wgpu::Device, s: &Setup, cell_index: bool, counts: bool) -> Self {
        let (n, m, t) = (s.physics.particles as u64, s.domain.cells() as u64, s.execution.trajectories as u64);
        let (tm, pb, sb) = (t * m, Self::particle_bytes(s), Self::spin_bytes(s));
        let yb = Self::yz_bytes(s);
        let cb = if Self::global_cursors(s) || counts { tm * 4 } else { 0 };
        let losses = if s.physics.roughness.is_some() { 2 } else { 1 };
        let kb = Self::kind_bytes(s);
        let table = s.physics.mixture.as_ref().map_or(0, |x| (x.len() + x.len() * x.len()) as u64 * 16);
        Buffers {
            run: uniform(device, "granwgpu.run", size_of::<RunParams>() as u64),
            step: uniform(device, "granwgpu.step", SLOT * STEPS_PER_SUBMIT as u64),
            bin_parts: uniform(device, "granwgpu.bin_parts", SLOT * bin_parts(s).len() as u64),
            particles: [storage(device, "granwgpu.particles.0", pb), storage(device, "granwgpu.particles.1", pb)],
            spins: [storage(device, "granwgpu.spins.0", sb), storage(device, "granwgpu.spins.1", sb)],
            yz: [storage(device, "granwgpu.yz.0", yb), storage(device, "granwgpu.yz.1", yb)],
            cursors: storage(device, "granwgpu.cursors", cb),
            offsets: storage(device, "granwgpu.offsets", t * (m + 1) * 4),
            cell_index: storage(device, "granwgpu.cell_index", if cell_index { t * n * 4 } else { 0 }),
            jumps: storage(device, "granwgpu.jumps", t * 4),
            gmax: storage(device, "granwgpu.gmax", tm * 4),
            remainder: storage(device, "granwgpu.remainder", tm * 4),
            collisions: storage(device, "granwgpu.collisions", tm * 4),
            loss: storage(device, "granwgpu.loss", losses * tm * 4),
            raises: storage(device, "granwgpu.raises", tm * 4),
            samples: storage(device, "granwgpu.samples", Self::sample_bytes(s)),
            reduced: storage(device, "granwgpu.reduced", t * size_of::<TrajSums>() as u64),
            kinds: [storage(device, "granwgpu.kinds.0", kb), storage(device, "granwgpu.kinds.1", kb)],
            species_table: storage(device, "granwgpu.species_table", table),
            species_tally: storage(device, "granwgpu.species_tally", Self::species_tally_bytes(s)),
            stress: storage(device, "granwgpu.stress", Self::stress_bytes(s)),
        }
    }

    /// The buffer of `res` when particle buffer `cur` is the current one.
    pub(super) fn get(&self, res: Res, cur: usize) -> &wgpu::Buffer {
        match res {
            Res::Run => &self.run,
            Res::Step => &self.step,
            Res::BinParts => &self.bin_parts,
            Res::Particles => &self.particles[cur],
            Res::ParticlesOut => &self.particles[1 - cur],
            Res::Spins => &self.spins[cur],
            Res::SpinsOut => &self.spins[1 - cur],
            Res::Yz => &self.yz[cur],
            Res::YzOut => &self.yz[1 - cur],
            Res::Cursors => &self.cursors,
            Res::Offsets => &self.offsets,
            Res::CellIndex => &self.cell_index,
            Res::Jumps => &self.jumps,
            Res::Gmax => &self.gmax,
            Res::Remainder => &self.remainder,
            Res::Collisions => &self.collisions,
            Res::Loss => &self.loss,
            Res::Raises => &self.raises,
            Res::Samples => &self.samples,
            Res::Reduced => &self.reduced,
            Res::Kinds => &self.kinds[cur],
            Res::KindsOut => &self.kinds[1 - cur],
            Res::SpeciesTable => &self.species_table,
            Res::SpeciesTally => &self.species_tally,
            Res::Stress => &self.stress,
        }
    }

    /// The tallies the host reads and clears at each sample (a mixture's
    /// species tallies too, where `mixed`).
    pub fn tallies(&self, mixed: bool) -> Vec<&wgpu::Buffer> {
        let mut all = vec![&self.collisions, &self.loss, &self.raises, &self.jumps];
        if mixed {
            all.push(&self.species_tally);
        }
        all
    }
}

/// The bind-group layout of a stage, from its binding table.
pub fn layout(device: &wgpu::Device, stage: Stage) -> wgpu::BindGroupLayout {
    let entries: Vec<wgpu::BindGroupLayoutEntry> = bindings(stage)
        .iter()
        .map(|&(binding, access, _)| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: match access {
                    Access::Uniform | Access::UniformDynamic => wgpu::BufferBindingType::Uniform,
                    Access::Read | Access::ReadWrite => {
                        wgpu::BufferBindingType::Storage { read_only: access == Access::Read }
                    }
                },
                has_dynamic_offset: access == Access::UniformDynamic,
                min_binding_size: None,
            },
            count: None,
        })
        .collect();
    let label = format!("granwgpu.{}", stage.name());
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(&label), entries: &entries })
}

/// The bind group of a stage with particle buffer `cur` current, from its binding table.
pub fn bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    stage: Stage,
    buf: &Buffers,
    cur: usize,
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = bindings(stage)
        .iter()
        .map(|&(binding, access, res)| wgpu::BindGroupEntry {
            binding,
            resource: if access == Access::UniformDynamic {
                // One slot at a time, at the step's (or part's) dynamic offset.
                let size = if res == Res::BinParts { size_of::<BinPart>() } else { size_of::<StepParams>() };
                wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: buf.get(res, cur),
                    offset: 0,
                    size: std::num::NonZeroU64::new(size as u64),
                })
            } else {
                buf.get(res, cur).as_entire_binding()
            },
        })
        .collect();
    let label = format!("granwgpu.{}", stage.name());
    device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(&label), layout, entries: &entries })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::shaders::{KERNELS, validate};

    /// The binding table of every stage is exactly the kernel's resource
    /// declarations: same binding numbers, uniform or storage, read-only or not.
    #[test]
    fn binding_tables_match_the_kernels() {
        for (stage, _) in KERNELS {
            let module = validate(stage).unwrap();
            let mut declared: Vec<(u32, Access)> = module
                .global_variables
                .iter()
                .filter_map(|(_, g)| {
                    let b = g.binding.as_ref()?;
                    assert_eq!(b.group, 0, "{}: group {}", stage.name(), b.group);
                    let access = match g.space {
                        naga::AddressSpace::Uniform => Access::Uniform,
                        naga::AddressSpace::Storage { access } if access.contains(naga::StorageAccess::STORE) => {
                            Access::ReadWrite
                        }
                        naga::AddressSpace::Storage { .. } => Access::Read,
                        other => panic!("{}: binding {} in {other:?}", stage.name(), b.binding),
                    };
                    Some((b.binding, access))
                })
                .collect();
            declared.sort_by_key(|d| d.0);
            let table: Vec<(u32, Access)> = bindings(stage)
                .iter()
                .map(|&(b, a, _)| (b, if a == Access::UniformDynamic { Access::Uniform } else { a }))
                .collect();
            assert_eq!(declared, table, "{}.wgsl against its binding table", stage.name());
        }
    }
}
