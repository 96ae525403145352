//! Finding a GPU adapter: by backend, by name fragment, or the most capable
//! kind; and the one-line descriptions `granwgpu devices` prints.

/// Which wgpu backend(s) to look for adapters on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GpuBackend {
    /// `WGPU_BACKEND` if set, else every backend.
    Any,
    Vulkan,
    Gl,
    Metal,
    Dx12,
}

impl GpuBackend {
    fn backends(self) -> wgpu::Backends {
        match self {
            GpuBackend::Any => wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all()),
            GpuBackend::Vulkan => wgpu::Backends::VULKAN,
            GpuBackend::Gl => wgpu::Backends::GL,
            GpuBackend::Metal => wgpu::Backends::METAL,
            GpuBackend::Dx12 => wgpu::Backends::DX12,
        }
    }
}

fn instance(b: GpuBackend) -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = b.backends();
    wgpu::Instance::new(desc)
}

/// All adapters on the chosen backend(s).
pub fn adapters(b: GpuBackend) -> Vec<wgpu::Adapter> {
    pollster::block_on(instance(b).enumerate_adapters(b.backends()))
}

fn rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

/// Picks an adapter: by (case-insensitive) name fragment if given, else the
/// most capable kind (discrete, integrated, virtual, other, software).
/// `hardware_only` skips software rasterisers such as lavapipe.
pub fn pick_adapter(b: GpuBackend, name: Option<&str>, hardware_only: bool) -> anyhow::Result<wgpu::Adapter> {
    let all = adapters(b);
    let names: Vec<String> =
        all.iter().map(|a| format!("{} ({:?})", a.get_info().name, a.get_info().backend)).collect();
    let mut cands: Vec<wgpu::Adapter> = all
        .into_iter()
        .filter(|a| name.is_none_or(|n| a.get_info().name.to_lowercase().contains(&n.to_lowercase())))
        .filter(|a| !hardware_only || a.get_info().device_type != wgpu::DeviceType::Cpu)
        .collect();
    cands.sort_by_key(|a| rank(a.get_info().device_type));
    cands.into_iter().next().ok_or_else(|| {
        let seen = if names.is_empty() { "none".to_string() } else { names.join(", ") };
        let backend = format!("{b:?}");
        match name {
            Some(n) => NoAdapter::NoMatch { name: n.to_string(), backend, seen }.into(),
            None => NoAdapter::None { backend, seen }.into(),
        }
    })
}

/// No GPU adapter to run on. The command line adds which option fixes it
/// ([`NoAdapter::advice`]).
#[derive(Debug, thiserror::Error)]
pub enum NoAdapter {
    #[error("no GPU adapter matches the name {name:?} on {backend} (adapters found: {seen})")]
    NoMatch { name: String, backend: String, seen: String },
    #[error(
        "no usable GPU adapter on {backend} (adapters found: {seen}); install a driver (on Linux without a GPU: `apt-get install mesa-vulkan-drivers libvulkan1` for lavapipe) or run on the CPU"
    )]
    None { backend: String, seen: String },
}

impl NoAdapter {
    /// What a user of the command line does about it.
    pub fn advice(&self) -> &'static str {
        match self {
            NoAdapter::NoMatch { .. } => "pick another with --adapter (`granwgpu devices` lists them)",
            NoAdapter::None { .. } => "use --backend cpu",
        }
    }
}

/// One line per adapter with the limits that bound a scene.
pub fn describe_adapters(b: GpuBackend) -> Vec<String> {
    adapters(b)
        .iter()
        .map(|a| {
            let i = a.get_info();
            let l = a.limits();
            format!(
                "{} | {:?} | {:?} | driver {} {} | max storage binding {} MiB, max buffer {} MiB, max workgroups/dim {}, workgroup memory {} KiB, storage buffers/stage {}{}",
                i.name,
                i.backend,
                i.device_type,
                i.driver,
                i.driver_info,
                l.max_storage_buffer_binding_size >> 20,
                l.max_buffer_size >> 20,
                l.max_compute_workgroups_per_dimension,
                l.max_compute_workgroup_storage_size >> 10,
                l.max_storage_buffers_per_shader_stage,
                [
                    (wgpu::Features::TIMESTAMP_QUERY, ", timestamps"),
                    (wgpu::Features::SUBGROUP, ", subgroups"),
                    (wgpu::Features::SHADER_INT64, ", shader-int64"),
                ]
                .iter()
                .filter(|(f, _)| a.features().contains(*f))
                .map(|(_, name)| *name)
                .collect::<String>()
            )
        })
        .collect()
}
