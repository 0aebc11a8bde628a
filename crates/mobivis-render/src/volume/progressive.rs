//! Adaptive and progressive volume frames: the GPU side of
//! [`mobivis_data::quality::QualityController`]. An interactive frame ray
//! casts at reduced resolution and is upsampled (bilinear) into the output;
//! a refinement pass ray casts at full resolution with its sample offset
//! and is blended into the output as the running mean of the passes
//! (blend constant `1 / (pass + 1)`).

use mobivis_data::RaycastSettings;
use mobivis_data::quality::FramePlan;
use mobivis_gpu::{FrameEncoder, Gpu, GpuError, OffscreenTarget, TargetView, wgpu};

use crate::frame::{FrameStats, VolumeInputs, submit_frame};
use crate::fullscreen::{color_pass, fullscreen_pipeline_blend, sampler_entry, texture_entry};
use crate::volume::{RaycastBind, VolumeRaycaster, linear_sampler};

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
    /// Its cost (ray cast and present).
    pub stats: FrameStats,
    /// The plan it rendered.
    pub plan: FramePlan,
    /// Whether the output now holds the converged still image.
    pub converged: bool,
}

/// Renders [`FramePlan`]s into a full-resolution output. Everything a frame
/// binds is kept from frame to frame: the ray caster's uniforms and bind
/// groups per source target, the present bind groups.
#[derive(Debug)]
pub struct ProgressiveRenderer {
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    /// The present pipelines per target format (made on first use).
    pipelines: std::collections::HashMap<(wgpu::TextureFormat, bool), wgpu::RenderPipeline>,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// The reduced-resolution target of interactive frames (re-made when
    /// the scale changes), its ray-cast frame and present bind group.
    low: Option<Source>,
    /// A full-resolution refinement pass.
    pass: Source,
    /// What to show: the latest interactive frame, or the mean of the passes so far.
    pub output: OffscreenTarget,
    /// The output as a source, for [`Self::record_blit`].
    output_group: wgpu::BindGroup,
}

/// A target the ray caster draws into and the present pass reads.
#[derive(Debug)]
struct Source {
    target: OffscreenTarget,
    frame: Option<RaycastBind>,
    group: wgpu::BindGroup,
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
        let pipeline_layout = gpu.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("present layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let sampler = linear_sampler(gpu, "present sampler");
        let pass = source(gpu, &layout, &sampler, width, height, "refinement pass")?;
        let output = OffscreenTarget::new(gpu, width, height, "progressive output")?;
        let output_group = present_group(gpu, &layout, &sampler, &output)?;
        let mut pr = ProgressiveRenderer {
            module,
            pipeline_layout,
            pipelines: Default::default(),
            layout,
            sampler,
            low: None,
            pass,
            output,
            output_group,
        };
        pr.pipeline(gpu, OffscreenTarget::FORMAT, true)?;
        Ok(pr)
    }

    /// The present pipeline into `format`, blending by the blend constant
    /// (`blend`) or copying.
    fn pipeline(
        &mut self,
        gpu: &Gpu,
        format: wgpu::TextureFormat,
        blend: bool,
    ) -> Result<&wgpu::RenderPipeline, GpuError> {
        if !self.pipelines.contains_key(&(format, blend)) {
            // out = src · w + out · (1 − w), w the blend constant.
            let mean = wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::Constant,
                dst_factor: wgpu::BlendFactor::OneMinusConstant,
                operation: wgpu::BlendOperation::Add,
            };
            let p = gpu.scoped("present pipeline", || {
                fullscreen_pipeline_blend(
                    &gpu.device,
                    &format!("present pipeline ({}, {format:?})", if blend { "upsample / accumulate" } else { "blit" }),
                    &self.pipeline_layout,
                    &self.module,
                    "fs_main",
                    &[format],
                    blend.then_some(wgpu::BlendState { color: mean, alpha: mean }),
                )
            })?;
            self.pipelines.insert((format, blend), p);
        }
        self.pipelines
            .get(&(format, blend))
            .ok_or_else(|| GpuError::Unsupported("the present pipeline was not made".into()))
    }

    /// The image of the frame `plan` as rendered: an interactive frame's
    /// reduced-resolution target (what a remote client upsamples itself,
    /// at a fraction of the bytes), else [`Self::output`].
    pub fn rendered(&self, plan: &FramePlan) -> &OffscreenTarget {
        match (&self.low, plan.interactive) {
            (Some(low), true) => &low.target,
            _ => &self.output,
        }
    }

    /// Records `plan` of `settings` (whose width and height are the full
    /// resolution) into `enc`: the ray cast into its source target, then
    /// the present pass into [`Self::output`]. Records only: the caller
    /// submits (see [`Self::render`] for the native driver).
    pub fn record(
        &mut self,
        gpu: &Gpu,
        enc: &mut FrameEncoder,
        caster: &VolumeRaycaster,
        inputs: &VolumeInputs<'_>,
        settings: &RaycastSettings,
        plan: &FramePlan,
    ) -> Result<(), GpuError> {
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
        if plan.interactive
            && self.low.as_ref().is_none_or(|l| (l.target.width, l.target.height) != (s.width, s.height))
        {
            self.low = Some(source(gpu, &self.layout, &self.sampler, s.width, s.height, "interactive frame")?);
        }
        self.pipeline(gpu, OffscreenTarget::FORMAT, true)?;
        let src = match (self.low.as_mut(), plan.interactive) {
            (Some(low), true) => low,
            _ => &mut self.pass,
        };
        caster.prepare(gpu, &mut src.frame, inputs, &s, src.target.format)?;
        let frame = src.frame.as_ref().ok_or_else(|| GpuError::Unsupported("no ray-cast frame".into()))?;
        caster.record(enc, src.target.target(), inputs.vol, frame)?;
        let weight = plan.blend_weight() as f64;
        let group = &src.group;
        let pipeline = &self.pipelines[&(OffscreenTarget::FORMAT, true)];
        let ts = enc.timer.pass("present");
        let mut pass = color_pass(&mut enc.encoder, "present", &self.output.view, wgpu::LoadOp::Load, ts);
        pass.set_pipeline(pipeline);
        pass.set_blend_constant(wgpu::Color { r: weight, g: weight, b: weight, a: weight });
        pass.set_bind_group(0, group, &[]);
        pass.draw(0..3, 0..1);
        Ok(())
    }

    /// Records a copy of [`Self::output`] into `target` (a canvas's surface
    /// texture, a host's texture of any format), scaled bilinearly to its
    /// size. Records only.
    pub fn record_blit(
        &mut self,
        gpu: &Gpu,
        enc: &mut wgpu::CommandEncoder,
        target: TargetView<'_>,
    ) -> Result<(), GpuError> {
        self.pipeline(gpu, target.format, false)?;
        let pipeline = &self.pipelines[&(target.format, false)];
        let mut pass = color_pass(enc, "blit output", target.view, wgpu::LoadOp::Clear(wgpu::Color::BLACK), None);
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &self.output_group, &[]);
        pass.draw(0..3, 0..1);
        Ok(())
    }

    /// Renders `plan` of `settings` (whose width and height are the full
    /// resolution) into [`Self::output`] and waits for it (the native driver
    /// of [`Self::record`]).
    pub fn render(
        &mut self,
        gpu: &Gpu,
        caster: &VolumeRaycaster,
        inputs: &VolumeInputs<'_>,
        settings: &RaycastSettings,
        plan: &FramePlan,
    ) -> Result<RefineFrame, GpuError> {
        let mut enc = FrameEncoder::new(gpu, "progressive frame", 2);
        self.record(gpu, &mut enc, caster, inputs, settings, plan)?;
        let stats = submit_frame(gpu, enc, "progressive frame")?;
        Ok(RefineFrame { stats, plan: *plan, converged: plan.converges() })
    }
}

/// A source target of `width × height` and its present bind group.
fn source(
    gpu: &Gpu,
    layout: &wgpu::BindGroupLayout,
    sampler: &wgpu::Sampler,
    width: u32,
    height: u32,
    label: &str,
) -> Result<Source, GpuError> {
    let target = OffscreenTarget::new(gpu, width, height, label)?;
    let group = present_group(gpu, layout, sampler, &target)?;
    Ok(Source { target, frame: None, group })
}

/// The present pass's bind group reading `src`.
fn present_group(
    gpu: &Gpu,
    layout: &wgpu::BindGroupLayout,
    sampler: &wgpu::Sampler,
    src: &OffscreenTarget,
) -> Result<wgpu::BindGroup, GpuError> {
    gpu.scoped("present bind group", || {
        gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("present bind group"),
            layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&src.view) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(sampler) },
            ],
        })
    })
}
