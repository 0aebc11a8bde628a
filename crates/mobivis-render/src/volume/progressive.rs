//! Adaptive and progressive volume frames: the GPU side of
//! [`mobivis_data::quality::QualityController`]. An interactive frame ray
//! casts at reduced resolution and is upsampled (bilinear) into the output;
//! a refinement pass ray casts at full resolution with its sample offset
//! and is blended into the output as the running mean of the passes
//! (blend constant `1 / (pass + 1)`).

use mobivis_data::RaycastSettings;
use mobivis_data::quality::FramePlan;
use mobivis_gpu::{Gpu, GpuError, GpuTimer, OffscreenTarget, wgpu};

use crate::frame::{FrameStats, VolumeInputs, submit_volume_frame};
use crate::fullscreen::{fullscreen_pipeline_blend, sampler_entry, texture_entry};
use crate::volume::{VolumeRaycaster, linear_sampler};

const PRESENT_WGSL: &str = "
struct VsOut {
    @builtin(position) pos: vec4f,
    @location(0) uv: vec2f,
};

@group(0) @binding(0) var src: texture_2d<f32>;
@group(0) @binding(1) var src_sampler: sampler;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> VsOut {
    let uv = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return VsOut(vec4f(uv * 2.0 - 1.0, 0.0, 1.0), vec2f(uv.x, 1.0 - uv.y));
}

@fragment
fn fs_main(v: VsOut) -> @location(0) vec4f {
    return textureSampleLevel(src, src_sampler, v.uv, 0.0);
}
";

/// What one frame of [`ProgressiveRenderer::render`] did.
#[derive(Debug, Clone)]
pub struct RefineFrame {
    /// Its cost (ray cast and present; `samples` of the rendered resolution).
    pub stats: FrameStats,
    /// The plan it rendered.
    pub plan: FramePlan,
    /// Whether the output now holds the converged still image.
    pub converged: bool,
}

/// Renders [`FramePlan`]s into a full-resolution output.
#[derive(Debug)]
pub struct ProgressiveRenderer {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// The reduced-resolution target of interactive frames (re-made when the scale changes).
    low: Option<OffscreenTarget>,
    /// A full-resolution refinement pass.
    pass: OffscreenTarget,
    /// What to show: the latest interactive frame, or the mean of the passes so far.
    pub output: OffscreenTarget,
}

impl ProgressiveRenderer {
    /// A renderer for `width × height` output.
    pub fn new(gpu: &Gpu, width: u32, height: u32) -> Result<Self, GpuError> {
        let module = gpu.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("present.wgsl (upsample / accumulate)"),
            source: wgpu::ShaderSource::Wgsl(PRESENT_WGSL.into()),
        });
        let layout = gpu.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("present bindings"),
            entries: &[texture_entry(0, wgpu::TextureViewDimension::D2), sampler_entry(1)],
        });
        let pl = gpu.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("present layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        // out = src · w + out · (1 − w), w the blend constant.
        let mean = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::Constant,
            dst_factor: wgpu::BlendFactor::OneMinusConstant,
            operation: wgpu::BlendOperation::Add,
        };
        let pipeline = gpu.scoped("present pipeline", || {
            fullscreen_pipeline_blend(
                &gpu.device,
                "present pipeline (upsample / accumulate)",
                &pl,
                &module,
                "fs_main",
                &[OffscreenTarget::FORMAT],
                Some(wgpu::BlendState { color: mean, alpha: mean }),
            )
        })?;
        Ok(ProgressiveRenderer {
            pipeline,
            layout,
            sampler: linear_sampler(gpu, "present sampler"),
            low: None,
            pass: OffscreenTarget::new(gpu, width, height, "refinement pass")?,
            output: OffscreenTarget::new(gpu, width, height, "progressive output")?,
        })
    }

    /// The image of the frame `plan` as rendered: an interactive frame's
    /// reduced-resolution target (what a remote client upsamples itself,
    /// at a fraction of the bytes), else [`Self::output`].
    pub fn rendered(&self, plan: &FramePlan) -> &OffscreenTarget {
        match (&self.low, plan.interactive) {
            (Some(low), true) => low,
            _ => &self.output,
        }
    }

    /// Renders `plan` of `settings` (whose width and height are the full
    /// resolution) into [`Self::output`] and waits for it.
    pub fn render(
        &mut self,
        gpu: &Gpu,
        caster: &VolumeRaycaster,
        inputs: &VolumeInputs<'_>,
        settings: &RaycastSettings,
        plan: &FramePlan,
    ) -> Result<RefineFrame, GpuError> {
        let (w, h) = (self.output.width, self.output.height);
        if (settings.width, settings.height) != (w, h) {
            return Err(GpuError::Unsupported(format!(
                "the settings are {}×{}, the progressive output {w}×{h}",
                settings.width, settings.height
            )));
        }
        let mut s = settings.clone();
        s.width = plan.width.clamp(1, w);
        s.height = plan.height.clamp(1, h);
        s.sampling = plan.sampling;
        if plan.interactive && self.low.as_ref().is_none_or(|t| (t.width, t.height) != (s.width, s.height)) {
            self.low = Some(OffscreenTarget::new(gpu, s.width, s.height, "interactive frame")?);
        }
        let src = match (&self.low, plan.interactive) {
            (Some(low), true) => low,
            _ => &self.pass,
        };
        let bind = caster.bind_inputs(gpu, inputs, &s)?;
        let src_view = src
            .texture
            .create_view(&wgpu::TextureViewDescriptor { label: Some("present source"), ..Default::default() });
        let present = gpu.scoped("present bind group", || {
            gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("present bind group"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&src_view) },
                    wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(&self.sampler) },
                ],
            })
        })?;
        let mut timer = GpuTimer::new(gpu, 2);
        let mut enc =
            gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("progressive frame") });
        caster.record(&mut enc, src, inputs.vol, &bind, &mut timer)?;
        {
            let weight = plan.blend_weight() as f64;
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("present"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.output.view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Load, store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: timer.pass("present"),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_blend_constant(wgpu::Color { r: weight, g: weight, b: weight, a: weight });
            pass.set_bind_group(0, &present, &[]);
            pass.draw(0..3, 0..1);
        }
        let stats = submit_volume_frame(gpu, enc, timer, "progressive frame", inputs.vol.extent, &s)?;
        Ok(RefineFrame { stats, plan: *plan, converged: plan.converges() })
    }
}
