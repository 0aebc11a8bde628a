//! Embedding the volume renderer in a wgpu program of your own: the host
//! opens its own instance, adapter and device (its own limits, its own
//! error handler), owns a window-less target in a format of its choosing
//! (`Bgra8Unorm` here, as swapchains often are) and its own command
//! encoder; mobivis wraps the device (`Gpu::from_parts`), records its ray
//! cast into the host's encoder and draws into the host's texture. The host
//! submits. Run: `cargo run -p mobivis-render --example embed [OUT.png]`
//! (MOBIVIS_BACKEND picks vulkan or gl, as everywhere).

use mobivis_data::gpu_volume::{Compress, VolumeRequest};
use mobivis_data::view::{Geometry, View, VolumeFacts};
use mobivis_data::{RaycastSettings, Volume};
use mobivis_gpu::{FrameEncoder, Gpu, TargetView, Tier, wgpu};
use mobivis_render::{VolumeInputs, VolumeRaycaster, VolumeTexture};

/// The host's texture format.
pub(crate) const HOST_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Bgra8Unorm;

/// What the host program drew: its texture's bytes (BGRA, rows top first),
/// and what it drew (for a reference).
pub(crate) struct Drawn {
    /// BGRA8 pixels.
    pub(crate) bgra: Vec<u8>,
    /// The settings of the frame.
    pub(crate) settings: RaycastSettings,
    /// The volume.
    pub(crate) volume: Volume,
}

/// The host program: its device, its target, its encoder; mobivis inside.
/// `None` when this machine has no adapter.
pub(crate) fn host_program(size: u32) -> Result<Option<Drawn>, String> {
    // --- the host's own wgpu set-up ---
    let backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN | wgpu::Backends::GL);
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    let instance = wgpu::Instance::new(desc);
    let Ok(adapter) = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())) else {
        return Ok(None);
    };
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("host device"),
        required_limits: wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .map_err(|e| e.to_string())?;
    device.on_uncaptured_error(std::sync::Arc::new(|e| eprintln!("host: wgpu error: {e}")));
    let host_texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("host target"),
        size: wgpu::Extent3d { width: size, height: size, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: HOST_FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let host_view =
        host_texture.create_view(&wgpu::TextureViewDescriptor { label: Some("host view"), ..Default::default() });

    // --- mobivis on the host's device ---
    let gpu = Gpu::from_parts(adapter, device.clone(), queue.clone(), Tier::Mobile);
    let volume = mobivis_data::synthetic::shepp_logan(64);
    let req = VolumeRequest { compress: Compress::None, ..Default::default() };
    let texture = VolumeTexture::upload_with(&gpu, &volume, &req, &|_| None).map_err(|e| e.to_string())?;
    let view = View { size: (size, size), ..Default::default() };
    let settings = view.settings(&VolumeFacts::of(&volume), &Geometry::of(&volume)).map_err(|e| e.to_string())?;
    let caster = VolumeRaycaster::new(&gpu).map_err(|e| e.to_string())?;
    let lut = caster.lut_table(&gpu, &texture, &settings).map_err(|e| e.to_string())?;
    let mut frame = None;
    caster
        .prepare(&gpu, &mut frame, &VolumeInputs::new(&texture, &lut), &settings, HOST_FORMAT)
        .map_err(|e| e.to_string())?;
    let frame = frame.ok_or("no frame")?;

    // --- the host's frame: its encoder, mobivis records into it, the host submits ---
    let host_encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("host frame") });
    let mut enc = FrameEncoder::wrap(&gpu, host_encoder);
    let target = TargetView { view: &host_view, format: HOST_FORMAT, width: size, height: size };
    caster.record(&mut enc, target, &texture, &frame).map_err(|e| e.to_string())?;
    queue.submit([enc.encoder.finish()]);
    let bgra = mobivis_gpu::read_texture_rgba8(&gpu, &host_texture, size, size).map_err(|e| e.to_string())?;
    Ok(Some(Drawn { bgra, settings, volume }))
}

#[allow(dead_code)]
fn main() {
    let out = std::env::args().nth(1).unwrap_or_else(|| "embed.png".into());
    match host_program(256) {
        Ok(Some(d)) => {
            let rgba: Vec<u8> = d.bgra.chunks(4).flat_map(|p| [p[2], p[1], p[0], p[3]]).collect();
            image::save_buffer(&out, &rgba, 256, 256, image::ExtendedColorType::Rgba8).expect("write the PNG");
            let [x, y, z] = d.volume.dims();
            println!(
                "the host program drew a {} ray cast of a {x}×{y}×{z} phantom into its Bgra8Unorm texture: {out}",
                d.settings.mode.name()
            );
        }
        Ok(None) => println!("no GPU adapter here"),
        Err(e) => {
            eprintln!("embed: {e}");
            std::process::exit(1);
        }
    }
}
