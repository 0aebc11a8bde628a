//! The mesh renderer's passes (physically based deferred shading with
//! compact G-buffers, Vaughan Smith & Einig 2016): [`SceneRenderer`] draws a
//! [`mobivis_data::mesh::Scene`] along the forward reference path or the
//! deferred path over any G-buffer layout, with image-based light from an
//! environment bake, directional lights and tone mapping (ACES fitted,
//! Khronos PBR Neutral) merged into the shading pass. Below it: the G-buffer
//! targets of every layout of [`mobivis_data::gbuffer`] ([`GBuffer`]), the
//! shared WGSL packing (`pack.wgsl`, the twin of `mobivis_bake::gbuffer`)
//! and a round-trip probe ([`gbuffer_round_trip`]) that stores surfaces in a
//! layout on the GPU and loads them back exactly as the lighting pass does.

mod bandwidth;
mod gbuffer;
pub(crate) mod renderer;
mod shadow_map;

pub use bandwidth::{Coverage, PassTraffic, traffic};
pub use gbuffer::{GBuffer, PACK_WGSL, attachments_in_use, gbuffer_round_trip, output_wgsl, probe_wgsl, wgpu_format};
pub use renderer::{
    DirectionalLight, LightmapFormat, PathPipelines, PointLight, RGBM_RANGE, SceneEnvironment, SceneFrame,
    SceneRenderer, SceneView, ShadingPath, ToneMap, lighting_wgsl, mesh_wgsl, tonemap_wgsl,
};
pub use shadow_map::{LightFrustum, ShadowFilter, ShadowMapSettings, light_frustum};

/// A one-mip 2D texture of `w × h` texels, created inside an error scope.
fn texture(
    gpu: &mobivis_gpu::Gpu,
    label: &str,
    w: u32,
    h: u32,
    format: mobivis_gpu::wgpu::TextureFormat,
    usage: mobivis_gpu::wgpu::TextureUsages,
) -> Result<mobivis_gpu::wgpu::Texture, mobivis_gpu::GpuError> {
    use mobivis_gpu::wgpu;
    gpu.scoped(label, || {
        gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    })
}

/// A 2D texture for rendering into: `usage` plus `RENDER_ATTACHMENT`.
pub(crate) fn target_2d(
    gpu: &mobivis_gpu::Gpu,
    label: &str,
    w: u32,
    h: u32,
    format: mobivis_gpu::wgpu::TextureFormat,
    usage: mobivis_gpu::wgpu::TextureUsages,
) -> Result<mobivis_gpu::wgpu::Texture, mobivis_gpu::GpuError> {
    texture(gpu, label, w, h, format, usage | mobivis_gpu::wgpu::TextureUsages::RENDER_ATTACHMENT)
}

/// A sampled 2D texture filled with `bytes` (`bpp` bytes per texel, rows packed).
pub(crate) fn texture_2d(
    gpu: &mobivis_gpu::Gpu,
    label: &str,
    w: u32,
    h: u32,
    format: mobivis_gpu::wgpu::TextureFormat,
    bytes: &[u8],
    bpp: u32,
) -> Result<mobivis_gpu::wgpu::Texture, mobivis_gpu::GpuError> {
    use mobivis_gpu::wgpu;
    let t = texture(gpu, label, w, h, format, wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST)?;
    gpu.queue.write_texture(
        t.as_image_copy(),
        bytes,
        wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(w * bpp), rows_per_image: Some(h) },
        wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    );
    Ok(t)
}

/// A colour attachment cleared to transparent black and stored.
pub(crate) fn clear_to(
    view: &mobivis_gpu::wgpu::TextureView,
) -> Option<mobivis_gpu::wgpu::RenderPassColorAttachment<'_>> {
    clear_with(view, mobivis_gpu::wgpu::Color::TRANSPARENT)
}

/// A colour attachment cleared to `c` and stored.
pub(crate) fn clear_with(
    view: &mobivis_gpu::wgpu::TextureView,
    c: mobivis_gpu::wgpu::Color,
) -> Option<mobivis_gpu::wgpu::RenderPassColorAttachment<'_>> {
    Some(mobivis_gpu::wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: mobivis_gpu::wgpu::Operations {
            load: mobivis_gpu::wgpu::LoadOp::Clear(c),
            store: mobivis_gpu::wgpu::StoreOp::Store,
        },
    })
}

/// Begins a render pass without queries or timestamps.
pub(crate) fn begin_pass<'e>(
    enc: &'e mut mobivis_gpu::wgpu::CommandEncoder,
    label: &str,
    colors: &[Option<mobivis_gpu::wgpu::RenderPassColorAttachment<'_>>],
    depth: Option<mobivis_gpu::wgpu::RenderPassDepthStencilAttachment<'_>>,
) -> mobivis_gpu::wgpu::RenderPass<'e> {
    begin_timed_pass(enc, label, colors, depth, None)
}

/// [`begin_pass`] with the timestamp writes of a [`mobivis_gpu::GpuTimer`], where given.
pub(crate) fn begin_timed_pass<'e>(
    enc: &'e mut mobivis_gpu::wgpu::CommandEncoder,
    label: &str,
    colors: &[Option<mobivis_gpu::wgpu::RenderPassColorAttachment<'_>>],
    depth: Option<mobivis_gpu::wgpu::RenderPassDepthStencilAttachment<'_>>,
    timestamps: Option<mobivis_gpu::wgpu::RenderPassTimestampWrites<'_>>,
) -> mobivis_gpu::wgpu::RenderPass<'e> {
    enc.begin_render_pass(&mobivis_gpu::wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: colors,
        depth_stencil_attachment: depth,
        timestamp_writes: timestamps,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// One fullscreen triangle of `pipeline` into `view` (cleared), with `groups`
/// bound in order and timestamp writes, where given.
pub(crate) fn fullscreen_timed(
    enc: &mut mobivis_gpu::wgpu::CommandEncoder,
    label: &str,
    view: &mobivis_gpu::wgpu::TextureView,
    pipeline: &mobivis_gpu::wgpu::RenderPipeline,
    groups: &[&mobivis_gpu::wgpu::BindGroup],
    timestamps: Option<mobivis_gpu::wgpu::RenderPassTimestampWrites<'_>>,
) {
    let mut pass = begin_timed_pass(enc, label, &[clear_to(view)], None, timestamps);
    pass.set_pipeline(pipeline);
    for (i, g) in groups.iter().enumerate() {
        pass.set_bind_group(i as u32, *g, &[]);
    }
    pass.draw(0..3, 0..1);
}
