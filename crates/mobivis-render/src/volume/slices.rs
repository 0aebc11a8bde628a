//! Slice-based volume rendering — the fallback of devices where a
//! per-fragment ray loop is too slow — and the MPR view.
//!
//! - **2D axis-aligned stacks** ([`SliceVolume::Stacks`]): the volume in
//!   three mosaics, one per axis (the classic three stacks: 3× the memory),
//!   each slice a rectangle at its voxel centres sampling its own tile
//!   bilinearly; the stack across the view's dominant axis is drawn back to
//!   front.
//! - **3D view-aligned slices** ([`SliceVolume::ViewAligned`]): planes
//!   perpendicular to the view, the ray caster's step apart, clipped to the
//!   box on the CPU, sampling the volume trilinearly (3D texture or mosaic).
//!
//! Composite blends premultiplied colour back to front with the opacity
//! corrected to the distance between slices along each pixel's ray; MIP and
//! MinIP use the blend's max and min — for MinIP the plain minimum over the
//! box (the ray caster's MinIP with no object threshold: the threshold
//! needs each ray's first and last sample inside the object, which a blend
//! cannot know). Average and isosurface need the ray caster. [`SliceRenderer::mpr`] renders one plane with a grey window.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use mobivis_data::slices::{MprPlane, SlicePolygon, axis_stack, dominant_axis, view_aligned};
use mobivis_data::{Lighting, RaycastSettings, RenderMode, TransferFunction, Volume};
use mobivis_gpu::{FrameEncoder, Gpu, GpuError, OffscreenTarget, wgpu};

use super::{Params, VolumeLayout, VolumeTexture, linear_sampler, lut_table, params, raycast_wgsl};
use crate::frame::{FrameStats, submit_frame};
use crate::fullscreen::color_pass;

/// The WGSL of the slice and MPR passes (appended to [`raycast_wgsl`]).
pub const SLICES_WGSL: &str = include_str!("slices.wgsl");

/// Most view-aligned planes per frame.
pub const MAX_PLANES: usize = 8192;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SliceParams {
    perm: [u32; 4],
    normal: [f32; 4],
    mpr_origin: [f32; 4],
    mpr_right: [f32; 4],
    mpr_up: [f32; 4],
}

/// A volume ready for a slice renderer.
#[derive(Debug)]
pub enum SliceVolume {
    /// Three mosaics: the volume with axis `a` last, for `a` = x, y, z (the
    /// z stack is the volume as loaded).
    Stacks(Box<[VolumeTexture; 3]>),
    /// One texture (3D or mosaic) sampled by view-aligned planes.
    ViewAligned(Box<VolumeTexture>),
}

/// The texture axes of the stack across `a`: the two others in cyclic order, then `a`.
fn stack_order(a: usize) -> [usize; 3] {
    [(a + 1) % 3, (a + 2) % 3, a]
}

impl SliceVolume {
    /// Builds the three stacks of `vol` with `upload` (which uploads a
    /// volume as a mosaic; called once per axis on the permuted volume).
    pub fn stacks(
        vol: &Volume,
        mut upload: impl FnMut(&Volume) -> Result<VolumeTexture, GpuError>,
    ) -> Result<SliceVolume, GpuError> {
        let x = upload(&vol.permute_axes(stack_order(0)))?;
        let y = upload(&vol.permute_axes(stack_order(1)))?;
        let z = upload(vol)?;
        for t in [&x, &y, &z] {
            if !matches!(t.layout, VolumeLayout::Mosaic(_)) {
                return Err(GpuError::Unsupported(
                    "2D slice stacks are mosaics: upload them with --path mosaic".into(),
                ));
            }
        }
        Ok(SliceVolume::Stacks(Box::new([x, y, z])))
    }

    /// The texture whose geometry is the volume's (the z stack, or the one texture).
    pub fn main(&self) -> &VolumeTexture {
        match self {
            SliceVolume::Stacks(s) => &s[2],
            SliceVolume::ViewAligned(t) => t.as_ref(),
        }
    }

    /// Bytes on the GPU (all three stacks).
    pub fn gpu_bytes(&self) -> u64 {
        match self {
            SliceVolume::Stacks(s) => s.iter().map(VolumeTexture::gpu_bytes).sum(),
            SliceVolume::ViewAligned(t) => t.gpu_bytes(),
        }
    }
}

/// Pipelines of one texture layout.
#[derive(Debug)]
struct Pipelines {
    layout: wgpu::BindGroupLayout,
    over: wgpu::RenderPipeline,
    max: wgpu::RenderPipeline,
    min: wgpu::RenderPipeline,
    fill: wgpu::RenderPipeline,
    mpr: wgpu::RenderPipeline,
}

/// The slice renderers and the MPR pass, for 3D textures (where the tier
/// has them) and mosaics.
#[derive(Debug)]
pub struct SliceRenderer {
    texture3d: Option<Pipelines>,
    mosaic: Pipelines,
    volume_sampler: wgpu::Sampler,
}

fn entry(binding: u32, visibility: wgpu::ShaderStages, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry { binding, visibility, ty, count: None }
}

fn pipelines(gpu: &Gpu, mosaic: bool) -> Pipelines {
    let what = if mosaic { "mosaic" } else { "3D texture" };
    let source = format!("{}\n{SLICES_WGSL}", raycast_wgsl(mosaic));
    let module = gpu.device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(&format!("slices.wgsl ({what})")),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let both = wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT;
    let uniform = wgpu::BindingType::Buffer {
        ty: wgpu::BufferBindingType::Uniform,
        has_dynamic_offset: false,
        min_binding_size: None,
    };
    let tex = |dim| wgpu::BindingType::Texture {
        sample_type: wgpu::TextureSampleType::Float { filterable: true },
        view_dimension: dim,
        multisampled: false,
    };
    let sampler = wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering);
    let dim = if mosaic { wgpu::TextureViewDimension::D2Array } else { wgpu::TextureViewDimension::D3 };
    let frag = wgpu::ShaderStages::FRAGMENT;
    let layout = gpu.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(&format!("slice bindings ({what})")),
        entries: &[
            entry(0, both, uniform),
            entry(1, frag, tex(dim)),
            entry(2, frag, sampler),
            entry(3, frag, uniform),
            entry(6, both, uniform),
        ],
    });
    let pl = gpu.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(&format!("slice pipeline layout ({what})")),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let vertex_attrs = [wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x3, offset: 0, shader_location: 0 }];
    let comp = |src, dst, op| wgpu::BlendComponent { src_factor: src, dst_factor: dst, operation: op };
    use wgpu::{BlendFactor as F, BlendOperation as O};
    let make = |name: &str, vs: &str, fs: &str, blend: Option<wgpu::BlendState>, vertices: bool| {
        let buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: 12,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &vertex_attrs,
        })];
        gpu.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(&format!("{name} ({what})")),
            layout: Some(&pl),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some(vs),
                compilation_options: Default::default(),
                buffers: if vertices { &buffers } else { &[] },
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some(fs),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: OffscreenTarget::FORMAT,
                    blend,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        })
    };
    let over =
        wgpu::BlendState { color: comp(F::One, F::OneMinusSrcAlpha, O::Add), alpha: comp(F::Zero, F::One, O::Add) };
    let extreme = |op| wgpu::BlendState { color: comp(F::One, F::One, op), alpha: comp(F::One, F::One, op) };
    Pipelines {
        over: make("composite slices", "vs_slice", "fs_slice", Some(over), true),
        max: make("maximum slices", "vs_slice", "fs_slice", Some(extreme(O::Max)), true),
        min: make("minimum slices", "vs_slice", "fs_slice", Some(extreme(O::Min)), true),
        fill: make("slice footprint fill", "vs_slice", "fs_box", None, true),
        mpr: make("MPR plane", "vs_main", "fs_mpr", None, false),
        layout,
    }
}

/// Records one render pass into `target` (cleared to black) with `draw`,
/// and runs it through the native driver ([`submit_frame`]): its pass
/// times and wall time.
fn one_pass(
    gpu: &Gpu,
    target: &OffscreenTarget,
    label: &str,
    timer_label: &str,
    draw: impl FnOnce(&mut wgpu::RenderPass<'_>),
) -> Result<FrameStats, GpuError> {
    let mut enc = FrameEncoder::new(gpu, label, 1);
    {
        let ts = enc.timer.pass(timer_label);
        let mut pass = color_pass(&mut enc.encoder, label, &target.view, wgpu::LoadOp::Clear(wgpu::Color::BLACK), ts);
        draw(&mut pass);
    }
    submit_frame(gpu, enc, label)
}

/// Pixels covered by the polygons in the image of `s` (the fragments a
/// slice frame shades).
fn fragments(polys: &[SlicePolygon], s: &RaycastSettings) -> u64 {
    let rp = s.camera.ray_params(s.width, s.height);
    let (w, h) = (s.width as f64, s.height as f64);
    let px = |v: Vec3| {
        let d = v - rp.eye;
        let mut x = d.dot(rp.right) / rp.right.length_squared();
        let mut y = d.dot(rp.up) / rp.up.length_squared();
        if !rp.ortho {
            let z = d.dot(rp.forward).max(1e-6);
            x /= z;
            y /= z;
        }
        (((x as f64) + 1.0) * 0.5 * w, ((y as f64) + 1.0) * 0.5 * h)
    };
    let area: f64 = polys
        .iter()
        .map(|p| {
            let q: Vec<(f64, f64)> = p.vertices.iter().map(|&v| px(v)).collect();
            let n = q.len();
            (0..n).map(|i| q[i].0 * q[(i + 1) % n].1 - q[(i + 1) % n].0 * q[i].1).sum::<f64>().abs() * 0.5
        })
        .sum();
    area.min(w * h * polys.len() as f64) as u64
}

impl SliceRenderer {
    /// Builds the pipelines (the 3D-texture ones where the tier has 3D textures).
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        gpu.scoped("slice pipelines", || SliceRenderer {
            texture3d: gpu.tier().has_3d_textures().then(|| pipelines(gpu, false)),
            mosaic: pipelines(gpu, true),
            volume_sampler: linear_sampler(gpu, "slice volume sampler"),
        })
    }

    fn for_texture(&self, t: &VolumeTexture) -> Result<&Pipelines, GpuError> {
        match t.layout {
            VolumeLayout::Mosaic(_) => Ok(&self.mosaic),
            VolumeLayout::Texture3d => self
                .texture3d
                .as_ref()
                .ok_or_else(|| GpuError::Unsupported("this tier has no 3D textures: use a mosaic".into())),
        }
    }

    fn bind(
        &self,
        gpu: &Gpu,
        tex: &VolumeTexture,
        lut: &wgpu::Buffer,
        p: &Params,
        sp: &SliceParams,
    ) -> Result<(wgpu::BindGroup, &Pipelines), GpuError> {
        use wgpu::util::DeviceExt;
        let pipes = self.for_texture(tex)?;
        let bind = gpu.scoped("slice bind group", || {
            let params = gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("slice ray params"),
                contents: bytemuck::bytes_of(p),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let slice = gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("slice params"),
                contents: bytemuck::bytes_of(sp),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("slice bind group"),
                layout: &pipes.layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&tex.view) },
                    wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&self.volume_sampler) },
                    wgpu::BindGroupEntry { binding: 3, resource: lut.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 6, resource: slice.as_entire_binding() },
                ],
            })
        })?;
        Ok((bind, pipes))
    }

    /// Renders one frame of `vol` with `s` into `target` (composite, MIP or
    /// MinIP; average and isosurface are refused) and waits for it.
    pub fn render(
        &self,
        gpu: &Gpu,
        vol: &SliceVolume,
        s: &RaycastSettings,
        target: &OffscreenTarget,
    ) -> Result<FrameStats, GpuError> {
        let mode = match s.mode {
            RenderMode::Composite => 0u32,
            RenderMode::Mip => 1,
            RenderMode::MinIp => 2,
            m => {
                return Err(GpuError::Unsupported(format!(
                    "{} needs the ray caster: the slice paths render composite, mip and minip (--path auto, 3d or mosaic)",
                    m.name()
                )));
            }
        };
        if mode == 0 && (s.tf.tf2d.is_some() || !s.tf.gradient_opacity.is_empty()) {
            return Err(GpuError::Unsupported(
                "gradient opacity and 2D transfer functions need the ray caster: slices have no gradient \
                 (--path auto, 3d or mosaic)"
                    .into(),
            ));
        }
        let main = vol.main();
        let rp = s.camera.ray_params(s.width, s.height);
        let (tex, polys, order, normal, spacing, label) = match vol {
            SliceVolume::Stacks(stacks) => {
                let a = dominant_axis(rp.forward);
                let polys: Vec<SlicePolygon> =
                    axis_stack(main.dims, main.extent, a, rp.forward).into_iter().map(|(_, p)| p).collect();
                let mut n = Vec3::ZERO;
                n[a] = 1.0;
                (&stacks[a], polys, stack_order(a), n, main.extent[a] / main.dims[a] as f32, "2D slice stack")
            }
            SliceVolume::ViewAligned(t) => {
                let (polys, step) = view_aligned(t.extent, rp.forward, s.step, MAX_PLANES);
                (t.as_ref(), polys, [0, 1, 2], rp.forward.normalize(), step, "view-aligned slices")
            }
        };
        let p = params(tex, s);
        let sp = SliceParams {
            perm: [order[0] as u32, order[1] as u32, order[2] as u32, mode],
            normal: [normal.x, normal.y, normal.z, spacing],
            mpr_origin: [0.0; 4],
            mpr_right: [0.0; 4],
            mpr_up: [0.0; 4],
        };
        let lut = lut_table(gpu, tex.range, s)?;
        let (bind, pipes) = self.bind(gpu, tex, &lut.lut, &p, &sp)?;
        let tris: Vec<[f32; 3]> = polys.iter().flat_map(|q| q.triangles()).flatten().map(|v| v.to_array()).collect();
        use wgpu::util::DeviceExt;
        let buffer = |label: &str, v: &[[f32; 3]]| {
            gpu.scoped(label, || {
                gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents: bytemuck::cast_slice(if v.is_empty() { &[[0.0f32; 3]] } else { v }),
                    usage: wgpu::BufferUsages::VERTEX,
                })
            })
        };
        let slices = buffer("slice vertices", &tris)?;
        let stats = one_pass(gpu, target, label, "slices", |pass| {
            pass.set_bind_group(0, &bind, &[]);
            if mode == 2 {
                // White where any slice lands, so the minimum starts at 1
                // inside the slices' footprint and the background stays black.
                pass.set_pipeline(&pipes.fill);
                pass.set_vertex_buffer(0, slices.slice(..));
                pass.draw(0..tris.len() as u32, 0..1);
            }
            pass.set_pipeline(match mode {
                0 => &pipes.over,
                1 => &pipes.max,
                _ => &pipes.min,
            });
            pass.set_vertex_buffer(0, slices.slice(..));
            pass.draw(0..tris.len() as u32, 0..1);
        })?;
        Ok(FrameStats { samples: Some(fragments(&polys, s)), ..stats })
    }

    /// Renders the MPR `plane` of `tex` (a `plane.width × plane.height`
    /// target) with the grey window `window` and waits for it.
    pub fn mpr(
        &self,
        gpu: &Gpu,
        tex: &VolumeTexture,
        plane: &MprPlane,
        window: (f32, f32),
        target: &OffscreenTarget,
    ) -> Result<FrameStats, GpuError> {
        if (target.width, target.height) != (plane.width, plane.height) {
            return Err(GpuError::Unsupported(format!(
                "the MPR plane is {}×{}, the target {}×{}",
                plane.width, plane.height, target.width, target.height
            )));
        }
        let s = RaycastSettings {
            mode: RenderMode::Mip,
            camera: plane.camera(),
            width: plane.width,
            height: plane.height,
            step: 1.0,
            step_voxels: 1.0,
            jitter: false,
            window,
            iso: window.0,
            iso_color: [1.0; 3],
            tf: TransferFunction::window_ramp(tex.range.0, tex.range.1),
            lighting: Lighting::default(),
            clip: Default::default(),
            sampling: Default::default(),
        };
        let p = params(tex, &s);
        let v4 = |v: Vec3, w: f32| [v.x, v.y, v.z, w];
        let sp = SliceParams {
            perm: [0, 1, 2, 1],
            normal: [0.0; 4],
            mpr_origin: v4(plane.origin, 0.0),
            mpr_right: v4(plane.right, plane.width as f32),
            mpr_up: v4(plane.up, plane.height as f32),
        };
        let lut = lut_table(gpu, tex.range, &s)?;
        let (bind, pipes) = self.bind(gpu, tex, &lut.lut, &p, &sp)?;
        let stats = one_pass(gpu, target, "MPR plane", "mpr", |pass| {
            pass.set_pipeline(&pipes.mpr);
            pass.set_bind_group(0, &bind, &[]);
            pass.draw(0..3, 0..1);
        })?;
        Ok(FrameStats { samples: Some(plane.width as u64 * plane.height as u64), ..stats })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn slice_shaders_validate_with_naga() {
        for mosaic in [false, true] {
            let src = format!("{}\n{}", super::raycast_wgsl(mosaic), super::SLICES_WGSL);
            crate::validate_wgsl(&src, if mosaic { "slices mosaic" } else { "slices 3d" });
        }
    }

    #[test]
    fn slice_params_are_std140_sized() {
        assert_eq!(std::mem::size_of::<super::SliceParams>(), 5 * 16);
    }
}
