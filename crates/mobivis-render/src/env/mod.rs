//! Environment prefiltering on the GPU, fragment path only (runs under the
//! `mobile` tier): GGX split-sum mips, Lambert irradiance, and normalized
//! Phong lobes — up to four exponents per pass through multiple render
//! targets, as Kán et al. convolve several materials at once. The CPU twins
//! are in `mobivis_bake::env`.

use bytemuck::{Pod, Zeroable};
use mobivis_data::env::{EnvLight, MAX_ENV_LIGHTS, brute_force_side, ggx_lobe_integral, ggx_output_supersample};
use mobivis_data::{Cubemap, Face};
use mobivis_gpu::{Gpu, GpuError, read_texture_region, wgpu};

use crate::fullscreen::{fullscreen_pipeline, sampler_entry, texture_entry, uniform_entry};

/// The WGSL source of the prefilter passes.
pub const PREFILTER_WGSL: &str = include_str!("prefilter.wgsl");

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    face: u32,
    samples: u32,
    mode: u32,
    bf_side: u32,
    roughness: f32,
    src_size: f32,
    src_mips: f32,
    inv_size: f32,
    exponents: [f32; 4],
    n_lights: u32,
    light_norm: f32,
    _pad: [u32; 2],
}

/// A cubemap on the GPU (RGBA16F, with its mip chain), ready to sample.
#[derive(Debug)]
pub struct GpuCubemap {
    /// The texture (6 layers).
    pub texture: wgpu::Texture,
    /// A cube view of every mip.
    pub view: wgpu::TextureView,
    /// Side of mip 0.
    pub size: u32,
    /// Mip count.
    pub mips: u32,
}

/// An RGBA16F texture of `layers` square layers (6 for a cube) with `mips` levels.
fn rgba16f_texture(
    gpu: &Gpu,
    label: &str,
    size: u32,
    layers: u32,
    mips: u32,
    usage: wgpu::TextureUsages,
) -> Result<wgpu::Texture, GpuError> {
    layered_texture(gpu, label, size, layers, mips, FORMAT, usage)
}

/// A texture of `format` of `layers` square layers with `mips` levels.
fn layered_texture(
    gpu: &Gpu,
    label: &str,
    size: u32,
    layers: u32,
    mips: u32,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> Result<wgpu::Texture, GpuError> {
    gpu.scoped(label, || {
        gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d { width: size, height: size, depth_or_array_layers: layers },
            mip_level_count: mips,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    })
}

impl GpuCubemap {
    /// Uploads every level of `cube` as RGBA16F (alpha 1).
    pub fn upload(gpu: &Gpu, cube: &Cubemap) -> Result<Self, GpuError> {
        Self::upload_with(gpu, cube, None, "environment source")
    }

    /// Uploads every level of `rgb` as RGBA16F with the alpha of channel 0
    /// of `alpha` (a local cubemap's opacity; same size and levels).
    pub fn upload_rgba(gpu: &Gpu, rgb: &Cubemap, alpha: &Cubemap) -> Result<Self, GpuError> {
        if rgb.size() != alpha.size() || rgb.mip_count() != alpha.mip_count() {
            return Err(GpuError::Unsupported("colour and alpha cubemaps differ in size or levels".into()));
        }
        Self::upload_with(gpu, rgb, Some(alpha), "local cubemap")
    }

    /// Uploads channel 0 of every level of `cube` as R8Unorm (clamped to
    /// [0, 1]): a local cubemap's opacity, an eighth of RGBA16F's bytes per
    /// fetch.
    pub fn upload_r8(gpu: &Gpu, cube: &Cubemap, label: &str) -> Result<Self, GpuError> {
        Self::upload_texels(gpu, cube, label, wgpu::TextureFormat::R8Unorm, 1, |m, face| {
            cube.face(m, face).iter().map(|p| (p[0].clamp(0.0, 1.0) * 255.0).round() as u8).collect()
        })
    }

    fn upload_with(gpu: &Gpu, cube: &Cubemap, alpha: Option<&Cubemap>, label: &str) -> Result<Self, GpuError> {
        Self::upload_texels(gpu, cube, label, FORMAT, 8, |m, face| {
            let a = alpha.map(|a| a.face(m, face));
            let texels: Vec<half::f16> = cube
                .face(m, face)
                .iter()
                .enumerate()
                .flat_map(|(i, p)| [p[0], p[1], p[2], a.map_or(1.0, |a| a[i][0])])
                .map(|v| half::f16::from_f32(v.clamp(0.0, 65504.0)))
                .collect();
            bytemuck::cast_slice(&texels).to_vec()
        })
    }

    /// A cube of `cube`'s size and levels in `format` (`bpp` bytes per
    /// texel), each face of each level filled with `texels(level, face)`.
    fn upload_texels(
        gpu: &Gpu,
        cube: &Cubemap,
        label: &str,
        format: wgpu::TextureFormat,
        bpp: u32,
        texels: impl Fn(usize, Face) -> Vec<u8>,
    ) -> Result<Self, GpuError> {
        let size = cube.size();
        let mips = cube.mip_count() as u32;
        let usage = wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST;
        let texture = layered_texture(gpu, label, size, 6, mips, format, usage)?;
        for m in 0..mips {
            let s = cube.level_size(m as usize);
            for face in Face::ALL {
                gpu.queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &texture,
                        mip_level: m,
                        origin: wgpu::Origin3d { x: 0, y: 0, z: face.index() as u32 },
                        aspect: wgpu::TextureAspect::All,
                    },
                    &texels(m as usize, face),
                    wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(s * bpp), rows_per_image: Some(s) },
                    wgpu::Extent3d { width: s, height: s, depth_or_array_layers: 1 },
                );
            }
        }
        let view = texture.create_view(&wgpu::TextureViewDescriptor {
            label: Some(&format!("{label} cube view")),
            dimension: Some(wgpu::TextureViewDimension::Cube),
            ..Default::default()
        });
        Ok(GpuCubemap { texture, view, size, mips })
    }
}

/// What the prefilter passes read: the source cube (mirror, exact sums), the
/// residual cube with its bright texels taken out (importance sampling),
/// and those texels as lights summed exactly (`mobivis_bake::env::split_lights`).
#[derive(Debug)]
pub struct GpuEnvironment {
    /// The source.
    pub source: GpuCubemap,
    /// The residual.
    pub residual: GpuCubemap,
    lights: wgpu::Buffer,
    n_lights: u32,
    size: u32,
    mips: u32,
}

impl GpuEnvironment {
    /// Uploads a source, its residual and the lights taken out of it (at
    /// most [`MAX_ENV_LIGHTS`]; more is an error, not a silent drop).
    pub fn upload(gpu: &Gpu, source: &Cubemap, residual: &Cubemap, lights: &[EnvLight]) -> Result<Self, GpuError> {
        if lights.len() > MAX_ENV_LIGHTS {
            return Err(GpuError::Unsupported(format!("{} lights, at most {MAX_ENV_LIGHTS}", lights.len())));
        }
        let mut data = vec![[0.0f32; 4]; 2 * MAX_ENV_LIGHTS];
        for (i, l) in lights.iter().enumerate() {
            data[2 * i] = [l.dir.x, l.dir.y, l.dir.z, 0.0];
            data[2 * i + 1] = [l.power[0], l.power[1], l.power[2], 0.0];
        }
        use wgpu::util::DeviceExt;
        let buffer = gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("environment lights"),
            contents: bytemuck::cast_slice(&data),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let source = GpuCubemap::upload(gpu, source)?;
        Ok(GpuEnvironment {
            size: source.size,
            mips: source.mips,
            residual: GpuCubemap::upload(gpu, residual)?,
            source,
            lights: buffer,
            n_lights: lights.len() as u32,
        })
    }
}

/// The prefilter pipelines.
#[derive(Debug)]
pub struct EnvPrefilter {
    single: wgpu::RenderPipeline,
    phong: wgpu::RenderPipeline,
    dfg: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// Phong exponents per pass (render targets the tier allows, at most 4).
    pub phong_per_pass: usize,
}

impl EnvPrefilter {
    /// Builds the pipelines; fails when RGBA16F is not renderable here.
    pub fn new(gpu: &Gpu) -> Result<Self, GpuError> {
        let usages = gpu.adapter.get_texture_format_features(FORMAT).allowed_usages;
        if !usages.contains(wgpu::TextureUsages::RENDER_ATTACHMENT) {
            return Err(GpuError::Unsupported("RGBA16F is not renderable on this device: no GPU prefilter".into()));
        }
        let phong_per_pass = (gpu.device.limits().max_color_attachments as usize).min(4);
        if phong_per_pass < 4 {
            return Err(GpuError::Unsupported("the Phong pass needs 4 colour attachments".into()));
        }
        gpu.scoped("environment prefilter pipelines", || {
            let module = gpu.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("prefilter.wgsl"),
                source: wgpu::ShaderSource::Wgsl(PREFILTER_WGSL.into()),
            });
            let layout = gpu.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("environment prefilter bindings"),
                entries: &[
                    uniform_entry(0),
                    texture_entry(1, wgpu::TextureViewDimension::Cube),
                    sampler_entry(2),
                    texture_entry(3, wgpu::TextureViewDimension::Cube),
                    uniform_entry(4),
                ],
            });
            let pl = gpu.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("environment prefilter layout"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let single = fullscreen_pipeline(
                &gpu.device,
                "prefilter pipeline (ggx, lambert)",
                &pl,
                &module,
                "fs_single",
                &[FORMAT],
            );
            let dfg = fullscreen_pipeline(&gpu.device, "prefilter pipeline (dfg)", &pl, &module, "fs_dfg", &[FORMAT]);
            let phong = fullscreen_pipeline(
                &gpu.device,
                "prefilter pipeline (phong ×4)",
                &pl,
                &module,
                "fs_phong",
                &[FORMAT; 4],
            );
            let sampler = gpu.device.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("environment sampler"),
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                mipmap_filter: wgpu::MipmapFilterMode::Linear,
                ..Default::default()
            });
            EnvPrefilter { single, phong, dfg, layout, sampler, phong_per_pass }
        })
    }

    fn draw(
        &self,
        gpu: &Gpu,
        src: &GpuEnvironment,
        params: Params,
        targets: &[wgpu::TextureView],
        pipeline: &wgpu::RenderPipeline,
    ) -> Result<(), GpuError> {
        use wgpu::util::DeviceExt;
        let buffer = gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("prefilter params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("prefilter bind group"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&src.source.view) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&self.sampler) },
                wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&src.residual.view) },
                wgpu::BindGroupEntry { binding: 4, resource: src.lights.as_entire_binding() },
            ],
        });
        let attachments: Vec<Option<wgpu::RenderPassColorAttachment>> = targets
            .iter()
            .map(|view| {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })
            })
            .collect();
        let mut enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("prefilter") });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("prefilter pass"),
                color_attachments: &attachments,
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.draw(0..3, 0..1);
        }
        gpu.queue.submit([enc.finish()]);
        Ok(())
    }

    fn params(
        src: &GpuEnvironment,
        face: Face,
        size: u32,
        samples: u32,
        mode: u32,
        roughness: f32,
        exps: [f32; 4],
    ) -> Params {
        Params {
            face: face.index() as u32,
            samples: samples.max(1),
            mode,
            bf_side: 0,
            roughness,
            src_size: src.size as f32,
            src_mips: src.mips as f32,
            inv_size: 1.0 / size as f32,
            exponents: exps,
            n_lights: src.n_lights,
            light_norm: 1.0,
            _pad: [0; 2],
        }
    }

    /// The GGX split-sum mip chain: `mips` levels of side `size >> m`,
    /// perceptual roughness `m / (mips − 1)`, `samples` GGX samples each.
    pub fn ggx(
        &self,
        gpu: &Gpu,
        src: &GpuEnvironment,
        size: u32,
        mips: u32,
        samples: u32,
    ) -> Result<Cubemap, GpuError> {
        let mips = mips.clamp(1, size.max(1).ilog2() + 1);
        let out = FaceTargets::new(gpu, "ggx prefiltered face", size, mips)?;
        let mut fine = Vec::new();
        for m in 0..mips {
            let roughness = if mips > 1 { m as f32 / (mips - 1) as f32 } else { 0.0 };
            let s = (size >> m).max(1);
            // A level whose lobe is narrower than its texels is drawn `sub`
            // times finer and each texel made the mean over its solid angle
            // (the CPU twin's rule), in short fragments.
            let sub = ggx_output_supersample(roughness, s);
            let fine_target =
                if sub > 1 { Some(FaceTargets::new(gpu, "ggx prefiltered face (fine)", s * sub, 1)?) } else { None };
            for face in Face::ALL {
                let (view, side) = match &fine_target {
                    Some(t) => (t.view(0, face), s * sub),
                    None => (out.view(m, face), s),
                };
                let mut params = Self::params(src, face, side, samples, 0, roughness, [0.0; 4]);
                params.bf_side = brute_force_side(roughness, samples, src.size).unwrap_or(0);
                params.light_norm = ggx_lobe_integral(roughness.powi(4));
                self.draw(gpu, src, params, &[view], &self.single)?;
            }
            if let Some(t) = fine_target {
                let c = read_cube(gpu, &t, s * sub, 1)?;
                fine.push((m, block_means(&c, s, sub)));
            }
        }
        gpu.check("ggx prefilter")?;
        let cube = read_cube(gpu, &out, size, mips)?;
        let mut levels = cube.levels().to_vec();
        for (m, level) in fine {
            levels[m as usize] = level;
        }
        Cubemap::from_levels(size, levels).map_err(|e| GpuError::Readback(e.to_string()))
    }

    /// The Lambert irradiance cubemap: an exact sum over the source mip of
    /// side `min(32, source)`, as the CPU reference (`samples` is unused:
    /// the cosine lobe is smooth enough that 32² source texels converge).
    pub fn lambert(&self, gpu: &Gpu, src: &GpuEnvironment, size: u32, samples: u32) -> Result<Cubemap, GpuError> {
        let out = FaceTargets::new(gpu, "lambert irradiance face", size, 1)?;
        for face in Face::ALL {
            let view = out.view(0, face);
            let mut params = Self::params(src, face, size, samples, 1, 0.0, [0.0; 4]);
            params.bf_side = src.size.min(32);
            self.draw(gpu, src, params, &[view], &self.single)?;
        }
        gpu.check("lambert prefilter")?;
        read_cube(gpu, &out, size, 1)
    }

    /// Normalized Phong lobes `(n + 1)/2π · cos^n` for every exponent, four
    /// per pass through multiple render targets.
    pub fn phong(
        &self,
        gpu: &Gpu,
        src: &GpuEnvironment,
        size: u32,
        exponents: &[f32],
        samples: u32,
    ) -> Result<Vec<Cubemap>, GpuError> {
        let mut result = Vec::with_capacity(exponents.len());
        for chunk in exponents.chunks(4) {
            let mut exps = [chunk[chunk.len() - 1]; 4];
            exps[..chunk.len()].copy_from_slice(chunk);
            let outs: Vec<FaceTargets> = (0..4)
                .map(|i| FaceTargets::new(gpu, &format!("phong lobe {i} face"), size, 1))
                .collect::<Result<_, _>>()?;
            for face in Face::ALL {
                let views: Vec<wgpu::TextureView> = outs.iter().map(|t| t.view(0, face)).collect();
                self.draw(gpu, src, Self::params(src, face, size, samples, 2, 0.0, exps), &views, &self.phong)?;
            }
            gpu.check("phong prefilter")?;
            for t in outs.iter().take(chunk.len()) {
                result.push(read_cube(gpu, t, size, 1)?);
            }
        }
        Ok(result)
    }
}

impl EnvPrefilter {
    /// The split-sum DFG table: `size × size` texels of `(scale, bias)` for
    /// n·v along x and perceptual roughness along y (row 0 = smoothest),
    /// `samples` GGX samples each; height-correlated Smith visibility.
    /// `src` is bound but not read (any cube will do).
    pub fn dfg(&self, gpu: &Gpu, src: &GpuEnvironment, size: u32, samples: u32) -> Result<Vec<[f32; 2]>, GpuError> {
        let out = target_2d(gpu, "dfg table", size, 1)?;
        let view =
            out.create_view(&wgpu::TextureViewDescriptor { label: Some("dfg table view"), ..Default::default() });
        self.draw(gpu, src, Self::params(src, Face::PosX, size, samples, 3, 0.0, [0.0; 4]), &[view], &self.dfg)?;
        gpu.check("dfg table")?;
        let bytes = read_texture_region(gpu, &out, 0, 0, size, size, 8)?;
        let halves: &[half::f16] = bytemuck::cast_slice(&bytes);
        Ok(halves.chunks_exact(4).map(|c| [c[0].to_f32(), c[1].to_f32()]).collect())
    }
}

/// An RGBA16F 2D render target with `mips` levels that can be read back.
fn target_2d(gpu: &Gpu, label: &str, size: u32, mips: u32) -> Result<wgpu::Texture, GpuError> {
    rgba16f_texture(gpu, label, size, 1, mips, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC)
}

/// Render targets of a prefiltered cube: one 2D texture per face, each with
/// its mips (plain 2D targets render the same on every backend).
/// Level 0 of `fine` (side `side · k`) reduced to side `side`: each texel the
/// mean of its `k × k` fine texels weighted by their exact solid angles.
fn block_means(fine: &Cubemap, side: u32, k: u32) -> [Vec<[f32; 3]>; 6] {
    let n = side * k;
    Face::ALL.map(|face| {
        let t = fine.face(0, face);
        (0..side * side)
            .map(|i| {
                let (x, y) = (i % side, i / side);
                let (mut acc, mut w) = ([0.0f64; 3], 0.0f64);
                for j in 0..k {
                    for q in 0..k {
                        let (fx, fy) = (x * k + q, y * k + j);
                        let om = mobivis_data::env::texel_solid_angle(fx, fy, n) as f64;
                        let v = t[(fy * n + fx) as usize];
                        for c in 0..3 {
                            acc[c] += v[c] as f64 * om;
                        }
                        w += om;
                    }
                }
                acc.map(|a| (a / w) as f32)
            })
            .collect()
    })
}

struct FaceTargets([wgpu::Texture; 6]);

impl FaceTargets {
    fn new(gpu: &Gpu, label: &str, size: u32, mips: u32) -> Result<Self, GpuError> {
        let v: Vec<wgpu::Texture> =
            Face::ALL.iter().map(|_| target_2d(gpu, label, size, mips)).collect::<Result<_, _>>()?;
        let arr: [wgpu::Texture; 6] = v.try_into().map_err(|_| GpuError::Readback("six faces".into()))?;
        Ok(FaceTargets(arr))
    }

    fn view(&self, mip: u32, face: Face) -> wgpu::TextureView {
        self.0[face.index()].create_view(&wgpu::TextureViewDescriptor {
            label: Some("prefilter target face"),
            base_mip_level: mip,
            mip_level_count: Some(1),
            ..Default::default()
        })
    }
}

fn read_cube(gpu: &Gpu, t: &FaceTargets, size: u32, mips: u32) -> Result<Cubemap, GpuError> {
    let mut levels = Vec::with_capacity(mips as usize);
    for m in 0..mips {
        let s = (size >> m).max(1);
        let mut faces: [Vec<[f32; 3]>; 6] = Default::default();
        for face in Face::ALL {
            let bytes = read_texture_region(gpu, &t.0[face.index()], m, 0, s, s, 8)?;
            let halves: &[half::f16] = bytemuck::cast_slice(&bytes);
            faces[face.index()] =
                halves.chunks_exact(4).map(|c| [c[0].to_f32(), c[1].to_f32(), c[2].to_f32()]).collect();
        }
        levels.push(faces);
    }
    Cubemap::from_levels(size, levels).map_err(|e| GpuError::Readback(e.to_string()))
}

#[cfg(test)]
mod tests {
    #[test]
    fn prefilter_shader_validates_with_naga() {
        crate::validate_wgsl(super::PREFILTER_WGSL, "prefilter.wgsl");
    }
}
