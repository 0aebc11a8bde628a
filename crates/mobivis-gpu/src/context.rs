//! The headless GPU context.

use std::sync::{Arc, Mutex};

use serde::Serialize;

use crate::error::one_line;
use crate::{GpuError, Tier};

/// Which wgpu backend to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// The best adapter of any backend (hardware first, Vulkan before GL).
    Auto,
    /// Vulkan (lavapipe on machines without a GPU).
    Vulkan,
    /// OpenGL / GLES through EGL (llvmpipe on machines without a GPU).
    Gl,
    /// Metal (macOS, iOS).
    Metal,
    /// Direct3D 12 (Windows).
    Dx12,
}

impl std::str::FromStr for BackendChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "" | "auto" => Ok(BackendChoice::Auto),
            "vulkan" | "vk" => Ok(BackendChoice::Vulkan),
            "gl" | "gles" | "opengl" => Ok(BackendChoice::Gl),
            "metal" | "mtl" => Ok(BackendChoice::Metal),
            "dx12" | "d3d12" => Ok(BackendChoice::Dx12),
            other => Err(format!("unknown backend '{other}' (use auto, vulkan, gl, metal or dx12)")),
        }
    }
}

#[cfg_attr(target_arch = "wasm32", allow(dead_code))]
impl BackendChoice {
    fn backends(self) -> wgpu::Backends {
        match self {
            BackendChoice::Auto => {
                wgpu::Backends::VULKAN | wgpu::Backends::GL | wgpu::Backends::METAL | wgpu::Backends::DX12
            }
            BackendChoice::Vulkan => wgpu::Backends::VULKAN,
            BackendChoice::Gl => wgpu::Backends::GL,
            BackendChoice::Metal => wgpu::Backends::METAL,
            BackendChoice::Dx12 => wgpu::Backends::DX12,
        }
    }

    fn name(self) -> &'static str {
        match self {
            BackendChoice::Auto => "auto",
            BackendChoice::Vulkan => "vulkan",
            BackendChoice::Gl => "gl",
            BackendChoice::Metal => "metal",
            BackendChoice::Dx12 => "dx12",
        }
    }
}

/// How to open the GPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GpuOptions {
    /// Backend choice.
    pub backend: BackendChoice,
    /// Capability tier.
    pub tier: Tier,
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions { backend: BackendChoice::Auto, tier: Tier::Full }
    }
}

impl GpuOptions {
    /// Reads `MOBIVIS_BACKEND` (auto / vulkan / gl / metal / dx12) and
    /// `MOBIVIS_TIER` (auto / full / mobile / minimal).
    pub fn from_env() -> Result<Self, GpuError> {
        let get = |k: &str| std::env::var(k).unwrap_or_default();
        let backend =
            get("MOBIVIS_BACKEND").parse().map_err(|e| GpuError::BadOption(format!("MOBIVIS_BACKEND: {e}")))?;
        let tier = get("MOBIVIS_TIER").parse().map_err(|e| GpuError::BadOption(format!("MOBIVIS_TIER: {e}")))?;
        Ok(GpuOptions { backend, tier })
    }
}

/// What the device can do, as the renderer sees it under its tier.
#[derive(Debug, Clone, Serialize)]
pub struct Capabilities {
    /// Adapter name.
    pub adapter: String,
    /// Driver name.
    pub driver: String,
    /// Driver version / details.
    pub driver_info: String,
    /// Backend in use.
    pub backend: String,
    /// Adapter type (discrete, integrated, cpu, …).
    pub device_type: String,
    /// Tier in force.
    pub tier: Tier,
    /// Largest 2D texture side.
    pub max_texture_2d: u32,
    /// Largest 3D texture side (0 when the tier has no 3D textures).
    pub max_texture_3d: u32,
    /// Largest texture array layer count.
    pub max_texture_array_layers: u32,
    /// Compute shaders allowed.
    pub compute: bool,
    /// Scalar formats the renderer may sample with linear filtering.
    pub filterable_formats: Vec<String>,
    /// BC1–7 block compression.
    pub bc: bool,
    /// ETC2 / EAC block compression.
    pub etc2: bool,
    /// ASTC block compression (LDR).
    pub astc: bool,
    /// GPU timestamp queries (per-pass timings).
    pub timestamps: bool,
}

/// A headless GPU: instance, adapter, device, queue and the tier in force.
pub struct Gpu {
    /// The wgpu adapter.
    pub adapter: wgpu::Adapter,
    /// The device, opened with the tier's limits and features.
    pub device: wgpu::Device,
    /// The queue.
    pub queue: wgpu::Queue,
    tier: Tier,
    caps: Capabilities,
    uncaptured: Arc<Mutex<Vec<String>>>,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu")
            .field("adapter", &self.caps.adapter)
            .field("backend", &self.caps.backend)
            .field("tier", &self.tier)
            .finish()
    }
}

#[cfg(not(target_arch = "wasm32"))]
fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let ty = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let be = match info.backend {
        wgpu::Backend::Vulkan | wgpu::Backend::Metal | wgpu::Backend::Dx12 => 0,
        _ => 1,
    };
    (ty, be)
}

impl Gpu {
    /// Opens a GPU with options from the environment (see [`GpuOptions::from_env`]).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn from_env() -> Result<Self, GpuError> {
        Self::new(GpuOptions::from_env()?)
    }

    /// Opens the best adapter of the chosen backend with the tier's limits
    /// and records uncaptured errors for [`Gpu::check`] (blocks: native only;
    /// a page calls [`Gpu::open`]).
    #[cfg(not(target_arch = "wasm32"))]
    pub fn new(opts: GpuOptions) -> Result<Self, GpuError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = opts.backend.backends();
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(opts.backend.backends()));
        adapters.sort_by_key(|a| rank(&a.get_info()));
        let adapter =
            adapters.into_iter().next().ok_or_else(|| GpuError::NoAdapter { backend: opts.backend.name().into() })?;
        let gpu = pollster::block_on(Self::open_adapter(adapter, opts.tier))?;
        gpu.record_uncaptured_errors();
        Ok(gpu)
    }

    /// Opens the adapter `instance` offers for `surface` (a page's canvas:
    /// WebGL2 offers an adapter only for a surface) with the tier's limits —
    /// the async form a browser needs, where GPU futures resolve only after
    /// yielding to the event loop. Records no uncaptured errors: the host
    /// decides (see [`Gpu::record_uncaptured_errors`]).
    pub async fn open(
        instance: &wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
        tier: Tier,
    ) -> Result<Self, GpuError> {
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                compatible_surface: surface,
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::NoAdapter { backend: one_line(&e.to_string()) })?;
        Self::open_adapter(adapter, tier).await
    }

    /// Opens a device on `adapter` with the tier's limits and features.
    pub async fn open_adapter(adapter: wgpu::Adapter, tier: Tier) -> Result<Self, GpuError> {
        let info = adapter.get_info();
        let required_features = tier.features(adapter.features());
        let required_limits = tier.limits(&adapter.limits());
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("mobivis device"),
                required_features,
                required_limits,
                memory_hints: wgpu::MemoryHints::MemoryUsage,
                ..Default::default()
            })
            .await
            .map_err(|e| GpuError::RequestDevice { adapter: info.name.clone(), reason: one_line(&e.to_string()) })?;
        Ok(Self::from_parts(adapter, device, queue, tier))
    }

    /// Wraps a device and queue the host program opened itself (its own
    /// limits, features and error handler): mobivis renders into that
    /// program's frames. `tier` says what the renderers may use; the
    /// capability report reads the device's own limits and features.
    pub fn from_parts(adapter: wgpu::Adapter, device: wgpu::Device, queue: wgpu::Queue, tier: Tier) -> Self {
        let caps = capabilities(&adapter, &device, tier);
        Gpu { adapter, device, queue, tier, caps, uncaptured: Arc::new(Mutex::new(Vec::new())) }
    }

    /// Installs an uncaptured-error handler on the device that records each
    /// error for [`Gpu::check`] (replacing the host's handler, if any).
    pub fn record_uncaptured_errors(&self) {
        let sink = self.uncaptured.clone();
        self.device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(one_line(&e.to_string()));
            }
        }));
    }

    /// The tier in force: renderers decide their path from it.
    pub fn tier(&self) -> Tier {
        self.tier
    }

    /// The capability report.
    pub fn capabilities(&self) -> &Capabilities {
        &self.caps
    }

    /// Largest 3D texture side the tier allows (0 under `minimal`).
    pub fn max_texture_3d(&self) -> u32 {
        self.caps.max_texture_3d
    }

    /// Whether `format` can be sampled with linear filtering on this device
    /// under the tier.
    pub fn is_filterable(&self, format: wgpu::TextureFormat) -> bool {
        let needed = format.required_features();
        if !self.device.features().contains(needed) {
            return false;
        }
        let f = self.adapter.get_texture_format_features(format);
        f.flags.contains(wgpu::TextureFormatFeatureFlags::FILTERABLE)
            && (format != wgpu::TextureFormat::R32Float
                || self.device.features().contains(wgpu::Features::FLOAT32_FILTERABLE))
    }

    /// Runs `f` inside validation and out-of-memory error scopes and returns
    /// the first error caught as a [`GpuError`] naming `context`.
    ///
    /// In a page the scopes' results arrive only after yielding to the event
    /// loop, so there `f` runs unscoped and errors reach the device's
    /// uncaptured-error handler (see [`Gpu::record_uncaptured_errors`] and
    /// [`Gpu::check`]).
    pub fn scoped<T>(&self, context: &str, f: impl FnOnce() -> T) -> Result<T, GpuError> {
        #[cfg(target_arch = "wasm32")]
        {
            let _ = context;
            Ok(f())
        }
        #[cfg(not(target_arch = "wasm32"))]
        {
            let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
            let val = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
            let out = f();
            let v = pollster::block_on(val.pop());
            let o = pollster::block_on(oom.pop());
            if let Some(e) = o.or(v) {
                return Err(GpuError::from_wgpu(context, e));
            }
            Ok(out)
        }
    }

    /// Returns the first uncaptured error recorded since the last check.
    pub fn check(&self, context: &str) -> Result<(), GpuError> {
        let mut v = self.uncaptured.lock().map_err(|_| GpuError::Readback("error log poisoned".into()))?;
        if v.is_empty() {
            return Ok(());
        }
        let message = v.remove(0);
        v.clear();
        Err(GpuError::Validation { context: context.into(), message })
    }

    /// A future that resolves once the work submitted so far is done
    /// (`onSubmittedWorkDone`): the page's frame timing. Natively it needs
    /// [`Gpu::wait`] (or a poll) to resolve; in a page, polling as the event
    /// loop runs.
    pub fn work_done(&self) -> impl std::future::Future<Output = Result<(), GpuError>> + use<> {
        let done = crate::target::Completion::default();
        let signal = done.clone();
        self.queue.on_submitted_work_done(move || signal.complete(Ok(())));
        async move { done.await.map_err(GpuError::Readback) }
    }

    /// Blocks until the GPU is idle (in a page it cannot block: it only
    /// polls, and work completes as the event loop runs).
    pub fn wait(&self) -> Result<(), GpuError> {
        #[cfg(target_arch = "wasm32")]
        let poll = wgpu::PollType::Poll;
        #[cfg(not(target_arch = "wasm32"))]
        let poll = wgpu::PollType::wait_indefinitely();
        self.device.poll(poll).map(|_| ()).map_err(|e| GpuError::Readback(e.to_string()))
    }
}

fn capabilities(adapter: &wgpu::Adapter, device: &wgpu::Device, tier: Tier) -> Capabilities {
    let info = adapter.get_info();
    let limits = device.limits();
    let feats = device.features();
    let formats = [
        ("r8unorm", wgpu::TextureFormat::R8Unorm),
        ("r16unorm", wgpu::TextureFormat::R16Unorm),
        ("r16float", wgpu::TextureFormat::R16Float),
        ("r32float", wgpu::TextureFormat::R32Float),
        ("rgba16float", wgpu::TextureFormat::Rgba16Float),
    ];
    let filterable_formats = formats
        .iter()
        .filter(|(_, f)| {
            feats.contains(f.required_features())
                && adapter.get_texture_format_features(*f).flags.contains(wgpu::TextureFormatFeatureFlags::FILTERABLE)
                && (*f != wgpu::TextureFormat::R32Float || feats.contains(wgpu::Features::FLOAT32_FILTERABLE))
        })
        .map(|(n, _)| n.to_string())
        .collect();
    let max3d = if tier.has_3d_textures() { limits.max_texture_dimension_3d } else { 0 };
    Capabilities {
        adapter: info.name.clone(),
        driver: info.driver.clone(),
        driver_info: info.driver_info.clone(),
        backend: info.backend.to_str().to_string(),
        device_type: format!("{:?}", info.device_type).to_lowercase(),
        tier,
        max_texture_2d: limits.max_texture_dimension_2d,
        max_texture_3d: max3d,
        max_texture_array_layers: limits.max_texture_array_layers,
        compute: tier.has_compute()
            && adapter.get_downlevel_capabilities().flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS),
        filterable_formats,
        bc: feats.contains(wgpu::Features::TEXTURE_COMPRESSION_BC),
        etc2: feats.contains(wgpu::Features::TEXTURE_COMPRESSION_ETC2),
        astc: feats.contains(wgpu::Features::TEXTURE_COMPRESSION_ASTC),
        timestamps: feats.contains(wgpu::Features::TIMESTAMP_QUERY),
    }
}

/// The GPU for a test: `Some(gpu)` when an adapter opens; otherwise prints
/// that the test skipped and returns `None` — unless `MOBIVIS_REQUIRE_GPU=1`,
/// in which case it panics with the reason (CI sets it, so a missing driver
/// fails the build instead of skipping silently).
#[cfg(not(target_arch = "wasm32"))]
pub fn test_gpu() -> Option<Gpu> {
    match Gpu::from_env() {
        Ok(g) => Some(g),
        Err(e) => {
            if std::env::var("MOBIVIS_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("MOBIVIS_REQUIRE_GPU=1 but no GPU could be opened: {e}");
            }
            eprintln!("skipped: no GPU ({e})");
            None
        }
    }
}
