//! Volume rendering: the GPU twin of a [`Volume`](mobivis_data::Volume) and the ray caster.

mod inputs;
mod progressive;
mod show;
mod slices;
mod texture;

pub use slices::{MAX_PLANES, SLICES_WGSL, SliceRenderer, SliceVolume};

pub use inputs::{FrameInputs, MIN_EMPTY_FRACTION, brick_grid};
pub use progressive::{ProgressiveRenderer, RefineFrame};
pub use show::{HISTOGRAM_BINS, LoadedVolume, ShowError, VolumeShow};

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

/// The WGSL source of the ray caster (without its volume binding, see [`raycast_wgsl`]).
pub const RAYCAST_WGSL: &str = include_str!("raycast.wgsl");

/// The volume binding and `sample_tc` of the 3D-texture path.
const SAMPLE_3D: &str = "@group(0) @binding(1) var volume: texture_3d<f32>;

// The scale from volume to texture coordinates (padding to whole blocks).
fn tc_scale() -> vec3f {
    return p.tc_scale.xyz;
}

// The texel value at texture coordinates `t` (volume coordinates · tc_scale()).
fn sample_scaled(t: vec3f) -> f32 {
    let s = textureSampleLevel(volume, volume_sampler, t, 0.0);
    if (RGB) {
        return dot(s, p.channels);
    }
    return s.r;
}

fn sample_tc(tc: vec3f) -> f32 {
    return sample_scaled(tc * tc_scale());
}
";

/// The volume binding and `sample_tc` of the mosaic path: bilinear within
/// two neighbouring slices' tiles (clamped half a texel inside, as
/// clamp-to-edge does, the border keeping the footprint in the tile) and a
/// lerp between them. Tiles are `p.mosaic.zw` texels apart (the slice,
/// its border and any padding to whole compression blocks); with
/// `p.mosaic_page.w` = 4, four slices share a tile in its RGBA channels.
const SAMPLE_MOSAIC: &str = "@group(0) @binding(1) var volume: texture_2d_array<f32>;

// The texel of tile `g` at xy in [0, 1]² (bilinear within the tile).
fn tile_texel(xy: vec2f, g: i32) -> vec4f {
    let per = i32(p.mosaic.y);
    let page = g / per;
    let k = g - page * per;
    let row = i32(p.mosaic.x);
    let corner = vec2f(f32(k % row), f32(k / row)) * p.mosaic.zw;
    let dims = vec2f(1.0) / p.texel.xy;
    let t = corner + vec2f(1.0) + clamp(xy * dims, vec2f(0.5), dims - vec2f(0.5));
    return textureSampleLevel(volume, volume_sampler, t / p.mosaic_page.xy, page, 0.0);
}

fn tc_scale() -> vec3f {
    return vec3f(1.0);
}

fn sample_scaled(t: vec3f) -> f32 {
    return sample_tc(t);
}

fn sample_tc(tc: vec3f) -> f32 {
    let depth = p.mosaic_page.z;
    let z = clamp(tc.z * depth - 0.5, 0.0, depth - 1.0);
    let z0 = floor(z);
    let s0 = i32(z0);
    let s1 = min(s0 + 1, i32(depth) - 1);
    if (p.mosaic_page.w > 1.5) {
        // Four slices per tile in RGBA: both slices from one fetch unless
        // s1 starts the next tile (then its channel 0).
        let g0 = s0 / 4;
        let t0 = tile_texel(tc.xy, g0);
        let v0 = t0[s0 - 4 * g0];
        var v1 = v0;
        if (s1 / 4 == g0) {
            v1 = t0[s1 - 4 * g0];
        } else {
            v1 = tile_texel(tc.xy, s1 / 4).x;
        }
        return mix(v0, v1, z - z0);
    }
    if (RGB) {
        return mix(dot(tile_texel(tc.xy, s0), p.channels), dot(tile_texel(tc.xy, s1), p.channels), z - z0);
    }
    return mix(tile_texel(tc.xy, s0).r, tile_texel(tc.xy, s1).r, z - z0);
}
";

/// The ray caster's WGSL for the 3D-texture path or the mosaic path, in
/// composite with shading, skipping, clipping and a backdrop compiled in
/// (what the slice passes append to: they use its functions).
pub fn raycast_wgsl(mosaic: bool) -> String {
    raycast_wgsl_variant(Variant {
        mosaic,
        mode: 0,
        shade: true,
        skip: true,
        clip: true,
        backdrop: true,
        rgb: true,
        gradop: true,
        tf2d: false,
        pieces: None,
        correct: true,
        shadow: false,
    })
}

/// A specialization of the ray caster, its choices compiled in as WGSL
/// constants (`MODE`, `SHADE`, `SKIP`, `CLIP`, `BACKDROP`, `RGB`, `GRADOP`): software
/// rasterizers run a branch's body for every lane even when a uniform says
/// none takes it, so a composite loop carrying unused gradient shading cost
/// 2.5× (measured on llvmpipe). Pipelines are made per variant on first use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Variant {
    /// The mosaic path (else the 3D texture).
    pub mosaic: bool,
    /// The mode ([`mobivis_data::RenderMode::index`]).
    pub mode: u32,
    /// Composite shades with the gradient.
    pub shade: bool,
    /// Rays read the brick occupancy to jump empty bricks.
    pub skip: bool,
    /// A crop box or clip planes.
    pub clip: bool,
    /// Opaque geometry to stop at and composite over.
    pub backdrop: bool,
    /// The texels are RGB blocks (BC1, ETC2) whose channels' mean is the value.
    pub rgb: bool,
    /// Composite multiplies opacity by the transfer function's gradient opacity.
    pub gradop: bool,
    /// Composite reads the 2D transfer function (value × gradient magnitude).
    pub tf2d: bool,
    /// Composite evaluates the transfer function in closed form
    /// ([`mobivis_data::transfer::AnalyticTf`]) instead of reading the table:
    /// its colour and opacity piece counts, unrolled into the shader
    /// (uniform reads at constant offsets; a loop over a uniform array cost
    /// llvmpipe a per-lane gather per piece, slower than the table).
    pub pieces: Option<(u8, u8)>,
    /// The closed form corrects opacity for a step other than one voxel.
    pub correct: bool,
    /// Volume shadows ([`ShadowTexture`]) in composite shading.
    pub shadow: bool,
}

impl Variant {
    /// The variant a frame of `settings` on a volume of `layout` takes.
    pub fn of(vol: &VolumeTexture, settings: &RaycastSettings, skip: bool, backdrop: bool, shadow: bool) -> Self {
        let pieces = settings.analytic(vol.range).map(|a| (a.color.len() as u8, a.opacity.len() as u8));
        Variant {
            mosaic: matches!(vol.layout, VolumeLayout::Mosaic(_)),
            rgb: matches!(vol.texel_format, TexelFormat::Block(c) if c.is_rgb()),
            gradop: settings.mode == mobivis_data::RenderMode::Composite && !settings.tf.gradient_opacity.is_empty(),
            tf2d: settings.mode == mobivis_data::RenderMode::Composite && settings.tf.tf2d.is_some(),
            pieces,
            correct: pieces.is_some() && settings.step_voxels != 1.0,
            shadow: shadow && settings.tf.shade && settings.mode == mobivis_data::RenderMode::Composite,
            mode: settings.mode.index(),
            shade: settings.tf.shade && settings.mode == mobivis_data::RenderMode::Composite,
            skip: skip && matches!(settings.mode, mobivis_data::RenderMode::Composite | mobivis_data::RenderMode::Iso),
            clip: !settings.clip.is_none(),
            backdrop,
        }
    }
}

/// The WGSL of one [`Variant`].
pub fn raycast_wgsl_variant(v: Variant) -> String {
    let sample = if v.mosaic { SAMPLE_MOSAIC } else { SAMPLE_3D };
    // The sampling functions read the uniform, so they follow its declaration.
    let at = RAYCAST_WGSL.find("@group(0) @binding(2)").unwrap_or(0);
    format!(
        "const MODE: u32 = {}u;\nconst SHADE: bool = {};\nconst SKIP: bool = {};\nconst CLIP: bool = {};\n\
         const BACKDROP: bool = {};\nconst RGB: bool = {};\nconst GRADOP: bool = {};\nconst TF2D: bool = {};\n\
         const ANALYTIC: bool = {};\nconst CORRECT: bool = {};\nconst SHADOW: bool = {};\n{}{sample}\n{}",
        v.mode,
        v.shade,
        v.skip,
        v.clip,
        v.backdrop,
        v.rgb,
        v.gradop,
        v.tf2d,
        v.pieces.is_some(),
        v.correct,
        v.shadow,
        &RAYCAST_WGSL[..at],
        &RAYCAST_WGSL[at..]
    ) + &closed_form_wgsl(v.pieces.unwrap_or((0, 0)))
        + if v.shadow { SHADOW_3D } else { NO_SHADOW }
}

/// The shadow grid's binding and read (only in shadowed variants: the
/// minimal tier has no 3D textures).
const SHADOW_3D: &str = "
@group(0) @binding(10) var shadow_tex: texture_3d<f32>;

// The transmittance toward the shadows' light at `pos` (ShadowGrid::sample).
fn shadow_at(pos: vec3f) -> f32 {
    return textureSampleLevel(shadow_tex, volume_sampler, pos * p.inv_extent.xyz + 0.5, 0.0).r;
}
";

const NO_SHADOW: &str = "
fn shadow_at(pos: vec3f) -> f32 {
    return 1.0;
}
";

/// `tf_closed_form(u)`, the CPU twin's `AnalyticTf::eval` unrolled for
/// `(colour, opacity)` pieces (the uniform's `tf_cx`, `tf_cd`, `tf_a`).
fn closed_form_wgsl((nc, na): (u8, u8)) -> String {
    let mut f = String::from(
        "\n// The transfer function in closed form at u (AnalyticTf::eval), unrolled.\n\
         fn tf_closed_form(cf: ClosedForm, u0: f32) -> vec4f {\n    let u = clamp(u0, 0.0, 1.0);\n    \
         var rgb = cf.base.rgb;\n    var a = cf.base.a;\n",
    );
    for i in 0..nc {
        f += &format!("    rgb += clamp((u - cf.cx[{i}].x) * cf.cx[{i}].y, 0.0, 1.0) * cf.cd[{i}].rgb;\n");
    }
    for i in 0..na {
        f += &format!("    a += clamp((u - cf.a[{i}].x) * cf.a[{i}].y, 0.0, 1.0) * cf.a[{i}].z;\n");
    }
    f + "    if (CORRECT) {\n        a = 1.0 - pow(max(1.0 - a, 0.0), cf.step);\n    }\n    \
         return vec4f(rgb, a);\n}\n"
}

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

/// A volume-shadow grid on the GPU ([`ShadowGrid`]): an R8 3D texture of
/// the transmittance, read trilinearly, and its light.
#[derive(Debug)]
pub struct ShadowTexture {
    /// The transmittance.
    pub texture: wgpu::Texture,
    /// Unit direction toward the light, volume frame.
    pub light: glam::Vec3,
}

impl ShadowTexture {
    /// Uploads `g`; fails (not panics) where the tier has no 3D textures, on
    /// a grid over the device's 3D limit or of the wrong length.
    pub fn new(gpu: &Gpu, g: &ShadowGrid) -> Result<Self, GpuError> {
        if !gpu.tier().has_3d_textures() {
            return Err(GpuError::Unsupported(format!(
                "volume shadows need 3D textures, which tier {} has none of",
                gpu.tier()
            )));
        }
        let [x, y, z] = g.dims;
        if g.transmittance.len() != (x as usize) * (y as usize) * (z as usize) || x.min(y).min(z) == 0 {
            return Err(GpuError::Unsupported(format!(
                "a {x}×{y}×{z} shadow grid needs that many texels, not {}",
                g.transmittance.len()
            )));
        }
        let max = gpu.device.limits().max_texture_dimension_3d;
        if x.max(y).max(z) > max {
            return Err(GpuError::Unsupported(format!("a {x}×{y}×{z} shadow grid exceeds {max} per axis")));
        }
        let size = wgpu::Extent3d { width: x, height: y, depth_or_array_layers: z };
        let texture = gpu.scoped("volume shadow grid", || {
            gpu.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("volume shadow grid"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D3,
                format: wgpu::TextureFormat::R8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            })
        })?;
        gpu.queue.write_texture(
            texture.as_image_copy(),
            &g.transmittance,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(x), rows_per_image: Some(y) },
            size,
        );
        Ok(ShadowTexture { texture, light: g.light })
    }
}

/// Opaque geometry on the GPU for the ray caster to composite with
/// ([`Backdrop`]): linear depth (R32F, read with `textureLoad`) and colour
/// (RGBA8), at any resolution (read at the nearest texel).
#[derive(Debug)]
pub struct BackdropTexture {
    /// Linear depth along the view direction (`f32::MAX` where nothing is).
    pub depth: wgpu::Texture,
    /// Colour.
    pub color: wgpu::Texture,
}

impl BackdropTexture {
    /// Uploads `b`; fails (not panics) on a size the device does not take or
    /// arrays of the wrong length.
    pub fn new(gpu: &Gpu, b: &Backdrop) -> Result<Self, GpuError> {
        let n = b.width as usize * b.height as usize;
        if b.depth.len() != n || b.color.len() != n || n == 0 {
            return Err(GpuError::Unsupported(format!(
                "a {}×{} backdrop needs {n} depths and colours, not {} and {}",
                b.width,
                b.height,
                b.depth.len(),
                b.color.len()
            )));
        }
        let max = gpu.capabilities().max_texture_2d;
        if b.width > max || b.height > max {
            return Err(GpuError::Unsupported(format!("a {}×{} backdrop exceeds {max}²", b.width, b.height)));
        }
        let make = |label: &str, format| {
            gpu.scoped(label, || {
                gpu.device.create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d { width: b.width, height: b.height, depth_or_array_layers: 1 },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                    view_formats: &[],
                })
            })
        };
        let depth = make("backdrop depth", wgpu::TextureFormat::R32Float)?;
        let color = make("backdrop colour", wgpu::TextureFormat::Rgba8Unorm)?;
        let z: Vec<f32> = b.depth.iter().map(|&z| if z.is_finite() { z } else { f32::MAX }).collect();
        let extent = wgpu::Extent3d { width: b.width, height: b.height, depth_or_array_layers: 1 };
        let layout = |bpp: u32| wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(b.width * bpp),
            rows_per_image: None,
        };
        gpu.queue.write_texture(depth.as_image_copy(), bytemuck::cast_slice(&z), layout(4), extent);
        gpu.queue.write_texture(color.as_image_copy(), bytemuck::cast_slice(&b.color), layout(4), extent);
        Ok(BackdropTexture { depth, color })
    }
}

/// The brick occupancy of a volume on the GPU, for empty-space skipping:
/// an R8 texture of `bricks.x × (bricks.y · bricks.z)` texels, 255 where
/// rays must sample a brick. Rebuilt with [`Self::update`] whenever the
/// transfer function or the iso value changes.
#[derive(Debug)]
pub struct SkipTexture {
    /// The texture.
    pub texture: wgpu::Texture,
    /// Bricks per axis.
    pub bricks: [u32; 3],
    /// Brick side in voxels.
    pub brick: u32,
}

fn occupancy_texture(gpu: &Gpu, width: u32, height: u32) -> Result<wgpu::Texture, GpuError> {
    gpu.scoped("brick occupancy", || {
        gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("brick occupancy"),
            size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        })
    })
}

impl SkipTexture {
    /// The occupancy `occupancy` (one byte per brick, x fastest, as
    /// [`mobivis_data::bricks::BrickGrid::occupancy`] gives it) of `grid`.
    pub fn new(gpu: &Gpu, grid: &mobivis_data::bricks::BrickGrid, occupancy: &[u8]) -> Result<Self, GpuError> {
        let [x, y, z] = grid.dims;
        let max = gpu.device.limits().max_texture_dimension_2d;
        if x > max || y * z > max {
            return Err(GpuError::Unsupported(format!("a brick grid of {x}×{y}×{z} does not fit a {max}² texture")));
        }
        let t = SkipTexture { texture: occupancy_texture(gpu, x, y * z)?, bricks: grid.dims, brick: grid.brick };
        t.update(gpu, occupancy)?;
        Ok(t)
    }

    /// Uploads a new occupancy (after a transfer-function edit).
    pub fn update(&self, gpu: &Gpu, occupancy: &[u8]) -> Result<(), GpuError> {
        let [x, y, z] = self.bricks;
        if occupancy.len() != (x * y * z) as usize {
            return Err(GpuError::Unsupported(format!("{} occupancy bytes for {x}×{y}×{z} bricks", occupancy.len())));
        }
        let texels: Vec<u8> = occupancy.iter().map(|&o| if o != 0 { 255 } else { 0 }).collect();
        gpu.queue.write_texture(
            self.texture.as_image_copy(),
            &texels,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(x), rows_per_image: None },
            wgpu::Extent3d { width: x, height: y * z, depth_or_array_layers: 1 },
        );
        Ok(())
    }
}

/// The transfer function of a frame on the GPU ([`lut_table`]).
#[derive(Debug)]
pub struct TransferTables {
    /// The 1D table: a uniform buffer of [`LUT_SIZE`] RGBA `f32` entries
    /// (16 KB, within every tier's uniform-buffer limit). Read as an array —
    /// two loads and a lerp per sample, the CPU twin's `lut_lookup` exactly —
    /// it costs software rasterizers 12 % less per frame than two texel
    /// fetches (llvmpipe, the VTK wavelet at 900²).
    pub lut: wgpu::Buffer,
    /// The 2D function's table ([`mobivis_data::transfer2d::Table2d`]):
    /// RGBA32F premultiplied, value along x, gradient magnitude along y,
    /// read with four `textureLoad`s and the CPU twin's lerps; 2×2 and
    /// unused without a 2D function.
    pub table2d: wgpu::Texture,
    /// The 2D table's gradient magnitude of its top row (0 without one).
    pub gradient_max: f32,
}

/// The transfer-function tables of `settings` over the value `range`.
pub(crate) fn lut_table(gpu: &Gpu, range: (f32, f32), settings: &RaycastSettings) -> Result<TransferTables, GpuError> {
    use wgpu::util::DeviceExt;
    let lut = settings.lut(range);
    let entries: Vec<f32> = lut.iter().flatten().copied().collect();
    let lut = gpu.scoped("transfer-function table", || {
        gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("transfer-function table"),
            contents: bytemuck::cast_slice(&entries),
            usage: wgpu::BufferUsages::UNIFORM,
        })
    })?;
    let t2 = settings.table2d(range);
    let (w, h, texels, gradient_max) = match &t2 {
        Some(t) => (t.values as u32, t.gradients as u32, t.rgba.clone(), t.gradient_max),
        None => (2, 2, vec![[0.0f32; 4]; 4], 0.0),
    };
    let max = gpu.capabilities().max_texture_2d;
    if w > max || h > max {
        return Err(GpuError::Unsupported(format!("a {w}×{h} 2D transfer-function table exceeds {max}²")));
    }
    let size = wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 };
    let table2d = gpu.scoped("2D transfer-function table", || {
        gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("2D transfer-function table"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        })
    })?;
    gpu.queue.write_texture(
        table2d.as_image_copy(),
        bytemuck::cast_slice(&texels),
        wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(w * 16), rows_per_image: None },
        size,
    );
    Ok(TransferTables { lut, table2d, gradient_max })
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
    fn raycast_shader_validates_with_naga() {
        for mosaic in [false, true] {
            for mode in 0..5 {
                for k in 0..512u32 {
                    let (shade, skip, clip, backdrop) = (k & 1 != 0, k & 2 != 0, k & 4 != 0, k & 8 != 0);
                    let (rgb, gradop, tf2d) = (k & 16 != 0, k & 32 != 0, k & 64 != 0);
                    let pieces = (k & 128 != 0).then_some(((k % 8) as u8, (k / 64 % 8) as u8));
                    let correct = k & 256 != 0;
                    let shadow = k % 3 == 0;
                    let v = super::Variant {
                        shadow,
                        mosaic,
                        mode,
                        shade,
                        skip,
                        clip,
                        backdrop,
                        rgb,
                        gradop,
                        tf2d,
                        pieces,
                        correct,
                    };
                    crate::validate_wgsl(&super::raycast_wgsl_variant(v), &format!("{v:?}"));
                }
            }
        }
    }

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
