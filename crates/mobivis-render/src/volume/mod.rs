//! Volume rendering: the GPU twin of a [`Volume`](mobivis_data::Volume) and the ray caster.

mod inputs;
mod progressive;
mod resources;
mod show;
mod slices;
mod texture;
mod variant;

pub use slices::{MAX_PLANES, SLICES_WGSL, SliceRenderer, SliceVolume};

pub use inputs::{FrameInputs, MIN_EMPTY_FRACTION, brick_grid};
pub use progressive::{ProgressiveRenderer, RefineFrame};
pub use resources::{BackdropTexture, ShadowTexture, SkipTexture, TransferTables};
pub(crate) use resources::{lut_table, occupancy_texture};
pub use show::{HISTOGRAM_BINS, LoadedVolume, ShowError, VolumeShow};
pub use variant::{RAYCAST_WGSL, Variant, raycast_wgsl, raycast_wgsl_variant};

pub use texture::{
    MosaicLayout, TextureEncoding, VolumeLayout, VolumePath, VolumeTexture, default_budget, mosaic_layers, plan,
    volume_caps, wgpu_format,
};

use bytemuck::{Pod, Zeroable};
use mobivis_data::RaycastSettings;
use mobivis_data::gpu_volume::TexelFormat;
use mobivis_data::raycast::{Backdrop, LUT_SIZE, MAX_CLIP_PLANES, ShadowGrid, gradient_epsilon};
use mobivis_data::transfer::{GRADIENT_TABLE_SIZE, MAX_ANALYTIC_POINTS};
use mobivis_gpu::{FrameEncoder, Gpu, GpuError, TargetView, wgpu};

use crate::fullscreen::{
    color_pass, fullscreen_pipeline, sampler_entry, texture_entry, texture_entry_unfilterable, uniform_entry,
};

/// A ray-cast frame's GPU state, kept from frame to frame
/// ([`VolumeRaycaster::prepare`]): the uniform buffer of its settings
/// (rewritten with `queue.write_buffer`), the bind group of its inputs (made
/// again only when they are other textures) and the pipeline of its
/// [`Variant`] and target format — so a frame allocates nothing.
#[derive(Debug)]
pub struct RaycastBind {
    /// The bind group.
    pub group: wgpu::BindGroup,
    /// The specialization taken.
    pub variant: Variant,
    /// The target format the pipeline draws.
    pub format: wgpu::TextureFormat,
    buffer: wgpu::Buffer,
    pipeline: wgpu::RenderPipeline,
    bound: Bound,
}

/// What a bind group binds, by identity (wgpu handles compare by object).
#[derive(Debug, Clone, PartialEq)]
struct Bound {
    volume: wgpu::Texture,
    lut: wgpu::Buffer,
    table2d: wgpu::Texture,
    skip: Option<wgpu::Texture>,
    backdrop: Option<wgpu::Texture>,
    shadow: Option<wgpu::Texture>,
}

impl Bound {
    fn of(inputs: &crate::VolumeInputs<'_>) -> Self {
        Bound {
            volume: inputs.vol.texture.clone(),
            lut: inputs.lut.lut.clone(),
            table2d: inputs.lut.table2d.clone(),
            skip: inputs.skip.map(|s| s.texture.clone()),
            backdrop: inputs.backdrop.map(|b| b.depth.clone()),
            shadow: inputs.shadow.map(|s| s.texture.clone()),
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct Params {
    eye: [f32; 4],
    forward: [f32; 4],
    right: [f32; 4],
    up: [f32; 4],
    half_extent: [f32; 4],
    inv_extent: [f32; 4],
    texel: [f32; 4],
    spacing: [f32; 4],
    value: [f32; 4],
    window: [f32; 4],
    light: [f32; 4],
    iso_color: [f32; 4],
    flags: [u32; 4],
    lut: [f32; 4],
    mosaic: [f32; 4],
    mosaic_page: [f32; 4],
    channels: [f32; 4],
    tc_scale: [f32; 4],
    skip: [f32; 4],
    brick: [f32; 4],
    clip: [f32; 4],
    crop_lo: [f32; 4],
    crop_hi: [f32; 4],
    planes: [[f32; 4]; MAX_CLIP_PLANES],
    gradop: [f32; 4],
    gradop_table: [[f32; 4]; GRADIENT_TABLE_SIZE / 4],
    tf_base: [f32; 4],
    tf_counts: [f32; 4],
    tf_cx: [[f32; 4]; MAX_ANALYTIC_POINTS - 1],
    tf_cd: [[f32; 4]; MAX_ANALYTIC_POINTS - 1],
    tf_a: [[f32; 4]; MAX_ANALYTIC_POINTS - 1],
    shadow: [f32; 4],
}

/// The fragment-shader ray caster: every mode of
/// [`mobivis_data::RenderMode`], on a 3D texture or on a mosaic of 2D slices
/// (the only path of the `minimal` tier). Owns its pipelines; a frame binds
/// a [`VolumeTexture`], a transfer-function table and the settings.
#[derive(Debug)]
pub struct VolumeRaycaster {
    /// The 3D-texture bind group layout (none without 3D textures).
    texture3d: Option<wgpu::BindGroupLayout>,
    mosaic: wgpu::BindGroupLayout,
    /// The pipelines of the variants and target formats used so far (made on first use).
    pipelines: std::sync::Mutex<std::collections::HashMap<(Variant, wgpu::TextureFormat), wgpu::RenderPipeline>>,
    volume_sampler: wgpu::Sampler,
    /// A 1×1 occupancy for frames without skipping.
    no_skip: wgpu::Texture,
    /// A 1×1 backdrop (no geometry) for frames without one.
    no_backdrop: BackdropTexture,
    /// A lit 2×2×2 shadow grid for frames without shadows (tiers with 3D textures).
    no_shadow: Option<ShadowTexture>,
}

/// A clamp-to-edge bilinear sampler.
pub(crate) fn linear_sampler(gpu: &Gpu, label: &str) -> wgpu::Sampler {
    gpu.device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some(label),
        address_mode_u: wgpu::AddressMode::ClampToEdge,
        address_mode_v: wgpu::AddressMode::ClampToEdge,
        address_mode_w: wgpu::AddressMode::ClampToEdge,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        ..Default::default()
    })
}

fn bind_layout(gpu: &Gpu, mosaic: bool) -> wgpu::BindGroupLayout {
    let what = if mosaic { "mosaic" } else { "3D texture" };
    let dim = if mosaic { wgpu::TextureViewDimension::D2Array } else { wgpu::TextureViewDimension::D3 };
    let mut entries = vec![
        // The vertex stage projects the box with the camera.
        wgpu::BindGroupLayoutEntry { visibility: wgpu::ShaderStages::VERTEX_FRAGMENT, ..uniform_entry(0) },
        texture_entry(1, dim),
        sampler_entry(2),
        uniform_entry(3),
        texture_entry(5, wgpu::TextureViewDimension::D2),
        texture_entry_unfilterable(7, wgpu::TextureViewDimension::D2),
        texture_entry_unfilterable(8, wgpu::TextureViewDimension::D2),
        texture_entry_unfilterable(9, wgpu::TextureViewDimension::D2),
    ];
    // The shadow grid, where the tier has 3D textures.
    if gpu.tier().has_3d_textures() {
        entries.push(texture_entry(10, wgpu::TextureViewDimension::D3));
    }
    gpu.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(&format!("volume ray-cast bindings ({what})")),
        entries: &entries,
    })
}

fn pipeline(
    gpu: &Gpu,
    v: Variant,
    format: wgpu::TextureFormat,
    layout: &wgpu::BindGroupLayout,
) -> wgpu::RenderPipeline {
    let what = format!(
        "{}, mode {}{}{}{}{}{}{}, {format:?}",
        if v.mosaic { "mosaic" } else { "3D texture" },
        v.mode,
        if v.tf2d { ", 2D transfer function" } else { "" },
        if v.shadow { ", shadows" } else { "" },
        if v.shade { ", shaded" } else { "" },
        if v.skip { ", skipping" } else { "" },
        if v.clip { ", clipped" } else { "" },
        if v.backdrop { ", backdrop" } else { "" }
    );
    let module = gpu.device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(&format!("raycast.wgsl ({what})")),
        source: wgpu::ShaderSource::Wgsl(raycast_wgsl_variant(v).into()),
    });
    let pl = gpu.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(&format!("volume ray-cast layout ({what})")),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    let label = format!("volume ray-cast pipeline ({what})");
    if v.backdrop {
        // The backdrop shows wherever rays miss the box: every pixel.
        return fullscreen_pipeline(&gpu.device, &label, &pl, &module, "fs_main", &[format]);
    }
    // Else the box's back faces: only pixels whose rays meet the box.
    gpu.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(&label),
        layout: Some(&pl),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_box"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState {
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: Some(wgpu::Face::Front),
            ..Default::default()
        },
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

impl VolumeRaycaster {
    /// Builds the pipelines (the 3D-texture one where the tier has 3D
    /// textures); fails (not panics) on a validation error.
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        gpu.scoped("volume ray-cast layouts", || VolumeRaycaster {
            texture3d: gpu.tier().has_3d_textures().then(|| bind_layout(gpu, false)),
            mosaic: bind_layout(gpu, true),
            pipelines: Default::default(),
            volume_sampler: linear_sampler(gpu, "volume sampler"),
            no_skip: occupancy_texture(gpu, 1, 1).expect("a 1×1 texture"),
            no_backdrop: BackdropTexture::new(
                gpu,
                &Backdrop { width: 1, height: 1, depth: vec![f32::INFINITY], color: vec![[0, 0, 0, 255]] },
            )
            .expect("a 1×1 backdrop"),
            no_shadow: gpu.tier().has_3d_textures().then(|| {
                let lit = ShadowGrid { dims: [2; 3], light: glam::Vec3::Y, transmittance: vec![255; 8] };
                ShadowTexture::new(gpu, &lit).expect("a 2×2×2 shadow grid")
            }),
        })
    }

    /// The pipeline of variant `v` drawing `format` (made, checked, on first use).
    fn pipeline(
        &self,
        gpu: &Gpu,
        v: Variant,
        format: wgpu::TextureFormat,
        layout: &wgpu::BindGroupLayout,
    ) -> Result<wgpu::RenderPipeline, GpuError> {
        let mut map = self.pipelines.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = map.get(&(v, format)) {
            return Ok(p.clone());
        }
        let p = gpu.scoped("volume ray-cast pipeline", || pipeline(gpu, v, format, layout))?;
        map.insert((v, format), p.clone());
        Ok(p)
    }

    /// The bind group layout for `vol`'s layout.
    fn for_volume(&self, vol: &VolumeTexture) -> Result<&wgpu::BindGroupLayout, GpuError> {
        match vol.layout {
            VolumeLayout::Mosaic(_) => Ok(&self.mosaic),
            VolumeLayout::Texture3d => self.texture3d.as_ref().ok_or_else(|| {
                GpuError::Unsupported("this tier has no 3D textures: upload the volume as a mosaic".into())
            }),
        }
    }

    /// Uploads the transfer-function tables of `settings` for `vol` (the 1D
    /// table and, where the function has one, the 2D table).
    pub fn lut_table(
        &self,
        gpu: &Gpu,
        vol: &VolumeTexture,
        settings: &RaycastSettings,
    ) -> Result<TransferTables, GpuError> {
        lut_table(gpu, vol.range, settings)
    }

    /// Makes `frame` ready to draw `inputs` with `settings` into targets of
    /// `format`: the settings are written into its uniform buffer, the
    /// pipeline of their [`Variant`] is looked up, and the bind group is made
    /// again only when `frame` is `None` or bound other textures.
    pub fn prepare(
        &self,
        gpu: &Gpu,
        frame: &mut Option<RaycastBind>,
        inputs: &crate::VolumeInputs<'_>,
        settings: &RaycastSettings,
        format: wgpu::TextureFormat,
    ) -> Result<(), GpuError> {
        let crate::VolumeInputs { vol, lut, skip, backdrop, shadow } = *inputs;
        let mut params = params(vol, settings);
        if let Some(sh) = shadow {
            params.shadow = [sh.light.x, sh.light.y, sh.light.z, 1.0];
        }
        if settings.mode == mobivis_data::RenderMode::Composite && settings.tf.tf2d.is_some() {
            let size = lut.table2d.size();
            if lut.gradient_max <= 0.0 {
                return Err(GpuError::Unsupported(
                    "the transfer function has a 2D table but the tables bound were made without it".into(),
                ));
            }
            params.gradop[1] = lut.gradient_max;
            params.gradop[2] = size.width as f32;
            params.gradop[3] = size.height as f32;
        }
        if backdrop.is_some() {
            params.clip[2] = 1.0;
        }
        if let Some(sk) = skip {
            let [x, y, z] = sk.bricks;
            params.skip = [x as f32, y as f32, z as f32, 1.0];
            params.brick = [sk.brick as f32, 0.0, 0.0, 0.0];
        }
        if shadow.is_some() && !gpu.tier().has_3d_textures() {
            return Err(GpuError::Unsupported("volume shadows need 3D textures".into()));
        }
        let layout = self.for_volume(vol)?;
        let variant = Variant::of(vol, settings, skip.is_some(), backdrop.is_some(), shadow.is_some());
        let pipeline = self.pipeline(gpu, variant, format, layout)?;
        let bound = Bound::of(inputs);
        if let Some(f) = frame.as_mut().filter(|f| f.bound == bound) {
            gpu.queue.write_buffer(&f.buffer, 0, bytemuck::bytes_of(&params));
            (f.variant, f.format, f.pipeline) = (variant, format, pipeline);
            return Ok(());
        }
        let buffer = gpu.scoped("volume ray-cast params", || {
            use wgpu::util::DeviceExt;
            gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("volume ray-cast params"),
                contents: bytemuck::bytes_of(&params),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            })
        })?;
        let group = self.bind_group(gpu, inputs, layout, &buffer)?;
        *frame = Some(RaycastBind { group, variant, format, buffer, pipeline, bound });
        Ok(())
    }

    /// The bind group of `inputs` with the uniform `buffer`.
    fn bind_group(
        &self,
        gpu: &Gpu,
        inputs: &crate::VolumeInputs<'_>,
        layout: &wgpu::BindGroupLayout,
        buffer: &wgpu::Buffer,
    ) -> Result<wgpu::BindGroup, GpuError> {
        let crate::VolumeInputs { vol, lut, skip, backdrop, shadow } = *inputs;
        let bd = backdrop.unwrap_or(&self.no_backdrop);
        let view = |t: &wgpu::Texture, label: &str| {
            t.create_view(&wgpu::TextureViewDescriptor { label: Some(label), ..Default::default() })
        };
        let (bd_depth, bd_color) = (view(&bd.depth, "backdrop depth view"), view(&bd.color, "backdrop colour view"));
        let table2d = view(&lut.table2d, "2D transfer-function view");
        let occ_view = view(skip.map_or(&self.no_skip, |s| &s.texture), "brick occupancy view");
        // The shadow grid where the layout has its binding (a lit one without shadows).
        let shadow_view = shadow
            .or(self.no_shadow.as_ref())
            .map(|sh| view(&sh.texture, "volume shadow view"))
            .filter(|_| gpu.tier().has_3d_textures());
        gpu.scoped("volume ray-cast bind group", || {
            let mut entries = vec![
                wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&vol.view) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&self.volume_sampler) },
                wgpu::BindGroupEntry { binding: 3, resource: lut.lut.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::TextureView(&occ_view) },
                wgpu::BindGroupEntry { binding: 7, resource: wgpu::BindingResource::TextureView(&bd_depth) },
                wgpu::BindGroupEntry { binding: 8, resource: wgpu::BindingResource::TextureView(&bd_color) },
                wgpu::BindGroupEntry { binding: 9, resource: wgpu::BindingResource::TextureView(&table2d) },
            ];
            if let Some(sh) = shadow_view.as_ref() {
                entries.push(wgpu::BindGroupEntry { binding: 10, resource: wgpu::BindingResource::TextureView(sh) });
            }
            gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("volume ray-cast bind group"),
                layout,
                entries: &entries,
            })
        })
    }

    /// Records the ray-cast pass of `frame` (made ready by [`Self::prepare`]
    /// for the volume `vol`) into `enc`, drawing into `target` (cleared to
    /// opaque black first). Records only: the caller submits.
    pub fn record(
        &self,
        enc: &mut FrameEncoder,
        target: TargetView<'_>,
        vol: &VolumeTexture,
        frame: &RaycastBind,
    ) -> Result<(), GpuError> {
        if frame.variant.mosaic != matches!(vol.layout, VolumeLayout::Mosaic(_)) {
            return Err(GpuError::Unsupported("the bind group was made for another volume layout".into()));
        }
        if frame.format != target.format {
            return Err(GpuError::Unsupported(format!(
                "the frame was prepared for {:?} targets, not {:?}",
                frame.format, target.format
            )));
        }
        let ts = enc.timer.pass("raycast");
        let mut pass =
            color_pass(&mut enc.encoder, "volume ray cast", target.view, wgpu::LoadOp::Clear(wgpu::Color::BLACK), ts);
        pass.set_pipeline(&frame.pipeline);
        pass.set_bind_group(0, &frame.group, &[]);
        // A fullscreen triangle with a backdrop, else the box's 12 triangles.
        pass.draw(if frame.variant.backdrop { 0..3 } else { 0..36 }, 0..1);
        Ok(())
    }
}

pub(crate) fn params(vol: &VolumeTexture, s: &RaycastSettings) -> Params {
    let gradop = s.tf.gradient_table();
    let analytic = s.analytic(vol.range);
    let pieces = |f: &dyn Fn(&mobivis_data::transfer::AnalyticTf) -> &[mobivis_data::transfer::Piece],
                  g: &dyn Fn(&mobivis_data::transfer::Piece) -> [f32; 4]| {
        std::array::from_fn(|i| analytic.as_ref().and_then(|a| f(a).get(i)).map_or([0.0; 4], g))
    };
    let rp = s.camera.ray_params(s.width, s.height);
    let ext = vol.extent;
    let d = vol.dims;
    let span = (vol.range.1 - vol.range.0).max(1e-20);
    let (wlo, whi) = s.window;
    let diag = ext.length();
    let max_samples = ((diag / s.step).ceil() as u32).saturating_add(2).min(1 << 20);
    let v4 = |v: glam::Vec3, w: f32| [v.x, v.y, v.z, w];
    Params {
        eye: v4(rp.eye, if rp.ortho { 1.0 } else { 0.0 }),
        forward: v4(rp.forward, s.step),
        right: v4(rp.right, s.width as f32),
        up: v4(rp.up, s.height as f32),
        half_extent: v4(ext * 0.5, 0.0),
        inv_extent: v4(glam::Vec3::ONE / ext, 0.0),
        texel: [1.0 / d[0] as f32, 1.0 / d[1] as f32, 1.0 / d[2] as f32, 0.0],
        spacing: v4(vol.spacing, gradient_epsilon(vol.range, vol.spacing.min_element())),
        value: [vol.encoding.scale, vol.encoding.offset, vol.range.0, 1.0 / span],
        window: [wlo, 1.0 / (whi - wlo).max(1e-20), s.iso, 0.0],
        light: [s.lighting.ambient, s.lighting.diffuse, s.lighting.specular, s.lighting.shininess],
        iso_color: [s.iso_color[0], s.iso_color[1], s.iso_color[2], 1.0],
        flags: [s.mode.index(), s.jitter as u32, s.tf.shade as u32, max_samples],
        lut: [LUT_SIZE as f32, if rp.right.cross(rp.up).dot(rp.forward) > 0.0 { 1.0 } else { 0.0 }, 0.0, 0.0],
        mosaic: match vol.layout {
            VolumeLayout::Mosaic(m) => {
                let (tw, th) = m.tile();
                [m.tiles_x as f32, m.per_page as f32, tw as f32, th as f32]
            }
            VolumeLayout::Texture3d => [0.0; 4],
        },
        mosaic_page: match vol.layout {
            VolumeLayout::Mosaic(m) => [m.width as f32, m.height as f32, m.dims[2] as f32, m.channels as f32],
            VolumeLayout::Texture3d => [0.0; 4],
        },
        channels: match vol.texel_format {
            TexelFormat::Block(c) if c.is_rgb() => [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0, 0.0],
            _ => [1.0, 0.0, 0.0, 0.0],
        },
        // A 3D texture's width and height padded to whole blocks: the
        // volume is the texture's first dims[0] × dims[1] texels.
        tc_scale: [d[0] as f32 / vol.size[0] as f32, d[1] as f32 / vol.size[1] as f32, 1.0, 0.0],
        skip: [1.0, 1.0, 1.0, 0.0],
        brick: [1.0, 0.0, 0.0, 0.0],
        clip: [
            s.clip.planes.len().min(MAX_CLIP_PLANES) as f32,
            if s.clip.crop.is_some() { 1.0 } else { 0.0 },
            0.0,
            s.sampling.offset(),
        ],
        crop_lo: s.clip.crop.map_or([0.0; 4], |(lo, _)| v4(lo, 0.0)),
        crop_hi: s.clip.crop.map_or([0.0; 4], |(_, hi)| v4(hi, 0.0)),
        planes: std::array::from_fn(|i| s.clip.planes.get(i).map_or([0.0; 4], |pl| v4(pl.normal, pl.offset))),
        // y, z, w: the 2D table's top gradient and size (bind_with sets them).
        gradop: [gradop.as_ref().map_or(1.0, |g| g.1), 1.0, 2.0, 2.0],
        gradop_table: std::array::from_fn(|i| std::array::from_fn(|k| gradop.as_ref().map_or(1.0, |g| g.0[4 * i + k]))),
        tf_base: analytic.as_ref().map_or([0.0; 4], |a| a.base),
        tf_counts: analytic
            .as_ref()
            .map_or([0.0, 0.0, 1.0, 0.0], |a| [a.color.len() as f32, a.opacity.len() as f32, a.step_voxels, 0.0]),
        tf_cx: pieces(&|a| &a.color, &|p| [p.x, p.inv, 0.0, 0.0]),
        tf_cd: pieces(&|a| &a.color, &|p| [p.delta[0], p.delta[1], p.delta[2], 0.0]),
        tf_a: pieces(&|a| &a.opacity, &|p| [p.x, p.inv, p.delta[0], 0.0]),
        shadow: [0.0, 1.0, 0.0, 0.0],
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn params_are_std140_sized() {
        assert_eq!(
            std::mem::size_of::<super::Params>(),
            (27 + super::MAX_CLIP_PLANES
                + mobivis_data::transfer::GRADIENT_TABLE_SIZE / 4
                + 3 * (super::MAX_ANALYTIC_POINTS - 1))
                * 16
        );
    }
}
