//! Screen-space ambient occlusion for weak GPUs (Sunet & Vázquez 2016, and
//! beyond): Crytek, Alchemy, HBAO, StarCraft II and GTAO, each with every
//! optimization of the mobile study as a switch ([`AoSettings`]):
//!
//! - **inputs**: the scene's geometry pass (same vertex shader, material
//!   and normal-map code as the deferred renderer, `mesh.wgsl`) writing only
//!   what AO reads: normals as RGBA16F, RGBA8 or RG8 octahedral, and depth
//!   as the depth buffer, R32F / R16F linear depth or stored view positions;
//! - **reconstruction**: view position by similar triangles (view ray ×
//!   linear depth) or through the inverse projection — the same functions
//!   the deferred lighting pass uses (`shade.wgsl`);
//! - **sampling**: kernels precomputed offline and given as data
//!   ([`AoKernels`], from `mobivis_bake::ao`): Poisson disc and its Malley
//!   lift, rotated by a 4 × 4 rotation texture; per-pixel random (noise) or
//!   fixed (banding) for comparison;
//! - **filtering**: none, a 4 × 4 box, the full 2D bilateral filter (depth-
//!   and normal-aware) or its separable form;
//! - **progressive AO**: the kernel turns every frame and a history
//!   accumulates, reprojected with depth-based rejection when the camera moves;
//! - **reduced resolution**: AO at ½ or ¼ of the frame with joint bilateral
//!   upsampling.
//!
//! Every pass is a fragment shader, so the whole chain runs under the mobile
//! tier. The result is the *ambient access* of `mobivis_bake::ao` (1 open,
//! 0 enclosed) as a grey image, judged against its ray-traced reference.

use std::fmt;
use std::sync::Mutex;

use glam::{Mat4, Vec2, Vec3};
use mobivis_gpu::{Gpu, GpuError, OffscreenTarget, wgpu};

use crate::fullscreen::{fullscreen_pipeline, texture_entry_unfilterable, uniform_entry};
use crate::scene::renderer::{depth_attachment, depth_texture, mesh_pipelines};
use crate::scene::{SceneFrame, SceneRenderer, SceneView, ToneMap, begin_pass, clear_to, clear_with, target_2d};

const AO_WGSL: &str = include_str!("ao.wgsl");

mod settings;

pub use settings::*;

/// Where a pass reads from or writes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    Raw,
    A,
    B,
    /// The displayed image (and, for the accumulation, the history too).
    Output,
}

#[derive(Debug, Clone, Copy)]
struct StagePlan {
    entry: &'static str,
    src: Option<Slot>,
    dst: Slot,
}

impl StagePlan {
    /// The progressive accumulation: reads the other history texture and
    /// writes the image and this frame's history.
    fn accumulates(&self) -> bool {
        self.entry == "fs_accumulate"
    }
}

/// The passes of a configuration, in order.
fn plan(s: &AoSettings) -> Vec<StagePlan> {
    let mut v = vec![StagePlan { entry: "fs_ao", src: None, dst: Slot::Raw }];
    let mut cur = Slot::Raw;
    let blur: &[&'static str] = match s.blur {
        AoBlur::None => &[],
        AoBlur::Box => &["fs_box"],
        AoBlur::Bilateral => &["fs_bilateral"],
        AoBlur::BilateralSeparable => &["fs_bilateral_h", "fs_bilateral_v"],
    };
    for (i, e) in blur.iter().enumerate() {
        let dst = if i % 2 == 0 { Slot::A } else { Slot::B };
        v.push(StagePlan { entry: e, src: Some(cur), dst });
        cur = dst;
    }
    if s.is_progressive() {
        v.push(StagePlan { entry: "fs_accumulate", src: Some(cur), dst: Slot::Output });
    } else if s.resolution != AoResolution::Full {
        v.push(StagePlan { entry: "fs_upsample", src: Some(cur), dst: Slot::Output });
    } else if let Some(last) = v.last_mut() {
        last.dst = Slot::Output;
    }
    v
}

/// The configuration as WGSL constants (see `ao.wgsl`).
fn constants(s: &AoSettings, last: bool) -> String {
    let algo = AoAlgorithm::ALL.iter().position(|a| *a == s.algorithm).unwrap_or(0);
    let kernel = AoKernel::ALL.iter().position(|k| *k == s.kernel).unwrap_or(0);
    let depth_mode = match s.depth {
        AoDepth::D32 => 0,
        AoDepth::R32f | AoDepth::R16f => 1,
        AoDepth::Position => 2,
    };
    let normals = match s.normals {
        AoNormals::Rgb16f => 0,
        AoNormals::Rgb => 1,
        AoNormals::Oct => 2,
    };
    let recon = (s.reconstruction == Reconstruction::Inverse) as u32;
    // R16F holds 11 significant bits: a relative depth error of 2⁻¹¹.
    let eps = if s.depth == AoDepth::R16f { 1.0 / 1024.0 } else { 0.0 };
    format!(
        "const ALGO: u32 = {algo}u;\nconst SAMPLES: u32 = {}u;\nconst KERNEL: u32 = {kernel}u;\nconst DEPTH_MODE: u32 = {depth_mode}u;\n\
const RECON: u32 = {recon}u;\nconst NORMALS: u32 = {normals}u;\nconst SCALE: i32 = {};\nconst RADIUS_TAPS: i32 = {};\n\
const FINAL: bool = {last};\nconst DEPTH_EPS: f32 = {eps:?};\n",
        s.samples,
        s.resolution.scale(),
        s.blur_radius
    )
}

/// The WGSL of the AO passes for `settings` (`last`: the pass writes the displayed image).
pub fn ao_wgsl(settings: &AoSettings, last: bool) -> String {
    format!(
        "{}{}{AO_WGSL}",
        crate::scene::renderer::prelude(mobivis_data::gbuffer::NormalEncoding::Oct),
        constants(settings, last)
    )
}

/// The fragment entry of the input pass, appended to the scene's mesh shader.
pub fn input_wgsl(settings: &AoSettings) -> String {
    let normal = match settings.normals {
        AoNormals::Rgb16f => "vec4f(s.normal, 1.0)",
        AoNormals::Rgb => "vec4f(s.normal * 0.5 + vec3f(0.5), 1.0)",
        AoNormals::Oct => "vec4f(oct_encode(s.normal), 0.0, 0.0)",
    };
    let (field, store) = match settings.depth {
        AoDepth::D32 => ("", ""),
        AoDepth::R32f | AoDepth::R16f => {
            ("    @location(1) depth: vec4f,\n", "    o.depth = vec4f(v.view_depth, 0.0, 0.0, 0.0);\n")
        }
        AoDepth::Position => {
            ("    @location(1) depth: vec4f,\n", "    o.depth = vec4f((frame.view * vec4f(v.world, 1.0)).xyz, 1.0);\n")
        }
    };
    format!(
        "{}\nstruct AoInput {{\n    @location(0) normal: vec4f,\n{field}}}\n\n@fragment\nfn fs_ao_input(v: VOut, @builtin(front_facing) front: bool) -> AoInput {{\n    let s = surface_of(v, front);\n    var o: AoInput;\n    o.normal = {normal};\n{store}    return o;\n}}\n",
        crate::scene::mesh_wgsl(crate::scene::ShadingPath::Forward, &[])
    )
}

fn tex(binding: u32, view: &wgpu::TextureView) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry { binding, resource: wgpu::BindingResource::TextureView(view) }
}

fn renderable(gpu: &Gpu, f: wgpu::TextureFormat) -> bool {
    gpu.adapter.get_texture_format_features(f).allowed_usages.contains(wgpu::TextureUsages::RENDER_ATTACHMENT)
}

struct Stage {
    plan: StagePlan,
    pipeline: wgpu::RenderPipeline,
}

/// The frame-size textures and bind groups of one configuration.
struct AoTargets {
    width: u32,
    height: u32,
    normal: wgpu::TextureView,
    depth_buffer: wgpu::TextureView,
    depth_color: Option<wgpu::TextureView>,
    /// Per stage, the bind group for each history parity.
    groups: Vec<[wgpu::BindGroup; 2]>,
    /// Raw, A, B (AO resolution), history[0], history[1] (full resolution).
    views: Vec<wgpu::TextureView>,
}

#[derive(Debug, Clone, Copy, Default)]
struct History {
    frame: u32,
    prev_view_proj: Option<Mat4>,
    parity: usize,
}

/// The AO chain of one configuration for one scene: pipelines made once,
/// frame-size targets made by the first frame of each size and kept.
pub struct AoRenderer {
    settings: AoSettings,
    input: [wgpu::RenderPipeline; 2],
    stages: Vec<Stage>,
    layout: wgpu::BindGroupLayout,
    uniform: wgpu::Buffer,
    rotation: wgpu::TextureView,
    dummy: wgpu::TextureView,
    normal_format: wgpu::TextureFormat,
    depth_format: Option<wgpu::TextureFormat>,
    inter_format: wgpu::TextureFormat,
    kernel_data: Vec<f32>,
    notes: Vec<String>,
    targets: Mutex<Option<AoTargets>>,
    history: Mutex<History>,
}

impl fmt::Debug for AoRenderer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("AoRenderer").field("settings", &self.settings).field("notes", &self.notes).finish()
    }
}

const HISTORY_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

impl AoRenderer {
    /// Creates the pipelines of `settings` for `scene`'s meshes with the
    /// kernel data `kernels` (at least [`AoSettings::kernel_points`] points,
    /// at most [`MAX_KERNEL`]). Formats this GPU cannot render fall back
    /// (R32F → R16F, RG8 → RGBA8), each fallback noted in [`Self::notes`].
    pub fn new(gpu: &Gpu, scene: &SceneRenderer, settings: &AoSettings, kernels: &AoKernels) -> Result<Self, GpuError> {
        settings.validate().map_err(GpuError::Unsupported)?;
        let mut s = *settings;
        let mut notes = Vec::new();
        let n = s.kernel_points();
        if kernels.hemisphere.len() < n || kernels.disc.len() < n || n > MAX_KERNEL || kernels.rotations.len() != 16 {
            return Err(GpuError::Unsupported(format!(
                "the AO kernels hold {} hemisphere and {} disc points and {} rotations; {s} needs {n} (at most {MAX_KERNEL}) and 16",
                kernels.hemisphere.len(),
                kernels.disc.len(),
                kernels.rotations.len()
            )));
        }
        if s.depth == AoDepth::R32f && !renderable(gpu, wgpu::TextureFormat::R32Float) {
            notes.push("R32F is not renderable here: linear depth in R16F".to_string());
            s.depth = AoDepth::R16f;
        }
        let depth_format = match s.depth {
            AoDepth::D32 => None,
            AoDepth::R32f => Some(wgpu::TextureFormat::R32Float),
            AoDepth::R16f => Some(wgpu::TextureFormat::R16Float),
            AoDepth::Position => Some(wgpu::TextureFormat::Rgba16Float),
        };
        if let Some(f) = depth_format
            && !renderable(gpu, f)
        {
            return Err(GpuError::Unsupported(format!("{f:?} (the AO depth input) is not renderable here")));
        }
        let mut normal_format = match s.normals {
            AoNormals::Rgb16f => wgpu::TextureFormat::Rgba16Float,
            AoNormals::Rgb => wgpu::TextureFormat::Rgba8Unorm,
            AoNormals::Oct => wgpu::TextureFormat::Rg8Unorm,
        };
        if !renderable(gpu, normal_format) {
            notes.push(format!("{normal_format:?} is not renderable here: normals in RGBA8"));
            normal_format = wgpu::TextureFormat::Rgba8Unorm;
        }
        let inter_format = if renderable(gpu, wgpu::TextureFormat::Rg16Float) {
            wgpu::TextureFormat::Rg16Float
        } else {
            notes.push("RG16F is not renderable here: AO targets in RGBA16F".to_string());
            wgpu::TextureFormat::Rgba16Float
        };
        let dev = &gpu.device;
        let (input, stages, layout) = gpu.scoped(&format!("ao pipelines ({s})"), || {
            let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("ao input shader"),
                source: wgpu::ShaderSource::Wgsl(input_wgsl(&s).into()),
            });
            let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("ao input pipeline layout"),
                bind_group_layouts: &[Some(&scene.frame_layout), Some(&scene.material_layout)],
                immediate_size: 0,
            });
            let mut targets = vec![Some(normal_format.into())];
            if let Some(f) = depth_format {
                targets.push(Some(f.into()));
            }
            let input = mesh_pipelines(
                dev,
                "ao input pipeline",
                &pl,
                &module,
                "fs_ao_input",
                &targets,
                (wgpu::CompareFunction::Less, true),
            );
            let unfilterable = |b| texture_entry_unfilterable(b, wgpu::TextureViewDimension::D2);
            let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("ao pass layout"),
                entries: &[
                    uniform_entry(0),
                    unfilterable(1),
                    unfilterable(2),
                    unfilterable(3),
                    unfilterable(4),
                    unfilterable(5),
                ],
            });
            let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("ao pass pipeline layout"),
                bind_group_layouts: &[Some(&scene.frame_layout), Some(&layout)],
                immediate_size: 0,
            });
            let mut modules: [Option<wgpu::ShaderModule>; 2] = [None, None];
            let stages: Vec<Stage> = plan(&s)
                .into_iter()
                .map(|p| {
                    let last = p.dst == Slot::Output;
                    let module = modules[last as usize].get_or_insert_with(|| {
                        dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                            label: Some(if last { "ao final pass shader" } else { "ao pass shader" }),
                            source: wgpu::ShaderSource::Wgsl(ao_wgsl(&s, last).into()),
                        })
                    });
                    let formats: &[wgpu::TextureFormat] = match p.dst {
                        Slot::Output if p.accumulates() => &[OffscreenTarget::FORMAT, HISTORY_FORMAT],
                        Slot::Output => &[OffscreenTarget::FORMAT],
                        _ => &[inter_format],
                    };
                    let pipeline =
                        fullscreen_pipeline(dev, &format!("ao {} pipeline", p.entry), &pl, module, p.entry, formats);
                    Stage { plan: p, pipeline }
                })
                .collect();
            (input, stages, layout)
        })?;
        let uniform = gpu.scoped("ao uniform", || {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("ao uniform"),
                size: UNIFORM_FLOATS as u64 * 4,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })?;
        // The rotation tile: (cos, sin, step jitter, radial shift) in 8 bits;
        // for the k-th angle (7k mod 16 + ½)/16 and ((11k + 5) mod 16 + ½)/16,
        // decorrelated from the angle and from each other.
        let rot: Vec<u8> = kernels
            .rotations
            .iter()
            .flat_map(|a| {
                let k = ((a / std::f32::consts::TAU * 16.0).round() as i64).rem_euclid(16) as f32;
                let jitter = ((7.0 * k) % 16.0 + 0.5) / 16.0;
                let shift = ((11.0 * k + 5.0) % 16.0 + 0.5) / 16.0;
                let u = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
                [u(a.cos() * 0.5 + 0.5), u(a.sin() * 0.5 + 0.5), u(jitter), u(shift)]
            })
            .collect();
        let rotation =
            crate::scene::texture_2d(gpu, "ao rotation tile", 4, 4, wgpu::TextureFormat::Rgba8Unorm, &rot, 4)?
                .create_view(&Default::default());
        let dummy =
            crate::scene::texture_2d(gpu, "ao unused input", 1, 1, wgpu::TextureFormat::Rgba8Unorm, &[0; 4], 4)?
                .create_view(&Default::default());
        let mut kernel_data = Vec::with_capacity(MAX_KERNEL * 8);
        for i in 0..MAX_KERNEL {
            let k = kernels.hemisphere.get(i.min(n.saturating_sub(1))).copied().unwrap_or(Vec3::Z);
            let k = if i < n { k } else { Vec3::ZERO };
            kernel_data.extend([k.x, k.y, k.z, 0.0]);
        }
        for i in 0..MAX_KERNEL {
            let d = if i < n { kernels.disc[i] } else { Vec2::ZERO };
            kernel_data.extend([d.x, d.y, 0.0, 0.0]);
        }
        gpu.check("ao setup")?;
        Ok(AoRenderer {
            settings: s,
            input,
            stages,
            layout,
            uniform,
            rotation,
            dummy,
            normal_format,
            depth_format,
            inter_format,
            kernel_data,
            notes,
            targets: Mutex::new(None),
            history: Mutex::new(History::default()),
        })
    }

    /// The configuration in use (after any fallback).
    pub fn settings(&self) -> &AoSettings {
        &self.settings
    }

    /// What fell back on this GPU.
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// The passes after the input pass, by entry point.
    pub fn passes(&self) -> Vec<&'static str> {
        self.stages.iter().map(|s| s.plan.entry).collect()
    }

    /// Forgets the progressive history: the next frame starts afresh.
    pub fn reset(&self) {
        *self.history.lock().unwrap_or_else(|e| e.into_inner()) = History::default();
    }

    fn frame_targets(&self, gpu: &Gpu, w: u32, h: u32) -> Result<AoTargets, GpuError> {
        let s = self.settings.resolution.scale();
        let (lw, lh) = (w.div_ceil(s), h.div_ceil(s));
        let view = |t: wgpu::Texture| t.create_view(&Default::default());
        let sampled = wgpu::TextureUsages::TEXTURE_BINDING;
        let normal = view(target_2d(gpu, "ao normal input", w, h, self.normal_format, sampled)?);
        let depth_buffer = view(depth_texture(gpu, w, h, self.depth_format.is_none(), false)?);
        let depth_color = match self.depth_format {
            Some(f) => Some(view(target_2d(gpu, "ao depth input", w, h, f, sampled)?)),
            None => None,
        };
        let views = vec![
            view(target_2d(gpu, "ao raw", lw, lh, self.inter_format, sampled)?),
            view(target_2d(gpu, "ao filter a", lw, lh, self.inter_format, sampled)?),
            view(target_2d(gpu, "ao filter b", lw, lh, self.inter_format, sampled)?),
            view(target_2d(gpu, "ao history 0", w, h, HISTORY_FORMAT, sampled)?),
            view(target_2d(gpu, "ao history 1", w, h, HISTORY_FORMAT, sampled)?),
        ];
        let depth_in = depth_color.as_ref().unwrap_or(&depth_buffer);
        let slot = |slot: Slot| -> &wgpu::TextureView {
            match slot {
                Slot::Raw => &views[0],
                Slot::A => &views[1],
                Slot::B => &views[2],
                Slot::Output => &self.dummy,
            }
        };
        let groups = self
            .stages
            .iter()
            .map(|st| {
                [0usize, 1].map(|parity| {
                    let src = st.plan.src.map(slot).unwrap_or(&self.dummy);
                    // The accumulation reads the other history texture.
                    let history = if st.plan.accumulates() { &views[3 + (1 - parity)] } else { &self.dummy };
                    gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some(&format!("ao {} group", st.plan.entry)),
                        layout: &self.layout,
                        entries: &[
                            wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() },
                            tex(1, &normal),
                            tex(2, depth_in),
                            tex(3, &self.rotation),
                            tex(4, src),
                            tex(5, history),
                        ],
                    })
                })
            })
            .collect();
        Ok(AoTargets { width: w, height: h, normal, depth_buffer, depth_color, groups, views })
    }

    /// Renders the AO of `view` into `target` (grey: the ambient access) and
    /// waits for it; returns how long the input pass and the AO passes took.
    /// With progressive AO each call is the next frame of the accumulation.
    pub fn render_into(
        &self,
        gpu: &Gpu,
        scene: &SceneRenderer,
        view: &SceneView,
        target: &OffscreenTarget,
    ) -> Result<AoTiming, GpuError> {
        let (w, h) = (target.width, target.height);
        let frame = SceneFrame { view: *view, lights: &[], points: &[], tonemap: ToneMap::None, exposure: 1.0 };
        scene.write_frame(gpu, &frame, w, h);
        let view_proj = view.projection(w as f32 / h as f32) * view.view_matrix();
        let mut hist = self.history.lock().unwrap_or_else(|e| e.into_inner());
        let progressive = self.settings.is_progressive();
        let fresh = hist.prev_view_proj.is_none();
        let prev = hist.prev_view_proj.unwrap_or(view_proj);
        let f = if progressive { hist.frame } else { 0 };
        // Every frame turns the kernel by the golden angle and shifts the step jitter.
        let angle = f as f32 * 2.399_963;
        let mut u: Vec<f32> = Vec::with_capacity(UNIFORM_FLOATS);
        let s = &self.settings;
        u.extend([s.radius, 0.02 * s.radius, view.near, view.far]);
        u.extend([angle.cos(), angle.sin(), (f as f32 * 0.618_034).fract(), f as f32]);
        let cap = if fresh { 1.0 } else { s.progressive.max(1) as f32 };
        u.extend([cap, ALCHEMY_SIGMA, DEPTH_TOLERANCE, (f as f32 * 0.381_966).fract()]);
        // The pixel of its block each AO texel reads: the centre, or for
        // progressive AO each pixel of the block in turn.
        let sc = s.resolution.scale();
        let k = match sc {
            2 => (f * 3) % 4,
            4 => (f * 7) % 16,
            _ => 0,
        };
        let (ox, oy) = if progressive { (k % sc, k / sc) } else { (sc / 2, sc / 2) };
        u.extend([ox as f32, oy as f32, 0.0, 0.0]);
        u.extend(prev.to_cols_array());
        u.extend(&self.kernel_data);
        gpu.queue.write_buffer(&self.uniform, 0, bytemuck::cast_slice(&u));
        let mut cache = self.targets.lock().unwrap_or_else(|e| e.into_inner());
        if cache.as_ref().is_none_or(|t| (t.width, t.height) != (w, h)) {
            *cache = Some(self.frame_targets(gpu, w, h)?);
        }
        let t = cache.as_ref().expect("made above");
        let dev = &gpu.device;
        let parity = hist.parity;
        let t0 = web_time::Instant::now();
        gpu.scoped("ao input pass", || {
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("ao input") });
            {
                let mut colors = vec![clear_to(&t.normal)];
                if let Some(d) = &t.depth_color {
                    colors.push(clear_to(d));
                }
                let store = if self.depth_format.is_none() { wgpu::StoreOp::Store } else { wgpu::StoreOp::Discard };
                let depth = Some(depth_attachment(&t.depth_buffer, store));
                let mut pass = begin_pass(&mut enc, "ao input pass", &colors, depth);
                scene.draw_meshes(&mut pass, &self.input);
            }
            gpu.queue.submit([enc.finish()]);
        })?;
        gpu.wait()?;
        let input_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = web_time::Instant::now();
        // Every pass runs only over the scene's projected bounds (what lies
        // outside is background: the clears write what the passes would),
        // so its cost follows the pixels the model covers — in AR the model
        // is small on screen.
        let rect = covered_rect(scene.bounds(), view_proj, w, h);
        let (lw, lh) = (w.div_ceil(sc), h.div_ceil(sc));
        gpu.scoped("ao passes", || {
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("ao passes") });
            for (st, groups) in self.stages.iter().zip(&t.groups) {
                let (out, clear, side) = match st.plan.dst {
                    Slot::Output => (&target.view, wgpu::Color::WHITE, (w, h, 1)),
                    Slot::Raw => (&t.views[0], BACKGROUND, (lw, lh, sc)),
                    Slot::A => (&t.views[1], BACKGROUND, (lw, lh, sc)),
                    Slot::B => (&t.views[2], BACKGROUND, (lw, lh, sc)),
                };
                let bind = [&scene.frame_group, &groups[parity]];
                let mut colors = vec![clear_with(out, clear)];
                if st.plan.accumulates() {
                    colors.push(clear_with(&t.views[3 + parity], BACKGROUND));
                }
                let mut pass = begin_pass(&mut enc, st.plan.entry, &colors, None);
                pass.set_pipeline(&st.pipeline);
                for (i, g) in bind.iter().enumerate() {
                    pass.set_bind_group(i as u32, *g, &[]);
                }
                if let Some([x0, y0, x1, y1]) = rect {
                    let (sw, sh, k) = side;
                    let (a, b) = ((x0 / k).min(sw - 1), (y0 / k).min(sh - 1));
                    let (c, d) = (x1.div_ceil(k).clamp(a + 1, sw), y1.div_ceil(k).clamp(b + 1, sh));
                    pass.set_scissor_rect(a, b, c - a, d - b);
                }
                pass.draw(0..3, 0..1);
            }
            gpu.queue.submit([enc.finish()]);
        })?;
        gpu.wait()?;
        let ao_ms = t1.elapsed().as_secs_f64() * 1e3;
        gpu.check("ao frame")?;
        if progressive {
            hist.frame += 1;
            hist.parity = 1 - parity;
            hist.prev_view_proj = Some(view_proj);
        }
        Ok(AoTiming { input_ms, ao_ms })
    }

    /// Renders the AO of `view` at `w × h` and returns the access per pixel
    /// (rows top to bottom, from the 8-bit image).
    pub fn render(
        &self,
        gpu: &Gpu,
        scene: &SceneRenderer,
        view: &SceneView,
        w: u32,
        h: u32,
    ) -> Result<Vec<f32>, GpuError> {
        let target = OffscreenTarget::new(gpu, w, h, "ao frame")?;
        self.render_into(gpu, scene, view, &target)?;
        Ok(target.read(gpu)?.chunks_exact(4).map(|p| p[0] as f32 / 255.0).collect())
    }
}

/// What an AO-resolution pass and the history write for the background:
/// access 1 at depth 0 (`out` in `ao.wgsl`).
const BACKGROUND: wgpu::Color = wgpu::Color { r: 1.0, g: 0.0, b: 0.0, a: 0.0 };

/// The pixels `[x0, y0, x1, y1)` of a `w × h` frame that the box `b`
/// projects to through `view_proj`, with a margin of 2 pixels; `None` (the
/// whole frame) when a corner is behind the eye.
fn covered_rect(b: mobivis_data::mesh::Aabb, view_proj: Mat4, w: u32, h: u32) -> Option<[u32; 4]> {
    if !(b.min.cmple(b.max).all()) {
        return Some([0, 0, 1, 1]);
    }
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    for i in 0..8 {
        let p = Vec3::new(
            if i & 1 == 0 { b.min.x } else { b.max.x },
            if i & 2 == 0 { b.min.y } else { b.max.y },
            if i & 4 == 0 { b.min.z } else { b.max.z },
        );
        let c = view_proj * p.extend(1.0);
        if c.w <= 1e-6 {
            return None;
        }
        let px = Vec2::new((c.x / c.w * 0.5 + 0.5) * w as f32, (0.5 - c.y / c.w * 0.5) * h as f32);
        lo = lo.min(px);
        hi = hi.max(px);
    }
    let x0 = (lo.x - 2.0).floor().clamp(0.0, w as f32 - 1.0) as u32;
    let y0 = (lo.y - 2.0).floor().clamp(0.0, h as f32 - 1.0) as u32;
    let x1 = ((hi.x + 2.0).ceil().clamp(0.0, w as f32) as u32).max(x0 + 1);
    let y1 = ((hi.y + 2.0).ceil().clamp(0.0, h as f32) as u32).max(y0 + 1);
    Some([x0, y0, x1, y1])
}

/// Floats in the AO uniform (see `AoU` in `ao.wgsl`).
const UNIFORM_FLOATS: usize = 16 + 16 + MAX_KERNEL * 8;

/// Alchemy's intensity σ (its estimator is an obscurance, not a
/// visibility: σ scales it onto the reference's ambient access), fit on the
/// inside corner of three planes, whose reference is checked against the
/// closed forms: 34.4 dB there at σ = 0.7 (22.0 dB at 0.35, 23.6 dB at 1).
pub const ALCHEMY_SIGMA: f32 = 0.7;

/// Relative depth difference the filters, the upsampling and the history
/// rejection treat as one surface.
pub const DEPTH_TOLERANCE: f32 = 0.03;

#[cfg(test)]
mod tests {
    use super::*;

    use crate::validate_wgsl as validate;

    #[test]
    fn every_ao_shader_permutation_validates_with_naga() {
        for &algorithm in AoAlgorithm::ALL {
            for &kernel in AoKernel::ALL {
                for &depth in AoDepth::ALL {
                    for &normals in AoNormals::ALL {
                        for &reconstruction in Reconstruction::ALL {
                            let s = AoSettings {
                                kernel,
                                depth,
                                normals,
                                reconstruction,
                                ..AoSettings::optimized(algorithm, 1.0)
                            };
                            for last in [false, true] {
                                validate(&ao_wgsl(&s, last), &format!("{s} last={last}"));
                            }
                            validate(&input_wgsl(&s), &format!("{s} input"));
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn plans_end_in_the_output_and_read_what_was_written() {
        for &blur in AoBlur::ALL {
            for &resolution in AoResolution::ALL {
                for progressive in [0, 8] {
                    let s = AoSettings { blur, resolution, progressive, ..AoSettings::naive(AoAlgorithm::Gtao, 1.0) };
                    let p = plan(&s);
                    assert_eq!(p.last().map(|x| x.dst), Some(Slot::Output), "{s}");
                    assert_eq!(p.iter().filter(|x| x.dst == Slot::Output).count(), 1, "{s}");
                    for w in p.windows(2) {
                        assert_eq!(w[1].src, Some(w[0].dst), "{s}: {} after {}", w[1].entry, w[0].entry);
                    }
                    let upsamples = resolution != AoResolution::Full && progressive <= 1;
                    assert_eq!(p.iter().any(|x| x.entry == "fs_upsample"), upsamples, "{s}");
                    assert_eq!(p.iter().any(|x| x.entry == "fs_accumulate"), progressive > 1);
                }
            }
        }
    }

    #[test]
    fn the_covered_rect_holds_the_projected_box() {
        let b = mobivis_data::mesh::Aabb { min: Vec3::splat(-0.5), max: Vec3::splat(0.5) };
        let view = SceneView {
            eye: Vec3::new(0.0, 0.0, 4.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_y_deg: 60.0,
            near: 0.1,
            far: 10.0,
        };
        let vp = view.projection(2.0) * view.view_matrix();
        let [x0, y0, x1, y1] = covered_rect(b, vp, 200, 100).unwrap();
        // The front face (z = 0.5, 3.5 away) spans tan⁻¹-wise ±0.5 / (3.5 · tan 30°)
        // of the half height: 0.247 · 50 = 12.4 pixels around the centre (100, 50).
        assert!(x0 <= 100 - 12 - 2 && x1 >= 100 + 12 + 2 && y0 <= 50 - 12 - 2 && y1 >= 50 + 12 + 2);
        assert!(x1 - x0 < 40 && y1 - y0 < 40, "{x0} {y0} {x1} {y1}");
        // Behind the eye: the whole frame.
        let behind = mobivis_data::mesh::Aabb { min: Vec3::new(-1.0, -1.0, 3.0), max: Vec3::new(1.0, 1.0, 5.0) };
        assert_eq!(covered_rect(behind, vp, 200, 100), None);
    }

    #[test]
    fn names_parse_back() {
        for &a in AoAlgorithm::ALL {
            assert_eq!(a.name().parse::<AoAlgorithm>(), Ok(a));
        }
        for &b in AoBlur::ALL {
            assert_eq!(b.name().parse::<AoBlur>(), Ok(b));
        }
        assert!("ssao".parse::<AoAlgorithm>().unwrap_err().contains("crytek, alchemy, hbao, sc2, gtao"));
    }
}
