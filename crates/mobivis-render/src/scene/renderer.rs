//! (One file of about 1,500 lines for now: upload, pipelines, uniform
//! packing, shadow set-up and coverage all reach into the renderer's private
//! state; splitting it by job is issue 28's item 3.)
//!
//! The mesh renderer: a forward reference path and the deferred path over
//! any G-buffer layout, with the same material model and the same shading
//! code (`shade.wgsl`), so that the two differ only by what the G-buffer
//! stores.

use std::fmt;
use std::str::FromStr;

use glam::{Mat4, Vec3};
use mobivis_data::Cubemap;
use mobivis_data::Sh9;
use mobivis_data::gbuffer::{Attachment, GBufferLayout, NormalEncoding, TargetFormat};
use mobivis_data::local_cubemap::LocalCubemap;
use mobivis_data::mesh::{Aabb, Lightmap, Scene, Texture};
use mobivis_gpu::{Gpu, GpuError, OffscreenTarget, wgpu};

use super::gbuffer::{GBuffer, PACK_WGSL, output_wgsl, wgpu_format};
use super::shadow_map::{LightFrustum, ShadowMap, ShadowMapSettings, light_frustum};
use super::{begin_pass, begin_timed_pass, clear_to, fullscreen_timed, target_2d, texture_2d};
use crate::env::GpuCubemap;

const SHADE_WGSL: &str = include_str!("shade.wgsl");
const MESH_WGSL: &str = include_str!("mesh.wgsl");
const LIGHTING_WGSL: &str = include_str!("lighting.wgsl");
const TONEMAP_WGSL: &str = include_str!("tonemap.wgsl");

/// Floats per interleaved vertex: position 3, normal 3, tangent 4, uv0 2, uv1 2.
const VERTEX_FLOATS: usize = 14;

/// The vertex attributes of the interleaved vertex.
const VERTEX_ATTRIBUTES: [wgpu::VertexAttribute; 5] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32x2, 4 => Float32x2];

/// The two pipelines of a mesh pass — back faces culled (index 0) and
/// double-sided (1) — running `vs_mesh` and `fs_entry` of `module` with a
/// Depth32Float test `depth` = (compare, write depth).
pub(crate) fn mesh_pipelines(
    dev: &wgpu::Device,
    label: &str,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    fs_entry: &str,
    targets: &[Option<wgpu::ColorTargetState>],
    depth: (wgpu::CompareFunction, bool),
) -> [wgpu::RenderPipeline; 2] {
    let (compare, write) = depth;
    [Some(wgpu::Face::Back), None].map(|cull_mode| {
        dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(label),
            layout: Some(layout),
            vertex: wgpu::VertexState {
                module,
                entry_point: Some("vs_mesh"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout())],
            },
            primitive: wgpu::PrimitiveState { cull_mode, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: wgpu::TextureFormat::Depth32Float,
                depth_write_enabled: Some(write),
                depth_compare: Some(compare),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module,
                entry_point: Some(fs_entry),
                compilation_options: Default::default(),
                targets,
            }),
            multiview_mask: None,
            cache: None,
        })
    })
}

/// The layout of the scene's vertex buffers.
pub(crate) fn vertex_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: (VERTEX_FLOATS * 4) as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &VERTEX_ATTRIBUTES,
    }
}

/// How lightmaps are stored on the GPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LightmapFormat {
    /// RGBA8 with a shared multiplier in alpha, over [`RGBM_RANGE`] (works everywhere, 4 bytes).
    Rgbm,
    /// `Rgb9e5Ufloat` (shared exponent, sampled natively, 4 bytes).
    #[default]
    Rgb9e5,
}

/// The range of RGBM lightmaps (irradiance up to this).
pub const RGBM_RANGE: f32 = 16.0;

/// Image-based light for the renderer: what `mobivis bake env` writes.
#[derive(Debug, Clone)]
pub struct SceneEnvironment {
    /// Radiance SH9 of the environment (the manifest's `sh9`).
    pub sh9: Sh9,
    /// GGX prefiltered radiance, roughness `m / (mips − 1)` per mip.
    pub ggx: Cubemap,
    /// The DFG table: side and texels (x = n·v, y = roughness).
    pub dfg: (u32, Vec<[f32; 2]>),
}

/// A directional light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionalLight {
    /// Unit direction towards the light (world).
    pub direction: Vec3,
    /// Radiance × solid angle (irradiance on a surface facing it), linear RGB.
    pub color: Vec3,
}

/// A point light (inverse-square falloff).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLight {
    /// Position (world).
    pub position: Vec3,
    /// Irradiance on a surface facing it at distance 1, linear RGB.
    pub intensity: Vec3,
    /// Radius of the spherical light (0: a point): how soft the shadows of a
    /// local cubemap ([`SceneRenderer::set_local_cubemap`]) are.
    pub radius: f32,
}

/// Tone mapping merged into the shading pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ToneMap {
    /// The ACES filmic fit (Hill).
    #[default]
    Aces,
    /// Khronos PBR Neutral.
    Neutral,
    /// Clamp only.
    None,
}

impl FromStr for ToneMap {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "aces" => Ok(ToneMap::Aces),
            "neutral" | "pbr-neutral" => Ok(ToneMap::Neutral),
            "none" | "clamp" => Ok(ToneMap::None),
            _ => Err(format!("unknown tone mapper '{s}' (expected aces, neutral or none)")),
        }
    }
}

/// Which path renders the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShadingPath {
    /// One pass: material, shading and tone mapping per fragment (the reference).
    Forward,
    /// Geometry pass into a G-buffer, then a fullscreen lighting + tone-mapping pass.
    Deferred {
        /// The G-buffer layout.
        layout: GBufferLayout,
        /// Normal storage in 8-bit targets.
        normals: NormalEncoding,
    },
}

impl fmt::Display for ShadingPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShadingPath::Forward => f.write_str("forward"),
            ShadingPath::Deferred { layout, normals } => write!(f, "deferred {layout}/{normals}"),
        }
    }
}

/// What a frame shows: the camera, the lights and the display transform.
#[derive(Debug, Clone, Copy)]
pub struct SceneFrame<'a> {
    /// The camera.
    pub view: SceneView,
    /// Directional lights (these first, then the point lights: 4 in all are used).
    pub lights: &'a [DirectionalLight],
    /// Point lights.
    pub points: &'a [PointLight],
    /// The tone mapper.
    pub tonemap: ToneMap,
    /// Linear exposure before tone mapping.
    pub exposure: f32,
}

/// A perspective camera looking at a model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneView {
    /// Eye position.
    pub eye: Vec3,
    /// Point looked at.
    pub target: Vec3,
    /// Up direction.
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_y_deg: f32,
    /// Near plane distance.
    pub near: f32,
    /// Far plane distance.
    pub far: f32,
}

impl SceneView {
    /// Orbits the centre of `bounds`: `azimuth` degrees around +Y from +Z,
    /// `elevation` degrees above the horizontal, at `distance` times the
    /// distance at which the bounding sphere fills the view.
    pub fn orbit(bounds: &Aabb, azimuth_deg: f32, elevation_deg: f32, distance: f32) -> Self {
        let center = bounds.center();
        let radius = (bounds.size().length() * 0.5).max(1e-6);
        let fov_y_deg: f32 = 40.0;
        let fit = radius / (fov_y_deg.to_radians() * 0.5).sin();
        let d = fit * distance.max(1e-3);
        let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
        let dir = Vec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
        SceneView {
            eye: center + dir * d,
            target: center,
            up: Vec3::Y,
            fov_y_deg,
            near: (d - radius * 1.05).max(d * 1e-3),
            far: d + radius * 1.05,
        }
    }
}

impl SceneView {
    /// The right-handed perspective projection with depth in [0, 1] (WebGPU clip space).
    pub fn projection(&self, aspect: f32) -> Mat4 {
        mobivis_data::camera::perspective_rh_zo(self.fov_y_deg.to_radians(), aspect, self.near, self.far)
    }

    /// World → view (right-handed, the camera looks down −Z).
    pub fn view_matrix(&self) -> Mat4 {
        mobivis_data::camera::look_at_rh(self.eye, self.target, self.up)
    }
}

struct GpuMesh {
    /// Its index in the scene, and its bounds.
    source: usize,
    bounds: Aabb,
    double_sided: bool,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
    /// Material, its textures and the mesh's lightmap (group 1).
    group: wgpu::BindGroup,
}

/// A scene on the GPU with its environment, ready to render along any path.
pub struct SceneRenderer {
    meshes: Vec<GpuMesh>,
    /// Meshes drawn with a lightmap.
    pub lightmapped: usize,
    pub(crate) material_layout: wgpu::BindGroupLayout,
    pub(crate) frame_layout: wgpu::BindGroupLayout,
    frame_buffer: wgpu::Buffer,
    pub(crate) frame_group: wgpu::BindGroup,
    /// What the frame group binds, kept to rebuild it with a local cubemap.
    ggx_view: wgpu::TextureView,
    dfg_view: wgpu::TextureView,
    env_sampler: wgpu::Sampler,
    /// The local cubemap of soft shadows (a 1² stand-in until one is set)
    /// and, once set, its uniform words.
    shadow_cube: GpuCubemap,
    shadow_opacity: GpuCubemap,
    shadow: Option<[f32; 12]>,
    /// The shadow map of the first point light, where set, and the 1²
    /// stand-in depth map and the comparison sampler the frame group binds.
    shadow_map: Option<ShadowMap>,
    no_shadow_map: wgpu::TextureView,
    compare_sampler: wgpu::Sampler,
    visibility_output: bool,
    local_reflections: bool,
    irradiance: Sh9,
    ggx_mips: u32,
    has_env: bool,
    background: bool,
    /// Triangles drawn per frame.
    pub triangles: u64,
}

impl fmt::Debug for SceneRenderer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SceneRenderer").field("meshes", &self.meshes.len()).field("triangles", &self.triangles).finish()
    }
}

fn upload_texture(gpu: &Gpu, t: &Texture, label: &str) -> Result<wgpu::TextureView, GpuError> {
    let max = gpu.device.limits().max_texture_dimension_2d;
    if t.width > max || t.height > max {
        return Err(GpuError::Unsupported(format!(
            "texture {label} is {}×{}, over this tier's {max}",
            t.width, t.height
        )));
    }
    let format = if t.srgb { wgpu::TextureFormat::Rgba8UnormSrgb } else { wgpu::TextureFormat::Rgba8Unorm };
    Ok(texture_2d(gpu, label, t.width, t.height, format, &t.rgba8, 4)?.create_view(&Default::default()))
}

fn upload_lightmap(
    gpu: &Gpu,
    l: &Lightmap,
    format: LightmapFormat,
    label: &str,
) -> Result<wgpu::TextureView, GpuError> {
    if l.texels.len() != (l.width as usize) * (l.height as usize) || l.width == 0 || l.height == 0 {
        return Err(GpuError::Unsupported(format!("{label}: {} texels for {}×{}", l.texels.len(), l.width, l.height)));
    }
    let (fmt, bytes): (wgpu::TextureFormat, Vec<u8>) = match format {
        LightmapFormat::Rgbm => (
            wgpu::TextureFormat::Rgba8Unorm,
            l.texels.iter().flat_map(|t| mobivis_data::texel::rgbm_encode(*t, RGBM_RANGE)).collect(),
        ),
        LightmapFormat::Rgb9e5 => (
            wgpu::TextureFormat::Rgb9e5Ufloat,
            l.texels.iter().flat_map(|t| mobivis_data::texel::pack_rgb9e5(*t).to_le_bytes()).collect(),
        ),
    };
    Ok(texture_2d(gpu, label, l.width, l.height, fmt, &bytes, 4)?.create_view(&Default::default()))
}

fn buffer(gpu: &Gpu, label: &str, bytes: &[u8], usage: wgpu::BufferUsages) -> Result<wgpu::Buffer, GpuError> {
    gpu.scoped(label, || {
        let b = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: (bytes.len() as u64).next_multiple_of(4).max(4),
            usage: usage | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut padded = bytes.to_vec();
        padded.resize(padded.len().next_multiple_of(4).max(4), 0);
        gpu.queue.write_buffer(&b, 0, &padded);
        b
    })
}

/// Bytes of the frame uniform (`Frame` in shade.wgsl).
const FRAME_BYTES: usize = 736;

/// The frame group: the uniform, the GGX cube, the DFG table, the local
/// cubemap's colour and opacity (R8: what the shadows read), the shadow map
/// (twice: for comparisons and as float), the environment sampler and the
/// shadow map's comparison sampler.
fn frame_bind_group(
    gpu: &Gpu,
    layout: &wgpu::BindGroupLayout,
    uniform: &wgpu::Buffer,
    [ggx, dfg, shadow, map, opacity]: [&wgpu::TextureView; 5],
    [sampler, compare]: [&wgpu::Sampler; 2],
) -> wgpu::BindGroup {
    gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("scene frame group"),
        layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(ggx) },
            wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(dfg) },
            wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::Sampler(sampler) },
            wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::TextureView(shadow) },
            wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::TextureView(map) },
            wgpu::BindGroupEntry { binding: 6, resource: wgpu::BindingResource::TextureView(map) },
            wgpu::BindGroupEntry { binding: 7, resource: wgpu::BindingResource::Sampler(compare) },
            wgpu::BindGroupEntry { binding: 8, resource: wgpu::BindingResource::TextureView(opacity) },
        ],
    })
}

fn entry(binding: u32, visibility: wgpu::ShaderStages, ty: wgpu::BindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry { binding, visibility, ty, count: None }
}

fn tex_ty(dim: wgpu::TextureViewDimension, filterable: bool) -> wgpu::BindingType {
    wgpu::BindingType::Texture {
        sample_type: wgpu::TextureSampleType::Float { filterable },
        view_dimension: dim,
        multisampled: false,
    }
}

const UNIFORM: wgpu::BindingType = wgpu::BindingType::Buffer {
    ty: wgpu::BufferBindingType::Uniform,
    has_dynamic_offset: false,
    min_binding_size: None,
};

/// The pipelines of one shading path, created once and reused frame after frame.
pub struct PathPipelines {
    path: ShadingPath,
    first: [wgpu::RenderPipeline; 2],
    background: Option<wgpu::RenderPipeline>,
    lighting: Option<(wgpu::RenderPipeline, wgpu::BindGroupLayout)>,
    tonemap: Option<(wgpu::RenderPipeline, wgpu::BindGroupLayout)>,
    attachments: Vec<Attachment>,
    transient: bool,
    /// Frame-size resources, made by the first frame of each size.
    targets: std::sync::Mutex<Option<FrameTargets>>,
}

impl fmt::Debug for PathPipelines {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PathPipelines").field("path", &self.path).field("attachments", &self.attachments).finish()
    }
}

impl PathPipelines {
    /// The G-buffer attachments this path uses on this GPU (empty for forward).
    pub fn attachments(&self) -> &[Attachment] {
        &self.attachments
    }

    /// The path.
    pub fn path(&self) -> ShadingPath {
        self.path
    }

    /// Whether the depth buffer is a transient attachment (never stored).
    pub fn transient(&self) -> bool {
        self.transient
    }
}

/// The WGSL prelude of every scene shader: the normal encoding, the packing and the shading.
pub(crate) fn prelude(normals: NormalEncoding) -> String {
    format!("const OCT: bool = {};\n{PACK_WGSL}\n{SHADE_WGSL}\n", normals == NormalEncoding::Oct)
}

/// `GStored` and `store_layout` for a layout (the mesh shader's geometry entry uses them).
fn store_glue(layout: GBufferLayout) -> &'static str {
    match layout {
        GBufferLayout::Fat => {
            "alias GStored = GFat;\nfn store_layout(s: Surface, d: f32) -> GFat { return store_fat(s); }\n"
        }
        GBufferLayout::Specular160 => {
            "alias GStored = G160;\nfn store_layout(s: Surface, d: f32) -> G160 { return store_160(s, d, OCT); }\n"
        }
        GBufferLayout::Metallic128 => {
            "alias GStored = G128;\nfn store_layout(s: Surface, d: f32) -> G128 { return store_128(s, d, OCT); }\n"
        }
    }
}

/// The mesh shader for `path` (forward entry, background, and for deferred the generated `fs_store`).
pub fn mesh_wgsl(path: ShadingPath, attachments: &[Attachment]) -> String {
    let (layout, normals) = match path {
        ShadingPath::Forward => (GBufferLayout::Metallic128, NormalEncoding::Oct),
        ShadingPath::Deferred { layout, normals } => (layout, normals),
    };
    let mut s = prelude(normals) + store_glue(layout) + MESH_WGSL;
    if matches!(path, ShadingPath::Deferred { .. }) {
        s += &output_wgsl(attachments, "GStored", "stored(v, front)", "v: VOut, @builtin(front_facing) front: bool");
    }
    s
}

/// Whether the lighting pass reads depth from the depth attachment (no R32F target).
fn depth_from_hw(attachments: &[Attachment]) -> bool {
    !attachments.iter().any(|a| a.format == TargetFormat::R32Float)
}

/// The lighting pass shader for a layout with these attachments.
pub fn lighting_wgsl(layout: GBufferLayout, normals: NormalEncoding, attachments: &[Attachment]) -> String {
    let mut s = prelude(normals) + LIGHTING_WGSL;
    let reads: Vec<&Attachment> =
        attachments.iter().filter(|a| a.format != TargetFormat::Depth32Float && a.name != "depth").collect();
    for (i, a) in reads.iter().enumerate() {
        s += &format!("@group(1) @binding({i}) var g_{}: texture_2d<f32>;\n", a.name);
    }
    let hw = depth_from_hw(attachments);
    // A Depth32Float texture binds as an unfilterable float texture too
    // (WebGPU allows it, and GLSL has no textureLoad of depth textures).
    s += &format!("@group(1) @binding({}) var g_depth: texture_2d<f32>;\n", reads.len());
    let load = |n: &str| format!("textureLoad(g_{n}, c, 0)");
    let call = match layout {
        GBufferLayout::Fat => format!("load_fat({}, {}, {})", load("light"), load("normal"), load("material")),
        GBufferLayout::Specular160 => {
            format!("load_160({}, {}, {}, {}, OCT)", load("light"), load("normal"), load("diffuse"), load("specular"))
        }
        GBufferLayout::Metallic128 => {
            format!("load_128({}, {}, {}, OCT)", load("light"), load("normal"), load("material"))
        }
    };
    // The naive `fat` pipeline leaves tone mapping to a separate pass.
    let out = if layout == GBufferLayout::Fat { "hdr" } else { "display" };
    let depth = if hw {
        format!(
            "    let d = textureLoad(g_depth, c, 0).r;\n    if (d >= 1.0) {{ return {out}(background(p.xy)); }}\n    let vp = view_pos_hw(p.xy, d);\n"
        )
    } else {
        format!(
            "    let d = textureLoad(g_depth, c, 0).r;\n    if (d <= 0.0) {{ return {out}(background(p.xy)); }}\n    let vp = view_pos_linear(p.xy, d);\n"
        )
    };
    s += &format!(
        "\n@fragment\nfn fs_lighting(@builtin(position) p: vec4f) -> @location(0) vec4f {{\n    let c = vec2<i32>(p.xy);\n{depth}    let s = {call};\n    return {out}(lit(vp, s));\n}}\n"
    );
    s
}

/// The separate tone-mapping pass of the `fat` pipeline.
pub fn tonemap_wgsl() -> String {
    prelude(NormalEncoding::Oct) + TONEMAP_WGSL
}

impl SceneRenderer {
    /// Uploads `scene` (vertex and index buffers, materials and their
    /// textures) and the environment (`None`: no image-based light, black
    /// background).
    pub fn new(gpu: &Gpu, scene: &Scene, env: Option<&SceneEnvironment>) -> Result<Self, GpuError> {
        Self::with_lightmaps(gpu, scene, env, &[], LightmapFormat::default())
    }

    /// [`Self::new`] with static diffuse light from HDR lightmaps:
    /// `lightmaps[i]` (irradiance, read on UV1) for mesh `i` of `scene`,
    /// stored as `format`. Lightmapped meshes take their diffuse light only
    /// from the map (the environment and the key light as baked, with
    /// occlusion and shadows); their specular stays image-based and dynamic.
    pub fn with_lightmaps(
        gpu: &Gpu,
        scene: &Scene,
        env: Option<&SceneEnvironment>,
        lightmaps: &[Option<Lightmap>],
        lightmap_format: LightmapFormat,
    ) -> Result<Self, GpuError> {
        Self::build(gpu, scene, env, lightmaps, lightmap_format, &[])
    }

    /// [`Self::new`] with baked per-vertex ambient occlusion:
    /// `vertex_ao[i][k]` (ambient access, 1 open) of vertex `k` of mesh `i`
    /// multiplies the image-based light there (diffuse and specular, as a
    /// glTF occlusion texture does); direct light is not occluded. Meshes
    /// with a wrong count are drawn without AO. The access rides in the
    /// vertex's UV1 slot, which such meshes then do not use.
    pub fn with_vertex_ao(
        gpu: &Gpu,
        scene: &Scene,
        env: Option<&SceneEnvironment>,
        vertex_ao: &[Vec<f32>],
    ) -> Result<Self, GpuError> {
        Self::build(gpu, scene, env, &[], LightmapFormat::default(), vertex_ao)
    }

    /// Shows the environment behind the geometry (the default) or clears
    /// to black, e.g. for compositing over a photograph.
    pub fn set_background(&mut self, on: bool) {
        self.background = on;
    }

    fn build(
        gpu: &Gpu,
        scene: &Scene,
        env: Option<&SceneEnvironment>,
        lightmaps: &[Option<Lightmap>],
        lightmap_format: LightmapFormat,
        vertex_ao: &[Vec<f32>],
    ) -> Result<Self, GpuError> {
        let dev = &gpu.device;
        let frag = wgpu::ShaderStages::FRAGMENT;
        let both = wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT;
        let frame_layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene frame layout"),
            entries: &[
                entry(0, both, UNIFORM),
                entry(1, frag, tex_ty(wgpu::TextureViewDimension::Cube, true)),
                entry(2, frag, tex_ty(wgpu::TextureViewDimension::D2, true)),
                entry(3, frag, wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering)),
                entry(4, frag, tex_ty(wgpu::TextureViewDimension::Cube, true)),
                entry(
                    5,
                    frag,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                ),
                entry(6, frag, tex_ty(wgpu::TextureViewDimension::D2, false)),
                entry(7, frag, wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison)),
                entry(8, frag, tex_ty(wgpu::TextureViewDimension::Cube, true)),
            ],
        });
        let material_layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene material layout"),
            entries: &[
                entry(0, frag, UNIFORM),
                entry(1, frag, tex_ty(wgpu::TextureViewDimension::D2, true)),
                entry(2, frag, tex_ty(wgpu::TextureViewDimension::D2, true)),
                entry(3, frag, tex_ty(wgpu::TextureViewDimension::D2, true)),
                entry(4, frag, tex_ty(wgpu::TextureViewDimension::D2, true)),
                entry(5, frag, tex_ty(wgpu::TextureViewDimension::D2, true)),
                entry(6, frag, wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering)),
                entry(7, frag, tex_ty(wgpu::TextureViewDimension::D2, true)),
                entry(8, frag, UNIFORM),
            ],
        });
        let frame_buffer = buffer(gpu, "scene frame uniform", &[0u8; FRAME_BYTES], wgpu::BufferUsages::UNIFORM)?;
        // The environment (or 1×1 stand-ins).
        let (ggx_view, ggx_mips) = match env {
            Some(e) => {
                let c = GpuCubemap::upload(gpu, &e.ggx)?;
                (c.view, c.mips)
            }
            None => {
                let c = GpuCubemap::upload(gpu, &Cubemap::from_fn(1, |_| [0.0; 3]))?;
                (c.view, 1)
            }
        };
        let (dfg_side, dfg) = match env {
            Some(e) => (e.dfg.0, e.dfg.1.clone()),
            None => (1, vec![[1.0, 0.0]]),
        };
        if dfg.len() != (dfg_side * dfg_side) as usize {
            return Err(GpuError::Unsupported(format!("the DFG table has {} texels, not {dfg_side}²", dfg.len())));
        }
        let dfg_bytes: Vec<u8> = dfg
            .iter()
            .flat_map(|t| [half::f16::from_f32(t[0]), half::f16::from_f32(t[1])])
            .flat_map(|h| h.to_le_bytes())
            .collect();
        let dfg_view =
            texture_2d(gpu, "scene dfg table", dfg_side, dfg_side, wgpu::TextureFormat::Rg16Float, &dfg_bytes, 4)?
                .create_view(&Default::default());
        let env_sampler = dev.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("scene environment sampler"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let shadow_cube = GpuCubemap::upload(gpu, &Cubemap::from_fn(1, |_| [0.0; 3]))?;
        let shadow_opacity = GpuCubemap::upload_r8(gpu, &Cubemap::from_fn(1, |_| [0.0; 3]), "scene no local cubemap")?;
        let no_shadow_map = target_2d(
            gpu,
            "scene no shadow map",
            1,
            1,
            wgpu::TextureFormat::Depth32Float,
            wgpu::TextureUsages::TEXTURE_BINDING,
        )?
        .create_view(&Default::default());
        let compare_sampler = dev.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("scene shadow map sampler"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let frame_group = frame_bind_group(
            gpu,
            &frame_layout,
            &frame_buffer,
            [&ggx_view, &dfg_view, &shadow_cube.view, &no_shadow_map, &shadow_opacity.view],
            [&env_sampler, &compare_sampler],
        );
        // Textures and materials.
        let views: Vec<wgpu::TextureView> = scene
            .textures
            .iter()
            .enumerate()
            .map(|(i, t)| upload_texture(gpu, t, &format!("scene texture {i}")))
            .collect::<Result<_, _>>()?;
        let one = |label: &str, px: [u8; 4], srgb: bool| -> Result<wgpu::TextureView, GpuError> {
            let f = if srgb { wgpu::TextureFormat::Rgba8UnormSrgb } else { wgpu::TextureFormat::Rgba8Unorm };
            Ok(texture_2d(gpu, label, 1, 1, f, &px, 4)?.create_view(&Default::default()))
        };
        let white_srgb = one("scene white srgb", [255; 4], true)?;
        let white = one("scene white", [255; 4], false)?;
        let flat = one("scene flat normal", [128, 128, 255, 255], false)?;
        let sampler = dev.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("scene material sampler"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let mut materials: Vec<(wgpu::Buffer, [wgpu::TextureView; 5])> = Vec::new();
        // Meshes without a material (PLY, OFF) get a grey dielectric "clay", the last one.
        let clay = mobivis_data::mesh::Material {
            name: "clay".into(),
            base_color: glam::Vec4::new(0.7, 0.7, 0.7, 1.0),
            metallic: 0.0,
            roughness: 0.5,
            ..Default::default()
        };
        let mats: Vec<&mobivis_data::mesh::Material> = scene.materials.iter().chain([&clay]).collect();
        for (i, m) in mats.iter().enumerate() {
            let pick =
                |r: &Option<mobivis_data::mesh::TextureRef>, fallback: &wgpu::TextureView| -> wgpu::TextureView {
                    r.as_ref().and_then(|t| views.get(t.texture)).unwrap_or(fallback).clone()
                };
            let u: [f32; 16] = [
                m.base_color.x,
                m.base_color.y,
                m.base_color.z,
                m.base_color.w,
                m.emissive.x,
                m.emissive.y,
                m.emissive.z,
                0.0,
                m.metallic,
                m.roughness,
                m.normal_scale,
                m.occlusion_strength,
                if m.alpha_mode == mobivis_data::mesh::AlphaMode::Mask { m.alpha_cutoff.max(1e-6) } else { 0.0 },
                m.normal_texture.is_some() as u32 as f32,
                m.double_sided as u32 as f32,
                0.0,
            ];
            let ub =
                buffer(gpu, &format!("scene material {i}"), bytemuck::cast_slice(&u), wgpu::BufferUsages::UNIFORM)?;
            let tv = [
                pick(&m.base_color_texture, &white_srgb),
                pick(&m.metallic_roughness_texture, &white),
                pick(&m.normal_texture, &flat),
                pick(&m.occlusion_texture, &white),
                pick(&m.emissive_texture, &white_srgb),
            ];
            materials.push((ub, tv));
        }
        let no_lightmap = one("scene no lightmap", [0, 0, 0, 0], false)?;
        // Geometry.
        let mut meshes = Vec::new();
        let mut triangles = 0u64;
        let mut lightmapped = 0usize;
        for (i, m) in scene.meshes.iter().enumerate() {
            if m.indices.is_empty() {
                continue;
            }
            let ao = vertex_ao.get(i).filter(|a| a.len() == m.positions.len());
            let mut v = Vec::with_capacity(m.positions.len() * VERTEX_FLOATS);
            for k in 0..m.positions.len() {
                let p = m.positions[k];
                let n = m.normals.get(k).copied().unwrap_or(Vec3::Y);
                let t = m.tangents.as_ref().and_then(|t| t.get(k).copied()).unwrap_or(glam::Vec4::ZERO);
                let uv = m.uv0.as_ref().and_then(|u| u.get(k).copied()).unwrap_or(glam::Vec2::ZERO);
                let uv1 = match ao {
                    Some(a) => glam::Vec2::new(a[k], 0.0),
                    None => m.uv1.as_ref().and_then(|u| u.get(k).copied()).unwrap_or(glam::Vec2::ZERO),
                };
                v.extend([p.x, p.y, p.z, n.x, n.y, n.z, t.x, t.y, t.z, t.w, uv.x, uv.y, uv1.x, uv1.y]);
            }
            let vertices =
                buffer(gpu, &format!("scene mesh {i} vertices"), bytemuck::cast_slice(&v), wgpu::BufferUsages::VERTEX)?;
            let indices = buffer(
                gpu,
                &format!("scene mesh {i} indices"),
                bytemuck::cast_slice(&m.indices),
                wgpu::BufferUsages::INDEX,
            )?;
            triangles += m.indices.len() as u64 / 3;
            let material = m.material.filter(|&k| k < materials.len()).unwrap_or(materials.len() - 1);
            // The mesh's lightmap, where it has one and UV1 to read it with.
            let lm = lightmaps.get(i).and_then(|l| l.as_ref()).filter(|_| m.uv1.is_some() && ao.is_none());
            let (lm_view, mode) = match lm {
                Some(l) => (
                    upload_lightmap(gpu, l, lightmap_format, &format!("scene mesh {i} lightmap"))?,
                    match lightmap_format {
                        LightmapFormat::Rgbm => 1.0,
                        LightmapFormat::Rgb9e5 => 2.0,
                    },
                ),
                None => (no_lightmap.clone(), if ao.is_some() { 3.0 } else { 0.0 }),
            };
            let lu = buffer(
                gpu,
                &format!("scene mesh {i} lightmap uniform"),
                bytemuck::cast_slice(&[mode, RGBM_RANGE, 0.0f32, 0.0]),
                wgpu::BufferUsages::UNIFORM,
            )?;
            let (ub, tv) = &materials[material];
            let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: ub.as_entire_binding() }];
            for (k, v) in tv.iter().enumerate() {
                entries.push(wgpu::BindGroupEntry {
                    binding: 1 + k as u32,
                    resource: wgpu::BindingResource::TextureView(v),
                });
            }
            entries.push(wgpu::BindGroupEntry { binding: 6, resource: wgpu::BindingResource::Sampler(&sampler) });
            entries.push(wgpu::BindGroupEntry { binding: 7, resource: wgpu::BindingResource::TextureView(&lm_view) });
            entries.push(wgpu::BindGroupEntry { binding: 8, resource: lu.as_entire_binding() });
            let group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&format!("scene mesh {i} material")),
                layout: &material_layout,
                entries: &entries,
            });
            lightmapped += lm.is_some() as usize;
            meshes.push(GpuMesh {
                source: i,
                bounds: m.bounds(),
                double_sided: mats[material].double_sided,
                vertices,
                indices,
                count: m.indices.len() as u32,
                group,
            });
        }
        let irradiance = match env {
            Some(e) => irradiance_coefficients(&e.sh9),
            None => Sh9 { coeffs: [[0.0; 3]; 9] },
        };
        gpu.check("scene upload")?;
        Ok(SceneRenderer {
            meshes,
            lightmapped,
            material_layout,
            frame_layout,
            frame_buffer,
            frame_group,
            ggx_view,
            dfg_view,
            env_sampler,
            shadow_cube,
            shadow_opacity,
            shadow: None,
            shadow_map: None,
            no_shadow_map,
            compare_sampler,
            visibility_output: false,
            local_reflections: false,
            irradiance,
            ggx_mips,
            has_env: env.is_some(),
            background: true,
            triangles,
        })
    }

    /// Shadows every point light with a static local cubemap (Bala & Lopez
    /// Mendez 2016; the lookup of [`mobivis_data::local_cubemap`]): one
    /// corrected fetch per light per pixel, in the forward and the deferred
    /// lighting pass alike, softened by the light's radius. The shadows read
    /// the opacity from an R8 cube (one byte per texel fetched); the colour
    /// goes up as RGBA16F for the reflections ([`Self::set_local_reflections`]).
    pub fn set_local_cubemap(&mut self, gpu: &Gpu, cube: &LocalCubemap) -> Result<(), GpuError> {
        self.shadow_cube = GpuCubemap::upload_rgba(gpu, &cube.colour, &cube.alpha)?;
        self.shadow_opacity = GpuCubemap::upload_r8(gpu, &cube.alpha, "local cubemap opacity")?;
        let (lo, hi, c) = (cube.bbox_min, cube.bbox_max, cube.position);
        self.shadow = Some([
            lo.x,
            lo.y,
            lo.z,
            1.0,
            hi.x,
            hi.y,
            hi.z,
            cube.alpha.size() as f32,
            c.x,
            c.y,
            c.z,
            cube.alpha.mip_count() as f32,
        ]);
        self.rebind_frame(gpu);
        gpu.check("local cubemap upload")
    }

    /// Shadows the first point light with a shadow map of `settings`: a
    /// depth pass from the light over the caster meshes before each frame
    /// (a frustum fitted to their bounding sphere, which the light must be
    /// outside), filtered with PCF or PCSS in the forward and the deferred
    /// lighting pass alike. With a local cubemap set too, the light takes
    /// both shadows: the hybrid of static cubemap and dynamic casters.
    /// `None` takes the shadow map away.
    pub fn set_shadow_map(&mut self, gpu: &Gpu, settings: Option<&ShadowMapSettings>) -> Result<(), GpuError> {
        self.shadow_map = match settings {
            None => None,
            Some(s) => {
                let casters: Vec<usize> =
                    (0..self.meshes.len()).filter(|&k| s.casters.contains(&self.meshes[k].source)).collect();
                let bounds = casters.iter().fold(Aabb::EMPTY, |b, &k| b.union(self.meshes[k].bounds));
                Some(ShadowMap::new(gpu, s, casters, bounds)?)
            }
        };
        self.rebind_frame(gpu);
        gpu.check("shadow map")
    }

    /// Renders, instead of colour, the visibility of the first point light
    /// under its shadows (1 lit, 0 shadowed; 1 where the surface faces away
    /// from it; sRGB-encoded like colour, so with [`ToneMap::None`] and
    /// exposure 1 the pixel decodes to the visibility): to measure shadows.
    pub fn set_visibility_output(&mut self, on: bool) {
        self.visibility_output = on;
    }

    /// Local-corrected reflections (Lopez Mendez 2014) from the local
    /// cubemap ([`Self::set_local_cubemap`], whose colour should then be
    /// radiance: `mobivis_bake::local_cubemap::bake_local_cubemap_lit`): the
    /// specular light of every surface looks up the cube along its
    /// reflected ray corrected with the box, at `roughness × (mips − 1)`,
    /// and sees the environment only through the cube's openings (alpha).
    /// Off by default; without a local cubemap it does nothing.
    pub fn set_local_reflections(&mut self, on: bool) {
        self.local_reflections = on;
    }

    /// Rebuilds the frame group over the current shadow textures.
    fn rebind_frame(&mut self, gpu: &Gpu) {
        let map = self.shadow_map.as_ref().map(|m| &m.view).unwrap_or(&self.no_shadow_map);
        self.frame_group = frame_bind_group(
            gpu,
            &self.frame_layout,
            &self.frame_buffer,
            [&self.ggx_view, &self.dfg_view, &self.shadow_cube.view, map, &self.shadow_opacity.view],
            [&self.env_sampler, &self.compare_sampler],
        );
    }

    /// The shadow map's frustum for `frame` and the light's slot: `None`
    /// without a shadow map, casters or point light; an error where the
    /// light is inside its casters' bounding sphere.
    fn shadow_frustum(&self, frame: &SceneFrame<'_>) -> Result<Option<(LightFrustum, f32, usize)>, GpuError> {
        let (Some(m), Some(p)) = (&self.shadow_map, frame.points.first()) else { return Ok(None) };
        if m.casters.is_empty() || frame.lights.len() >= 4 {
            return Ok(None);
        }
        match light_frustum(p.position, &m.bounds) {
            Some(f) => Ok(Some((f, p.radius, frame.lights.len()))),
            None => Err(GpuError::Unsupported(format!(
                "the shadow map's light at {} is inside its casters' bounding sphere (centre {}, radius {:.3}): one frustum cannot hold them",
                p.position,
                m.bounds.center(),
                m.bounds.size().length() * 0.5
            ))),
        }
    }

    /// Creates the pipelines of `path` (fails with [`GpuError::Unsupported`]
    /// when the tier cannot hold the layout).
    pub fn pipelines(&self, gpu: &Gpu, path: ShadingPath) -> Result<PathPipelines, GpuError> {
        self.pipelines_with(gpu, path, false)
    }

    /// [`Self::pipelines`], with the depth buffer as a transient attachment
    /// (`TextureUsages::TRANSIENT_ATTACHMENT`, cleared and discarded: on a
    /// tiler it never leaves the chip) when `transient`. Deferred layouts
    /// need their R32F linear depth for that (the lighting pass then never
    /// reads the depth buffer).
    pub fn pipelines_with(&self, gpu: &Gpu, path: ShadingPath, transient: bool) -> Result<PathPipelines, GpuError> {
        let attachments = match path {
            ShadingPath::Forward => Vec::new(),
            ShadingPath::Deferred { layout, .. } => super::gbuffer::attachments_in_use(gpu, layout)?,
        };
        if transient && matches!(path, ShadingPath::Deferred { .. }) && depth_from_hw(&attachments) {
            return Err(GpuError::Unsupported(format!(
                "{path}: a transient depth buffer needs the R32F linear depth target, which this GPU cannot render"
            )));
        }
        let dev = &gpu.device;
        gpu.scoped(&format!("scene pipelines ({path})"), || {
            let src = mesh_wgsl(path, &attachments);
            let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("scene mesh shader"),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            let layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("scene mesh pipeline layout"),
                bind_group_layouts: &[Some(&self.frame_layout), Some(&self.material_layout)],
                immediate_size: 0,
            });
            let depth = |compare, write| wgpu::DepthStencilState {
                format: wgpu::TextureFormat::Depth32Float,
                depth_write_enabled: Some(write),
                depth_compare: Some(compare),
                stencil: Default::default(),
                bias: Default::default(),
            };
            let color_targets: Vec<Option<wgpu::ColorTargetState>> = match path {
                ShadingPath::Forward => vec![Some(OffscreenTarget::FORMAT.into())],
                ShadingPath::Deferred { .. } => attachments
                    .iter()
                    .filter(|a| a.format != TargetFormat::Depth32Float)
                    .map(|a| Some(wgpu_format(a.format).into()))
                    .collect(),
            };
            let fs = if path == ShadingPath::Forward { "fs_forward" } else { "fs_store" };
            // Back faces of single-sided materials are culled (index 0); double-sided ones are not (1).
            let label = format!("scene {path} mesh pipeline");
            let first =
                mesh_pipelines(dev, &label, &layout, &module, fs, &color_targets, (wgpu::CompareFunction::Less, true));
            let background = (path == ShadingPath::Forward).then(|| {
                let bl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("scene background layout"),
                    bind_group_layouts: &[Some(&self.frame_layout)],
                    immediate_size: 0,
                });
                dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                    label: Some("scene background pipeline"),
                    layout: Some(&bl),
                    vertex: wgpu::VertexState {
                        module: &module,
                        entry_point: Some("vs_fullscreen"),
                        compilation_options: Default::default(),
                        buffers: &[],
                    },
                    primitive: wgpu::PrimitiveState::default(),
                    depth_stencil: Some(depth(wgpu::CompareFunction::Always, false)),
                    multisample: Default::default(),
                    fragment: Some(wgpu::FragmentState {
                        module: &module,
                        entry_point: Some("fs_background"),
                        compilation_options: Default::default(),
                        targets: &[Some(OffscreenTarget::FORMAT.into())],
                    }),
                    multiview_mask: None,
                    cache: None,
                })
            });
            let lighting = match path {
                ShadingPath::Forward => None,
                ShadingPath::Deferred { layout: gl, normals } => {
                    let src = lighting_wgsl(gl, normals, &attachments);
                    let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                        label: Some("scene lighting shader"),
                        source: wgpu::ShaderSource::Wgsl(src.into()),
                    });
                    let reads = attachments
                        .iter()
                        .filter(|a| a.format != TargetFormat::Depth32Float && a.name != "depth")
                        .count();
                    let mut entries: Vec<wgpu::BindGroupLayoutEntry> = (0..reads as u32)
                        .map(|b| entry(b, wgpu::ShaderStages::FRAGMENT, tex_ty(wgpu::TextureViewDimension::D2, false)))
                        .collect();
                    entries.push(entry(
                        reads as u32,
                        wgpu::ShaderStages::FRAGMENT,
                        tex_ty(wgpu::TextureViewDimension::D2, false),
                    ));
                    let gbl = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                        label: Some("scene gbuffer layout"),
                        entries: &entries,
                    });
                    let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                        label: Some("scene lighting layout"),
                        bind_group_layouts: &[Some(&self.frame_layout), Some(&gbl)],
                        immediate_size: 0,
                    });
                    let out = if gl == GBufferLayout::Fat {
                        wgpu::TextureFormat::Rgba16Float
                    } else {
                        OffscreenTarget::FORMAT
                    };
                    let p = crate::fullscreen::fullscreen_pipeline(
                        dev,
                        "scene lighting pipeline",
                        &pl,
                        &module,
                        "fs_lighting",
                        &[out],
                    );
                    Some((p, gbl))
                }
            };
            let tonemap = matches!(path, ShadingPath::Deferred { layout: GBufferLayout::Fat, .. }).then(|| {
                let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some("scene tonemap shader"),
                    source: wgpu::ShaderSource::Wgsl(tonemap_wgsl().into()),
                });
                let tbl = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                    label: Some("scene tonemap layout"),
                    entries: &[entry(0, wgpu::ShaderStages::FRAGMENT, tex_ty(wgpu::TextureViewDimension::D2, false))],
                });
                let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("scene tonemap pipeline layout"),
                    bind_group_layouts: &[Some(&self.frame_layout), Some(&tbl)],
                    immediate_size: 0,
                });
                let p = crate::fullscreen::fullscreen_pipeline(
                    dev,
                    "scene tonemap pipeline",
                    &pl,
                    &module,
                    "fs_tonemap",
                    &[OffscreenTarget::FORMAT],
                );
                (p, tbl)
            });
            PathPipelines {
                path,
                first,
                background,
                lighting,
                tonemap,
                attachments: attachments.clone(),
                transient,
                targets: std::sync::Mutex::new(None),
            }
        })
    }

    /// Measures what a frame of `w × h` from `view` covers: a counting
    /// pass draws every mesh adding one per fragment into a float target,
    /// once with the depth test (fragments written, in draw order) and once
    /// without (fragments rasterized). Alpha-mask cut-outs count as drawn.
    pub fn coverage(&self, gpu: &Gpu, view: &SceneView, w: u32, h: u32) -> Result<super::Coverage, GpuError> {
        let frame = SceneFrame { view: *view, lights: &[], points: &[], tonemap: ToneMap::None, exposure: 1.0 };
        self.write_frame(gpu, &frame, w, h);
        let dev = &gpu.device;
        let fmt = wgpu::TextureFormat::Rgba16Float;
        let module = gpu.scoped("scene coverage shader", || {
            dev.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("scene coverage shader"),
                source: wgpu::ShaderSource::Wgsl(mesh_wgsl(ShadingPath::Forward, &[]).into()),
            })
        })?;
        let layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene coverage layout"),
            bind_group_layouts: &[Some(&self.frame_layout), Some(&self.material_layout)],
            immediate_size: 0,
        });
        let count = |compare: wgpu::CompareFunction, write: bool| -> Result<(u64, u64), GpuError> {
            let counts = gpu.scoped("scene coverage pass", || -> Result<wgpu::Texture, GpuError> {
                let add = wgpu::BlendComponent {
                    src_factor: wgpu::BlendFactor::One,
                    dst_factor: wgpu::BlendFactor::One,
                    operation: wgpu::BlendOperation::Add,
                };
                let targets = [Some(wgpu::ColorTargetState {
                    format: fmt,
                    blend: Some(wgpu::BlendState { color: add, alpha: add }),
                    write_mask: wgpu::ColorWrites::ALL,
                })];
                let pipeline = mesh_pipelines(
                    dev,
                    "scene coverage pipeline",
                    &layout,
                    &module,
                    "fs_count",
                    &targets,
                    (compare, write),
                );
                let target = target_2d(gpu, "scene coverage counts", w, h, fmt, wgpu::TextureUsages::COPY_SRC)?;
                let tv = target.create_view(&Default::default());
                let depth = depth_texture(gpu, w, h, false, false)?;
                let dv = depth.create_view(&Default::default());
                let mut enc =
                    dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("scene coverage") });
                {
                    let depth = Some(depth_attachment(&dv, wgpu::StoreOp::Discard));
                    let mut pass = begin_pass(&mut enc, "scene coverage pass", &[clear_to(&tv)], depth);
                    self.draw_meshes(&mut pass, &pipeline);
                }
                gpu.queue.submit([enc.finish()]);
                Ok(target)
            })??;
            let bytes = mobivis_gpu::read_texture_region(gpu, &counts, 0, 0, w, h, 8)?;
            let (mut covered, mut total) = (0u64, 0u64);
            for c in bytes.chunks_exact(8) {
                let n = half::f16::from_le_bytes([c[0], c[1]]).to_f32().round() as u64;
                covered += (n > 0) as u64;
                total += n;
            }
            Ok((covered, total))
        };
        let (covered, fragments) = count(wgpu::CompareFunction::Less, true)?;
        let (_, rasterized) = count(wgpu::CompareFunction::Always, false)?;
        Ok(super::Coverage { width: w, height: h, covered, fragments, rasterized })
    }

    /// The bounds of every mesh drawn.
    pub(crate) fn bounds(&self) -> Aabb {
        self.meshes.iter().fold(Aabb::EMPTY, |b, m| b.union(m.bounds))
    }

    pub(crate) fn write_frame(&self, gpu: &Gpu, frame: &SceneFrame<'_>, w: u32, h: u32) {
        self.write_frame_with(gpu, frame, w, h, self.shadow_frustum(frame).ok().flatten());
    }

    /// [`Self::write_frame`] with the shadow map's frustum already found.
    fn write_frame_with(
        &self,
        gpu: &Gpu,
        frame: &SceneFrame<'_>,
        w: u32,
        h: u32,
        light: Option<(LightFrustum, f32, usize)>,
    ) {
        let SceneFrame { view, lights, points, tonemap, exposure } = *frame;
        let aspect = w as f32 / h as f32;
        let proj = view.projection(aspect);
        let v = view.view_matrix();
        let mut u: Vec<f32> = Vec::with_capacity(FRAME_BYTES / 4);
        for m in [proj * v, v, v.inverse(), proj.inverse()] {
            u.extend(m.to_cols_array());
        }
        u.extend([view.eye.x, view.eye.y, view.eye.z, exposure]);
        u.extend([w as f32, h as f32, (view.fov_y_deg.to_radians() * 0.5).tan(), aspect]);
        let tm = match tonemap {
            ToneMap::Aces => 0.0,
            ToneMap::Neutral => 1.0,
            ToneMap::None => 2.0,
        };
        u.extend([self.ggx_mips as f32, tm, self.has_env as u32 as f32, (!self.background) as u32 as f32]);
        for c in &self.irradiance.coeffs {
            u.extend([c[0], c[1], c[2], 0.0]);
        }
        let slots: Vec<([f32; 4], Vec3, f32)> = lights
            .iter()
            .map(|l| {
                let d = l.direction.normalize_or_zero();
                ([d.x, d.y, d.z, 0.0], l.color)
            })
            .map(|(d, c)| (d, c, 0.0))
            .chain(points.iter().map(|p| ([p.position.x, p.position.y, p.position.z, 1.0], p.intensity, p.radius)))
            .chain(std::iter::repeat(([0.0; 4], Vec3::ZERO, 0.0)))
            .take(4)
            .collect();
        for (d, _, _) in &slots {
            u.extend(d);
        }
        for (_, c, r) in &slots {
            u.extend([c.x, c.y, c.z, *r]);
        }
        u.extend(self.shadow.unwrap_or([0.0; 12]));
        match (&self.shadow_map, light) {
            (Some(m), Some((f, radius, _))) => u.extend(m.words(&f, radius)),
            _ => u.extend([0.0; 24]),
        }
        let first_point = if points.is_empty() || lights.len() >= 4 { -1.0 } else { lights.len() as f32 };
        u.extend([first_point, self.visibility_output as u32 as f32, self.local_reflections as u32 as f32, 0.0]);
        gpu.queue.write_buffer(&self.frame_buffer, 0, bytemuck::cast_slice(&u));
    }

    /// Draws every mesh with `pipelines[0]` (back faces culled) or, for
    /// double-sided materials, `pipelines[1]`.
    pub(crate) fn draw_meshes<'a>(&'a self, pass: &mut wgpu::RenderPass<'a>, pipelines: &'a [wgpu::RenderPipeline; 2]) {
        pass.set_bind_group(0, &self.frame_group, &[]);
        let mut current = usize::MAX;
        for m in &self.meshes {
            let k = m.double_sided as usize;
            if k != current {
                pass.set_pipeline(&pipelines[k]);
                current = k;
            }
            pass.set_bind_group(1, &m.group, &[]);
            pass.set_vertex_buffer(0, m.vertices.slice(..));
            pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..m.count, 0, 0..1);
        }
    }

    /// Binds and draws uploaded mesh `k`'s vertices only (the shadow map's pass).
    fn draw_mesh_geometry(&self, pass: &mut wgpu::RenderPass<'_>, k: usize) {
        let m = &self.meshes[k];
        pass.set_vertex_buffer(0, m.vertices.slice(..));
        pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..m.count, 0, 0..1);
    }

    /// Renders one frame of `w × h` along `pipes`' path and returns its RGBA8 pixels (sRGB encoded).
    pub fn render(
        &self,
        gpu: &Gpu,
        pipes: &PathPipelines,
        frame: &SceneFrame<'_>,
        w: u32,
        h: u32,
    ) -> Result<Vec<u8>, GpuError> {
        let target = OffscreenTarget::new(gpu, w, h, "scene frame")?;
        self.render_into(gpu, pipes, frame, &target)?;
        target.read(gpu)
    }

    /// The frame-size resources of `pipes`' path at `w × h`: the G-buffer,
    /// the depth buffer, `fat`'s light buffer and the bind groups that read
    /// them. Made once per size and kept in `pipes`, so frames after the
    /// first allocate nothing.
    fn frame_targets(&self, gpu: &Gpu, pipes: &PathPipelines, w: u32, h: u32) -> Result<FrameTargets, GpuError> {
        let dev = &gpu.device;
        let view_of = |t: wgpu::Texture| {
            let v = t.create_view(&Default::default());
            (t, v)
        };
        let ShadingPath::Deferred { layout, normals } = pipes.path else {
            let depth = view_of(depth_texture(gpu, w, h, false, pipes.transient)?);
            return Ok(FrameTargets {
                width: w,
                height: h,
                gbuf: None,
                depth: Some(depth),
                hdr: None,
                groups: Vec::new(),
            });
        };
        let gbuf = GBuffer::new(gpu, layout, normals, w, h)?;
        // fat has its own depth attachment; the compact layouts get a depth
        // buffer that is read back only when there is no R32F target.
        let hw_read = depth_from_hw(&pipes.attachments);
        let has_own = gbuf.targets.iter().any(|(a, _, _)| a.format == TargetFormat::Depth32Float);
        let depth = if has_own { None } else { Some(view_of(depth_texture(gpu, w, h, hw_read, pipes.transient)?)) };
        let hdr = match pipes.tonemap {
            Some(_) => Some(view_of(target_2d(
                gpu,
                "scene hdr light buffer",
                w,
                h,
                wgpu::TextureFormat::Rgba16Float,
                wgpu::TextureUsages::TEXTURE_BINDING,
            )?)),
            None => None,
        };
        let mut t = FrameTargets { width: w, height: h, gbuf: Some(gbuf), depth, hdr, groups: Vec::new() };
        let group = |label: &str, layout: &wgpu::BindGroupLayout, views: &[&wgpu::TextureView]| {
            let entries: Vec<wgpu::BindGroupEntry> = views
                .iter()
                .enumerate()
                .map(|(i, v)| wgpu::BindGroupEntry {
                    binding: i as u32,
                    resource: wgpu::BindingResource::TextureView(v),
                })
                .collect();
            dev.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout, entries: &entries })
        };
        let (_, gbl) = pipes.lighting.as_ref().expect("deferred pipelines have a lighting pass");
        let gbuf = t.gbuf.as_ref().expect("made above");
        let mut views: Vec<&wgpu::TextureView> = gbuf
            .targets
            .iter()
            .filter(|(a, _, _)| a.format != TargetFormat::Depth32Float && a.name != "depth")
            .map(|t| &t.2)
            .collect();
        let dv = t.depth_view();
        let depth_target = gbuf.targets.iter().find(|(a, _, _)| a.name == "depth").map(|t| &t.2).unwrap_or(dv);
        views.push(if hw_read { dv } else { depth_target });
        let mut groups = vec![group("scene gbuffer group", gbl, &views)];
        if let (Some((_, tbl)), Some((_, hv))) = (&pipes.tonemap, &t.hdr) {
            groups.push(group("scene tonemap group", tbl, &[hv]));
        }
        t.groups = groups;
        Ok(t)
    }

    /// Renders one frame into `target` (no readback; for benchmarks).
    pub fn render_into(
        &self,
        gpu: &Gpu,
        pipes: &PathPipelines,
        frame: &SceneFrame<'_>,
        target: &OffscreenTarget,
    ) -> Result<(), GpuError> {
        self.record_frame(gpu, pipes, frame, target, None)
    }

    /// [`Self::render_into`], waiting for the GPU: the GPU time of each pass
    /// (`shadow map pass`, `scene geometry pass`, `scene lighting pass`, …
    /// in the order they ran; `gpu_ms` is `None` where the adapter has no
    /// timestamps).
    pub fn render_timed(
        &self,
        gpu: &Gpu,
        pipes: &PathPipelines,
        frame: &SceneFrame<'_>,
        target: &OffscreenTarget,
    ) -> Result<Vec<mobivis_gpu::PassTime>, GpuError> {
        let mut timer = mobivis_gpu::GpuTimer::new(gpu, 4);
        self.record_frame(gpu, pipes, frame, target, Some(&mut timer))?;
        gpu.wait()?;
        timer.read(gpu)
    }

    fn record_frame(
        &self,
        gpu: &Gpu,
        pipes: &PathPipelines,
        frame: &SceneFrame<'_>,
        target: &OffscreenTarget,
        mut timer: Option<&mut mobivis_gpu::GpuTimer>,
    ) -> Result<(), GpuError> {
        let (w, h) = (target.width, target.height);
        let light = self.shadow_frustum(frame)?;
        self.write_frame_with(gpu, frame, w, h, light);
        let mut cache = pipes.targets.lock().unwrap_or_else(|e| e.into_inner());
        if cache.as_ref().is_none_or(|t| (t.width, t.height) != (w, h)) {
            *cache = Some(self.frame_targets(gpu, pipes, w, h)?);
        }
        let t = cache.as_ref().expect("made above");
        let dev = &gpu.device;
        gpu.scoped("scene frame", || {
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("scene frame") });
            if let (Some(m), Some((f, _, _))) = (&self.shadow_map, &light) {
                let ts = timer.as_mut().and_then(|t| t.pass("shadow map pass"));
                m.record(gpu, &mut enc, f, ts, |pass, k| self.draw_mesh_geometry(pass, k));
            }
            match pipes.path {
                ShadingPath::Forward => {
                    let depth = Some(depth_attachment(t.depth_view(), wgpu::StoreOp::Discard));
                    let ts = timer.as_mut().and_then(|t| t.pass("scene forward pass"));
                    let colors = [clear_to(&target.view)];
                    let mut pass = begin_timed_pass(&mut enc, "scene forward pass", &colors, depth, ts);
                    if let Some(bg) = &pipes.background {
                        pass.set_pipeline(bg);
                        pass.set_bind_group(0, &self.frame_group, &[]);
                        pass.draw(0..3, 0..1);
                    }
                    self.draw_meshes(&mut pass, &pipes.first);
                }
                ShadingPath::Deferred { .. } => {
                    let gbuf = t.gbuf.as_ref().expect("deferred targets have a G-buffer");
                    {
                        let colors: Vec<_> = gbuf.color_views().map(clear_to).collect();
                        let store = if depth_from_hw(&pipes.attachments) {
                            wgpu::StoreOp::Store
                        } else {
                            wgpu::StoreOp::Discard
                        };
                        let depth = Some(depth_attachment(t.depth_view(), store));
                        let ts = timer.as_mut().and_then(|t| t.pass("scene geometry pass"));
                        let mut pass = begin_timed_pass(&mut enc, "scene geometry pass", &colors, depth, ts);
                        self.draw_meshes(&mut pass, &pipes.first);
                    }
                    let (lp, _) = pipes.lighting.as_ref().expect("deferred pipelines have a lighting pass");
                    // fat: into an RGBA16F light buffer, tone mapped by a pass of its own.
                    let out = t.hdr.as_ref().map(|h| &h.1).unwrap_or(&target.view);
                    let ts = timer.as_mut().and_then(|t| t.pass("scene lighting pass"));
                    let groups = [&self.frame_group, &t.groups[0]];
                    fullscreen_timed(&mut enc, "scene lighting pass", out, lp, &groups, ts);
                    if let Some((tp, _)) = &pipes.tonemap {
                        let ts = timer.as_mut().and_then(|t| t.pass("scene tonemap pass"));
                        let groups = [&self.frame_group, &t.groups[1]];
                        fullscreen_timed(&mut enc, "scene tonemap pass", &target.view, tp, &groups, ts);
                    }
                }
            }
            if let Some(t) = timer.as_mut() {
                t.resolve(&mut enc);
            }
            gpu.queue.submit([enc.finish()]);
        })?;
        gpu.check("scene frame")
    }
}

/// The frame-size resources of a path (see [`SceneRenderer::frame_targets`]).
struct FrameTargets {
    width: u32,
    height: u32,
    gbuf: Option<GBuffer>,
    /// The depth buffer, where the layout has no depth attachment of its own.
    depth: Option<(wgpu::Texture, wgpu::TextureView)>,
    /// `fat`'s RGBA16F light buffer.
    hdr: Option<(wgpu::Texture, wgpu::TextureView)>,
    /// The lighting pass's G-buffer group, then `fat`'s tone-map group.
    groups: Vec<wgpu::BindGroup>,
}

impl FrameTargets {
    /// The view the depth test renders into: `fat`'s own attachment or the depth buffer.
    fn depth_view(&self) -> &wgpu::TextureView {
        let own = self
            .gbuf
            .as_ref()
            .and_then(|g| g.targets.iter().find(|(a, _, _)| a.format == TargetFormat::Depth32Float))
            .map(|t| &t.2);
        own.or(self.depth.as_ref().map(|d| &d.1)).expect("a depth view")
    }
}

pub(crate) fn depth_texture(
    gpu: &Gpu,
    w: u32,
    h: u32,
    sampled: bool,
    transient: bool,
) -> Result<wgpu::Texture, GpuError> {
    let usage = if sampled {
        wgpu::TextureUsages::TEXTURE_BINDING
    } else if transient {
        wgpu::TextureUsages::TRANSIENT_ATTACHMENT
    } else {
        wgpu::TextureUsages::empty()
    };
    target_2d(gpu, "scene depth buffer", w, h, wgpu::TextureFormat::Depth32Float, usage)
}

pub(crate) fn depth_attachment(
    view: &wgpu::TextureView,
    store: wgpu::StoreOp,
) -> wgpu::RenderPassDepthStencilAttachment<'_> {
    wgpu::RenderPassDepthStencilAttachment {
        view,
        depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store }),
        stencil_ops: None,
    }
}

/// Radiance SH9 → irradiance coefficients (band factors π, 2π/3, π/4).
fn irradiance_coefficients(sh: &Sh9) -> Sh9 {
    let bands = [0usize, 1, 1, 1, 2, 2, 2, 2, 2];
    let a = [std::f32::consts::PI, 2.0 * std::f32::consts::PI / 3.0, std::f32::consts::PI / 4.0];
    let mut out = *sh;
    for (i, c) in out.coeffs.iter_mut().enumerate() {
        for v in c.iter_mut() {
            *v *= a[bands[i]];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::validate_wgsl as validate;

    #[test]
    fn every_scene_shader_permutation_validates_with_naga() {
        validate(&mesh_wgsl(ShadingPath::Forward, &[]), "forward");
        for layout in GBufferLayout::ALL {
            for normals in [NormalEncoding::Rgb, NormalEncoding::Oct] {
                let full = layout.attachments().to_vec();
                let no_depth: Vec<Attachment> = full.iter().copied().filter(|a| a.name != "depth").collect();
                for list in [full, no_depth] {
                    let path = ShadingPath::Deferred { layout, normals };
                    validate(&mesh_wgsl(path, &list), &format!("{path} geometry"));
                    validate(&lighting_wgsl(layout, normals, &list), &format!("{path} lighting"));
                    validate(&tonemap_wgsl(), "tonemap");
                }
            }
        }
    }
}
