//! G-buffer targets and the round-trip probe.

use mobivis_data::gbuffer::{Attachment, GBufferLayout, NormalEncoding, Shading, Surface, TargetFormat};
use mobivis_gpu::{Gpu, GpuError, read_texture_region, wgpu};

use crate::fullscreen::{fullscreen_pipeline, texture_entry_unfilterable};

/// The shared packing functions (`pack.wgsl`), prepended to every shader
/// that writes or reads a G-buffer.
pub const PACK_WGSL: &str = include_str!("pack.wgsl");

const PROBE_WGSL: &str = include_str!("probe.wgsl");

/// The probe shader for one layout, normal encoding and set of
/// attachments in use: `const OCT`, the packing, the probe, and the
/// generated `fs_store` ([`output_wgsl`]).
pub fn probe_wgsl(layout: GBufferLayout, normals: NormalEncoding, attachments: &[Attachment]) -> String {
    let (ty, from) = match layout {
        GBufferLayout::Fat => ("GFat", "stored_fat(p)"),
        GBufferLayout::Specular160 => ("G160", "stored_160(p)"),
        GBufferLayout::Metallic128 => ("G128", "stored_128(p)"),
    };
    format!(
        "const OCT: bool = {};\n{PACK_WGSL}\n{PROBE_WGSL}\n{}",
        normals == NormalEncoding::Oct,
        output_wgsl(attachments, ty, from, "@builtin(position) p: vec4f")
    )
}

/// WGSL of a fragment entry point `fs_store(ARGS) -> GOut` whose outputs
/// are the colour `attachments` in order (`@location(i)`), copied by name
/// from the layout struct `ty` that the expression `from` returns. This is
/// how a layout drops an attachment the GPU cannot render (the R32F depth)
/// without renumbering the packing code.
pub fn output_wgsl(attachments: &[Attachment], ty: &str, from: &str, args: &str) -> String {
    let colors: Vec<&Attachment> = attachments.iter().filter(|a| a.format != TargetFormat::Depth32Float).collect();
    let mut out = String::from("struct GOut {\n");
    for (i, a) in colors.iter().enumerate() {
        let t = if a.format == TargetFormat::R32Float { "f32" } else { "vec4<f32>" };
        out += &format!("    @location({i}) {}: {t},\n", a.name);
    }
    out += &format!("}}\n\n@fragment\nfn fs_store({args}) -> GOut {{\n    let g: {ty} = {from};\n    var o: GOut;\n");
    for a in &colors {
        out += &format!("    o.{0} = g.{0};\n", a.name);
    }
    out + "    return o;\n}\n"
}

/// The GPU format of a G-buffer attachment.
pub fn wgpu_format(f: TargetFormat) -> wgpu::TextureFormat {
    match f {
        TargetFormat::Rgba16Float => wgpu::TextureFormat::Rgba16Float,
        TargetFormat::Rgb10a2Unorm => wgpu::TextureFormat::Rgb10a2Unorm,
        TargetFormat::R32Float => wgpu::TextureFormat::R32Float,
        TargetFormat::Rgba8Unorm => wgpu::TextureFormat::Rgba8Unorm,
        TargetFormat::Rgba8UnormSrgb => wgpu::TextureFormat::Rgba8UnormSrgb,
        TargetFormat::Depth32Float => wgpu::TextureFormat::Depth32Float,
    }
}

/// The attachments a layout gets on this GPU, in target order: the
/// layout's own, except that the linear-depth R32F target of the compact
/// layouts is dropped — depth then comes from the depth attachment — when
/// R32F is not renderable here or the layout would exceed the tier's
/// colour attachments (specular160 has 5; WebGL2 allows 4). Fails with
/// [`GpuError::Unsupported`] when it still does not fit.
pub fn attachments_in_use(gpu: &Gpu, layout: GBufferLayout) -> Result<Vec<Attachment>, GpuError> {
    let renderable = |f: TargetFormat| {
        gpu.adapter
            .get_texture_format_features(wgpu_format(f))
            .allowed_usages
            .contains(wgpu::TextureUsages::RENDER_ATTACHMENT)
    };
    let max = gpu.device.limits().max_color_attachments as usize;
    let mut list: Vec<Attachment> = layout.attachments().to_vec();
    let colors = |l: &[Attachment]| l.iter().filter(|a| a.format != TargetFormat::Depth32Float).count();
    if !renderable(TargetFormat::R32Float) || colors(&list) > max {
        list.retain(|a| a.format != TargetFormat::R32Float);
    }
    if colors(&list) > max {
        return Err(GpuError::Unsupported(format!(
            "the {layout} G-buffer needs {} colour attachments; this tier allows {max}",
            colors(&list)
        )));
    }
    if let Some(a) = list.iter().find(|a| a.format != TargetFormat::Depth32Float && !renderable(a.format)) {
        return Err(GpuError::Unsupported(format!(
            "{:?} ({} of the {layout} G-buffer) is not renderable here",
            wgpu_format(a.format),
            a.name
        )));
    }
    Ok(list)
}

/// The targets of one G-buffer layout at one size.
#[derive(Debug)]
pub struct GBuffer {
    /// The layout.
    pub layout: GBufferLayout,
    /// How normals are stored in 8-bit targets.
    pub normals: NormalEncoding,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Each attachment with its texture and a view of it.
    pub targets: Vec<(Attachment, wgpu::Texture, wgpu::TextureView)>,
}

impl GBuffer {
    /// Creates the layout's targets (render attachment + texture binding).
    /// Fails with [`GpuError::Unsupported`] when the tier allows fewer
    /// colour attachments than the layout has (specular160 needs 5; the
    /// WebGL2 limit is 4) or a format cannot be rendered to.
    pub fn new(
        gpu: &Gpu,
        layout: GBufferLayout,
        normals: NormalEncoding,
        width: u32,
        height: u32,
    ) -> Result<Self, GpuError> {
        let mut targets = Vec::new();
        for a in attachments_in_use(gpu, layout)? {
            let label = format!("gbuffer {layout} {}", a.name);
            let usage = wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_SRC;
            let texture = super::target_2d(gpu, &label, width, height, wgpu_format(a.format), usage)?;
            let view = texture.create_view(&wgpu::TextureViewDescriptor { label: Some(&label), ..Default::default() });
            targets.push((a, texture, view));
        }
        Ok(GBuffer { layout, normals, width, height, targets })
    }

    /// The colour targets, in target order.
    pub fn color_views(&self) -> impl Iterator<Item = &wgpu::TextureView> {
        self.targets.iter().filter(|(a, _, _)| a.format != TargetFormat::Depth32Float).map(|(_, _, v)| v)
    }
}

fn rgba32f_texture(gpu: &Gpu, label: &str, w: u32, h: u32, texels: &[[f32; 4]]) -> Result<wgpu::Texture, GpuError> {
    super::texture_2d(gpu, label, w, h, wgpu::TextureFormat::Rgba32Float, bytemuck::cast_slice(texels), 16)
}

/// A fullscreen pass drawing `entry` of `module` into `targets`, reading
/// `inputs` as unfilterable textures at bindings 0…
fn draw(
    gpu: &Gpu,
    label: &str,
    module: &wgpu::ShaderModule,
    entry: &str,
    inputs: &[&wgpu::TextureView],
    targets: &[(&wgpu::TextureView, wgpu::TextureFormat)],
) -> Result<(), GpuError> {
    gpu.scoped(label, || {
        let entries: Vec<wgpu::BindGroupLayoutEntry> =
            (0..inputs.len() as u32).map(|b| texture_entry_unfilterable(b, wgpu::TextureViewDimension::D2)).collect();
        let bgl = gpu
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries: &entries });
        let layout = gpu.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(label),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let formats: Vec<wgpu::TextureFormat> = targets.iter().map(|t| t.1).collect();
        let pipeline = fullscreen_pipeline(&gpu.device, label, &layout, module, entry, &formats);
        let bind_entries: Vec<wgpu::BindGroupEntry> = inputs
            .iter()
            .enumerate()
            .map(|(i, v)| wgpu::BindGroupEntry { binding: i as u32, resource: wgpu::BindingResource::TextureView(v) })
            .collect();
        let bg = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout: &bgl,
            entries: &bind_entries,
        });
        let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(label) });
        {
            // Every pixel is drawn: the clear colour does not matter.
            let attachments: Vec<_> = targets.iter().map(|(view, _)| super::clear_to(view)).collect();
            let mut pass = super::begin_pass(&mut enc, label, &attachments, None);
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bg, &[]);
            pass.draw(0..3, 0..1);
        }
        gpu.queue.submit([enc.finish()]);
    })
}

/// Stores `surfaces` in a `layout` G-buffer on the GPU (the geometry
/// pass's `store_*` functions writing the real target formats) and loads
/// them back with the lighting pass's `load_*` functions; returns what the
/// lighting pass sees, through RGBA16F outputs (so add half-float rounding
/// when comparing). The GPU half of the pack/unpack tests.
pub fn gbuffer_round_trip(
    gpu: &Gpu,
    layout: GBufferLayout,
    normals: NormalEncoding,
    surfaces: &[Surface],
) -> Result<Vec<Shading>, GpuError> {
    if surfaces.is_empty() {
        return Ok(Vec::new());
    }
    let w = (surfaces.len() as u32).min(256);
    let h = (surfaces.len() as u32).div_ceil(w);
    let n = (w * h) as usize;
    let pad = |f: &dyn Fn(&Surface) -> [f32; 4]| -> Vec<[f32; 4]> {
        (0..n).map(|i| surfaces.get(i).map(f).unwrap_or([0.0, 0.0, 1.0, 0.0])).collect()
    };
    let inputs = [
        rgba32f_texture(gpu, "gbuffer probe normal", w, h, &pad(&|s| s.normal.extend(s.metallic).to_array()))?,
        rgba32f_texture(gpu, "gbuffer probe base", w, h, &pad(&|s| s.base_color.extend(s.roughness).to_array()))?,
        rgba32f_texture(
            gpu,
            "gbuffer probe light",
            w,
            h,
            &pad(&|s| s.light.extend(if s.baked { -(s.occlusion + 1.0) } else { s.occlusion }).to_array()),
        )?,
    ];
    let input_views: Vec<wgpu::TextureView> = inputs.iter().map(|t| t.create_view(&Default::default())).collect();
    let gbuf = GBuffer::new(gpu, layout, normals, w, h)?;
    let used: Vec<Attachment> = gbuf.targets.iter().map(|t| t.0).collect();
    let source = probe_wgsl(layout, normals, &used);
    let module = gpu.scoped("gbuffer probe shader", || {
        gpu.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("gbuffer probe shader"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        })
    })?;
    let suffix = match layout {
        GBufferLayout::Fat => "fat",
        GBufferLayout::Specular160 => "160",
        GBufferLayout::Metallic128 => "128",
    };
    let colors: Vec<(&wgpu::TextureView, wgpu::TextureFormat)> = gbuf
        .targets
        .iter()
        .filter(|(a, _, _)| a.format != TargetFormat::Depth32Float)
        .map(|(a, _, v)| (v, wgpu_format(a.format)))
        .collect();
    let iv: Vec<&wgpu::TextureView> = input_views.iter().collect();
    draw(gpu, "gbuffer probe store", &module, "fs_store", &iv, &colors)?;
    // The load pass reads every colour attachment but the R32F depth.
    let reads: Vec<&wgpu::TextureView> = gbuf
        .targets
        .iter()
        .filter(|(a, _, _)| a.format != TargetFormat::Depth32Float && a.name != "depth")
        .map(|(_, _, v)| v)
        .collect();
    let outs: Vec<wgpu::Texture> = (0..4)
        .map(|i| {
            let label = format!("gbuffer probe out {i}");
            super::target_2d(gpu, &label, w, h, wgpu::TextureFormat::Rgba16Float, wgpu::TextureUsages::COPY_SRC)
        })
        .collect::<Result<_, _>>()?;
    let out_views: Vec<wgpu::TextureView> = outs.iter().map(|t| t.create_view(&Default::default())).collect();
    let out_targets: Vec<(&wgpu::TextureView, wgpu::TextureFormat)> =
        out_views.iter().map(|v| (v, wgpu::TextureFormat::Rgba16Float)).collect();
    draw(gpu, "gbuffer probe load", &module, &format!("fs_load_{suffix}"), &reads, &out_targets)?;
    let planes: Vec<Vec<[f32; 4]>> = outs
        .iter()
        .map(|t| {
            let bytes = read_texture_region(gpu, t, 0, 0, w, h, 8)?;
            Ok(bytes
                .chunks_exact(8)
                .map(|c| std::array::from_fn(|k| half::f16::from_le_bytes([c[2 * k], c[2 * k + 1]]).to_f32()))
                .collect())
        })
        .collect::<Result<_, GpuError>>()?;
    let v3 = |p: [f32; 4]| glam::Vec3::new(p[0], p[1], p[2]);
    Ok((0..surfaces.len())
        .map(|i| Shading {
            normal: v3(planes[0][i]),
            roughness: planes[0][i][3],
            diffuse: v3(planes[1][i]),
            occlusion: planes[1][i][3],
            f0: v3(planes[2][i]),
            light: v3(planes[3][i]),
            baked: planes[2][i][3] > 0.5,
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pack_and_probe_shaders_validate_with_naga() {
        for layout in GBufferLayout::ALL {
            for normals in [NormalEncoding::Rgb, NormalEncoding::Oct] {
                let full = layout.attachments().to_vec();
                let no_depth: Vec<Attachment> = full.iter().copied().filter(|a| a.name != "depth").collect();
                for list in [full, no_depth] {
                    crate::validate_wgsl(&probe_wgsl(layout, normals, &list), &format!("{layout}/{normals}"));
                }
            }
        }
    }
}
