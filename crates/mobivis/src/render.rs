//! `mobivis render volume`.

use std::path::{Path, PathBuf};

use anyhow::Result;
use mobivis_data::bricks::BrickGrid;
use mobivis_data::gpu_volume::{Compress, SliceCodec, TexelFormat, VolumeAsset, VolumeCodec, VolumeRequest};
use mobivis_data::raycast::ShadowGrid;
use mobivis_data::{RaycastSettings, Volume};
use mobivis_gpu::{Gpu, OffscreenTarget};
use mobivis_io::{RawParams, ReadOptions};
use mobivis_render::frame::FrameStats;
use mobivis_render::volume::VolumePath;
use mobivis_render::volume::{FrameInputs, ShadowTexture, brick_grid};
use mobivis_render::volume::{SliceRenderer, SliceVolume};
use mobivis_render::{VolumeRaycaster, VolumeTexture, count_samples, render_volume_frame};

use crate::errors::bad;
use crate::view::{Geometry, ViewArgs, parse_list, prepare};

/// Where a volume comes from.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct InputArgs {
    /// Volume file or DICOM folder.
    pub(crate) input: PathBuf,
    /// Raw files: voxels along x,y,z.
    #[arg(long, value_name = "X,Y,Z")]
    pub(crate) raw_dims: Option<String>,
    /// Raw files: voxel type u8, i8, u16, i16 or f32.
    #[arg(long, value_name = "TYPE")]
    pub(crate) raw_type: Option<String>,
    /// Raw files: spacing x,y,z in mm (default 1,1,1).
    #[arg(long, value_name = "X,Y,Z")]
    pub(crate) raw_spacing: Option<String>,
    /// Raw files: bytes to skip at the start.
    #[arg(long, default_value_t = 0)]
    pub(crate) raw_offset: u64,
    /// Raw files: samples are big-endian.
    #[arg(long)]
    pub(crate) raw_big_endian: bool,
    /// Refuse volumes whose voxels need more than this many MiB.
    #[arg(long, default_value_t = 4096)]
    pub(crate) max_memory_mb: u64,
}

/// Loads the input: a volume, or a baked `.mvol` asset with its voxels
/// decoded on the CPU (for the view, the CPU reference and adapters that
/// cannot sample the baked layout).
pub(crate) fn load_input(a: &InputArgs) -> Result<(Volume, Option<VolumeAsset>)> {
    if !mobivis_io::is_mvol(&a.input) {
        return Ok((load(a)?, None));
    }
    if a.raw_dims.is_some() || a.raw_type.is_some() {
        return Err(bad(format!("{}: a baked volume needs no --raw-* options", a.input.display())));
    }
    let (asset, source) = mobivis_io::read_mvol(&a.input)?;
    let codec = match asset.plan.format {
        TexelFormat::Block(c) => codecs(c),
        _ => None,
    };
    let vol = asset.decode(codec.as_deref()).map_err(|e| bad(format!("{}: {e}", a.input.display())))?;
    let [x, y, z] = source.dims;
    println!(
        "baked from {} ({x}×{y}×{z} {}): {} — {}",
        source.name,
        source.voxel_type,
        asset.plan.format.name(),
        asset.plan.choice
    );
    Ok((vol, Some(asset)))
}

/// Loads the volume the input options name.
pub(crate) fn load(a: &InputArgs) -> Result<Volume> {
    let raw = match (&a.raw_dims, &a.raw_type) {
        (Some(d), Some(t)) => {
            let dims = parse_list("--raw-dims", d, 3, 3)?;
            if dims.iter().any(|&v| v < 1.0 || v.fract() != 0.0 || v > 1e6) {
                return Err(bad(format!("--raw-dims '{d}': expected three positive integers")));
            }
            let spacing = match &a.raw_spacing {
                Some(s) => parse_list("--raw-spacing", s, 3, 3)?,
                None => vec![1.0; 3],
            };
            if spacing.iter().any(|&v| v <= 0.0) {
                return Err(bad("--raw-spacing: spacings must be positive"));
            }
            Some(RawParams {
                dims: [dims[0] as u32, dims[1] as u32, dims[2] as u32],
                voxel: t.parse().map_err(|e: String| bad(format!("--raw-type: {e}")))?,
                spacing: [spacing[0], spacing[1], spacing[2]],
                offset: a.raw_offset,
                big_endian: a.raw_big_endian,
            })
        }
        (None, None) => {
            if mobivis_io::Format::detect(&a.input) == Some(mobivis_io::Format::Raw) {
                return Err(bad(format!(
                    "{}: a raw file needs its layout: --raw-dims X,Y,Z --raw-type u8|i8|u16|i16|f32 [--raw-spacing X,Y,Z]",
                    a.input.display()
                )));
            }
            None
        }
        _ => return Err(bad("raw input needs both --raw-dims X,Y,Z and --raw-type TYPE")),
    };
    let opts = ReadOptions { max_bytes: a.max_memory_mb.saturating_mul(1 << 20), raw };
    Ok(mobivis_io::read_volume(&a.input, &opts)?)
}

/// Options of `mobivis render volume`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct RenderVolumeArgs {
    #[command(flatten)]
    pub(crate) input: InputArgs,
    #[command(flatten)]
    pub(crate) view: ViewArgs,
    /// Output PNG.
    #[arg(short, long, value_name = "OUT.png")]
    pub(crate) output: PathBuf,
    /// Render with the CPU reference ray caster instead of the GPU.
    #[arg(long)]
    pub(crate) cpu: bool,
    #[command(flatten)]
    pub(crate) gpu: VolumeGpuArgs,
    /// Sample every step: no empty-space skipping (composite and iso skip bricks the transfer function makes
    /// transparent, or below the iso value; the image is the same).
    #[arg(long)]
    pub(crate) no_skip: bool,
    /// Save the transfer function used (after --tf-wl and --colormap) as a TF file `--tf` reads back.
    #[arg(long, value_name = "FILE.json")]
    pub(crate) save_tf: Option<PathBuf>,
    /// Volume shadows (composite with a shading transfer function): the transmittance toward a light, baked on the
    /// CPU by one sweep of light propagation, dims the diffuse and specular light of each sample; the light comes
    /// from above the camera's left shoulder unless --light gives it.
    #[arg(long)]
    pub(crate) shadows: bool,
    /// Direction toward the shadows' light X,Y,Z in the volume's voxel axes (implies --shadows).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub(crate) light: Option<String>,
    /// The shadow grid holds every N-th voxel per axis.
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub(crate) shadow_factor: u32,
}

/// The direction toward the shadows' light: `--light X,Y,Z` (volume axes),
/// else above the camera's left shoulder; `None` without shadows. Checked
/// before the GPU is touched.
fn shadow_light(a: &RenderVolumeArgs, s: &RaycastSettings) -> Result<Option<glam::Vec3>> {
    if !a.shadows && a.light.is_none() {
        return Ok(None);
    }
    if s.mode != mobivis_data::RenderMode::Composite || !s.tf.shade {
        return Err(bad("--shadows: shadows light composite with a shading transfer function (\"shade\": true)"));
    }
    if a.shadow_factor == 0 || a.shadow_factor > 16 {
        return Err(bad(format!("--shadow-factor {}: use 1 to 16", a.shadow_factor)));
    }
    let Some(text) = &a.light else {
        let rp = s.camera.ray_params(s.width, s.height);
        let (r, u) = (rp.right.normalize_or_zero(), rp.up.normalize_or_zero());
        return Ok(Some((u * 0.6 - r * 0.4 - rp.forward * 0.7).normalize()));
    };
    let v: Vec<f32> = text
        .split(',')
        .map(|t| t.trim().parse::<f32>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| bad(format!("--light '{text}': give three numbers X,Y,Z")))?;
    match v[..] {
        [x, y, z] if [x, y, z].iter().all(|c| c.is_finite()) && (x, y, z) != (0.0, 0.0, 0.0) => {
            Ok(Some(glam::Vec3::new(x, y, z).normalize()))
        }
        _ => Err(bad(format!("--light '{text}': give three finite numbers X,Y,Z, not all zero"))),
    }
}

/// Bakes the shadow grid toward `light` (timed, printed).
fn bake_shadows(vol: &Volume, s: &RaycastSettings, range: (f32, f32), light: glam::Vec3, factor: u32) -> ShadowGrid {
    let t = std::time::Instant::now();
    let g = mobivis_bake::shadow::shadow_grid(vol, s, range, light, factor);
    let [x, y, z] = g.dims;
    println!(
        "shadows: {x}×{y}×{z} grid toward ({:.2}, {:.2}, {:.2}) baked in {:.1} ms",
        light.x,
        light.y,
        light.z,
        t.elapsed().as_secs_f64() * 1e3
    );
    g
}

/// How a volume goes on the GPU.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct VolumeGpuArgs {
    /// Texture layout and renderer: auto (ray casting a 3D texture where it holds the volume, else a mosaic of 2D
    /// slices), 3d, mosaic, slices2d (2D axis-aligned slice stacks, three mosaics) or slices3d (view-aligned slices
    /// through a 3D texture or mosaic); the slice paths render composite, mip and minip.
    #[arg(long, default_value = "auto")]
    pub(crate) path: String,
    /// Block compression of the slices: auto (only when full precision and 8 bits are over the budget), none, bc4,
    /// bc1 (Vulkan), etc2, eac, astc4x4, astc6x6, astc8x8 (GL backend; the mobile formats).
    #[arg(long, default_value = "auto", value_name = "FORMAT")]
    pub(crate) compress: String,
    /// GPU memory budget for the volume texture in MB (default: 2048, 256 under MOBIVIS_TIER=mobile, 128 under
    /// minimal); over it the volume is stored with fewer bits, compressed or downsampled, and a note says so.
    #[arg(long, value_name = "MB")]
    pub(crate) gpu_memory: Option<u64>,
    /// Pack four consecutive slices into the RGBA channels of each mosaic tile (8 bits each; a quarter of the tiles,
    /// one fetch for both slices of most samples).
    #[arg(long)]
    pub(crate) pack_slices: bool,
}

impl VolumeGpuArgs {
    /// The renderer `--path` names.
    pub(crate) fn renderer(&self) -> Result<Renderer> {
        Ok(parse_path(&self.path)?.1)
    }

    /// The request these options make (checked before the GPU is opened).
    pub(crate) fn request(&self) -> Result<VolumeRequest> {
        let (path, renderer) = parse_path(&self.path)?;
        if renderer == Renderer::Slices2d && self.pack_slices {
            return Err(bad("--pack-slices: the 2D slice stacks keep one slice per tile"));
        }
        let compress: Compress = self.compress.parse().map_err(|e: String| bad(format!("--compress: {e}")))?;
        let budget = match self.gpu_memory {
            Some(0) => return Err(bad("--gpu-memory must be at least 1 MB")),
            Some(mb) if mb > 1 << 24 => return Err(bad("--gpu-memory: at most 16777216 MB")),
            Some(mb) => Some(mb << 20),
            None => None,
        };
        Ok(VolumeRequest { path, compress, budget, pack: self.pack_slices })
    }
}

/// Parses `--path`: a texture layout for the ray caster, or a slice renderer.
pub(crate) fn parse_path(s: &str) -> Result<(VolumePath, Renderer)> {
    match s.trim().to_ascii_lowercase().as_str() {
        "slices2d" => Ok((VolumePath::Mosaic, Renderer::Slices2d)),
        "slices3d" => Ok((VolumePath::Auto, Renderer::Slices3d)),
        other => other
            .parse()
            .map(|p| (p, Renderer::Raycast))
            .map_err(|e: String| bad(format!("--path: {e}, slices2d or slices3d"))),
    }
}

/// The encoder of a block format (etcpak or astcenc, behind our trait).
pub(crate) fn codecs(c: VolumeCodec) -> Option<Box<dyn SliceCodec>> {
    Some(mobivis_bake::compress::slice_codec(c))
}

/// A one-line description of a volume.
pub(crate) fn describe(name: &str, v: &Volume) -> String {
    let [x, y, z] = v.dims();
    let s = v.spacing();
    let (lo, hi) = v.range();
    format!("{name}: {x}×{y}×{z} {}, spacing {:.3}×{:.3}×{:.3} mm, values {lo}…{hi}", v.voxel_type(), s.x, s.y, s.z)
}

/// Which renderer draws the volume.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Renderer {
    /// The ray caster (3D texture or mosaic).
    Raycast,
    /// 2D axis-aligned slice stacks (three mosaics).
    Slices2d,
    /// 3D view-aligned slices through one texture.
    Slices3d,
}

/// A GPU ready to render one volume.
pub(crate) struct GpuVolume {
    pub(crate) caster: VolumeRaycaster,
    kind: Kind,
    /// The brick grid of empty-space skipping (built on first use).
    grid: std::sync::OnceLock<BrickGrid>,
    /// The renderer and texture layout taken and why.
    pub(crate) choice: String,
}

enum Kind {
    Ray(Box<VolumeTexture>),
    Slices(SliceRenderer, SliceVolume),
}

impl GpuVolume {
    /// Uploads `asset` where given and the adapter samples it, else plans
    /// `vol` for `req` (with a note when a baked asset had to be re-planned);
    /// the slice renderers take `vol` as planned for them.
    pub(crate) fn new(
        gpu: &Gpu,
        vol: &Volume,
        req: &VolumeRequest,
        renderer: Renderer,
        asset: Option<&VolumeAsset>,
    ) -> Result<Self> {
        let caster = VolumeRaycaster::new(gpu)?;
        let upload = |req: &VolumeRequest| -> Result<VolumeTexture> {
            Ok(match asset {
                Some(a) => VolumeTexture::from_asset_or_replan(gpu, a, vol, req, &codecs)?,
                None => VolumeTexture::upload_with(gpu, vol, req, &codecs)?,
            })
        };
        let (kind, choice) = match renderer {
            Renderer::Raycast => {
                let t = upload(req)?;
                let c = t.choice.clone();
                (Kind::Ray(Box::new(t)), c)
            }
            Renderer::Slices3d => {
                let t = upload(req)?;
                let c = format!("slices3d: view-aligned planes through {}", t.choice);
                (Kind::Slices(SliceRenderer::new(gpu)?, SliceVolume::ViewAligned(Box::new(t))), c)
            }
            Renderer::Slices2d => {
                if asset.is_some() {
                    return Err(bad("2D slice stacks are built from the source volume, not a baked asset"));
                }
                // Three mosaics share the budget.
                let budget = req.budget.unwrap_or(mobivis_render::volume::default_budget(gpu.tier())) / 3;
                let each = VolumeRequest { path: VolumePath::Mosaic, budget: Some(budget.max(1)), ..*req };
                let stacks = SliceVolume::stacks(vol, |v| VolumeTexture::upload_with(gpu, v, &each, &codecs))?;
                let c = format!(
                    "slices2d: three axis-aligned stacks (3× the memory, {:.1} MB) of {}",
                    stacks.gpu_bytes() as f64 / 1e6,
                    stacks.main().choice
                );
                (Kind::Slices(SliceRenderer::new(gpu)?, stacks), c)
            }
        };
        Ok(GpuVolume { caster, kind, choice, grid: std::sync::OnceLock::new() })
    }

    /// The texture holding the volume as loaded (for slice stacks, the z stack).
    pub(crate) fn texture(&self) -> &VolumeTexture {
        match &self.kind {
            Kind::Ray(t) => t.as_ref(),
            Kind::Slices(_, v) => v.main(),
        }
    }

    /// Bytes on the GPU.
    pub(crate) fn gpu_bytes(&self) -> u64 {
        match &self.kind {
            Kind::Ray(t) => t.gpu_bytes(),
            Kind::Slices(_, v) => v.gpu_bytes(),
        }
    }

    pub(crate) fn geometry(&self) -> Geometry {
        let t = self.texture();
        Geometry { dims: t.dims, extent: t.extent, spacing: t.spacing }
    }

    /// Draws one frame into `target` (`lut` from [`Self::lut`], used by the ray caster).
    pub(crate) fn frame(
        &self,
        gpu: &Gpu,
        inputs: &FrameInputs,
        s: &RaycastSettings,
        target: &OffscreenTarget,
    ) -> Result<FrameStats> {
        Ok(match &self.kind {
            Kind::Ray(t) => {
                let vi = inputs.for_volume(t);
                let mut stats = render_volume_frame(gpu, &self.caster, &vi, s, target)?;
                // The CLI prints the samples: counted here, on request.
                stats.samples = Some(count_samples(t.extent, s));
                stats
            }
            Kind::Slices(r, v) => {
                if inputs.shadow.is_some() {
                    return Err(bad("--shadows needs the ray caster (--path auto, 3d or mosaic)"));
                }
                if !s.clip.is_none() {
                    return Err(bad("--crop and --clip need the ray caster (--path auto, 3d or mosaic)"));
                }
                if s.mode == mobivis_data::RenderMode::Composite
                    && (s.tf.tf2d.is_some() || !s.tf.gradient_opacity.is_empty())
                {
                    return Err(bad(
                        "the transfer function's gradient opacity or 2D function (tf2d) needs the ray caster \
                         (--path auto, 3d or mosaic)",
                    ));
                }
                r.render(gpu, v, s, target)?
            }
        })
    }

    /// The transfer-function table of `s` and, where `skip` is on and the
    /// mode skips (composite, iso), the brick occupancy (timed: the
    /// rebuild a transfer-function edit costs).
    pub(crate) fn inputs(&self, gpu: &Gpu, vol: &Volume, s: &RaycastSettings, skip: bool) -> Result<FrameInputs> {
        let grid = (skip && matches!(self.kind, Kind::Ray(_))).then(|| self.grid(vol));
        Ok(FrameInputs::build(gpu, &self.caster, self.texture(), s, grid)?)
    }

    /// The brick grid of `vol` (the volume this was made from) as the GPU
    /// holds it — of the downsampled voxels where the upload reduced them.
    pub(crate) fn grid(&self, vol: &Volume) -> &BrickGrid {
        self.grid.get_or_init(|| brick_grid(vol, self.texture().dims))
    }

    /// Renders one frame of `vol` (the volume this was made from) and reads it back.
    pub(crate) fn render(
        &self,
        gpu: &Gpu,
        vol: &Volume,
        s: &RaycastSettings,
        skip: bool,
    ) -> Result<(Vec<u8>, FrameStats)> {
        self.render_lit(gpu, vol, s, skip, None)
    }

    /// [`Self::render`] with volume shadows from `shadow` where given.
    pub(crate) fn render_lit(
        &self,
        gpu: &Gpu,
        vol: &Volume,
        s: &RaycastSettings,
        skip: bool,
        shadow: Option<&ShadowGrid>,
    ) -> Result<(Vec<u8>, FrameStats)> {
        let mut inputs = self.inputs(gpu, vol, s, skip)?;
        if let Some(g) = shadow {
            inputs.shadow = Some(ShadowTexture::new(gpu, g)?);
        }
        if let Some(n) = &inputs.skip_note {
            println!("note: {n}");
        }
        let target = OffscreenTarget::new(gpu, s.width, s.height, "volume frame")?;
        let stats = self.frame(gpu, &inputs, s, &target)?;
        Ok((target.read(gpu)?, stats))
    }
}

/// Formats frame costs: `raycast 12.3 ms GPU (frame 15.0 ms wall), 3.1e7 samples`.
pub(crate) fn format_stats(stats: &FrameStats) -> String {
    let passes: Vec<String> = stats
        .passes
        .iter()
        .map(|p| match p.gpu_ms {
            Some(ms) => format!("{} {ms:.2} ms GPU", p.label),
            None => format!("{} (no GPU timestamps)", p.label),
        })
        .collect();
    format!(
        "{} (frame {:.2} ms wall), {:.3e} samples",
        passes.join(", "),
        stats.wall_ms,
        stats.samples.unwrap_or(0) as f64
    )
}

fn file_name(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| p.display().to_string())
}

pub(crate) fn run(a: &RenderVolumeArgs) -> Result<()> {
    if a.output.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad(format!("{}: the output must be a .png file", a.output.display())));
    }
    let (vol, asset) = load_input(&a.input)?;
    println!("{}", describe(&file_name(&a.input.input), &vol));
    // Options are checked before the GPU is touched, so a bad flag is a bad
    // flag on every device; a downsampled upload re-derives the geometry.
    let mut p = prepare(&vol, Geometry::of(&vol), &a.view)?;
    let req = a.gpu.request()?;
    let renderer = a.gpu.renderer()?;
    let light = shadow_light(a, &p.settings)?;
    let pixels = if a.cpu {
        let range = asset.as_ref().map_or(vol.range(), |a| a.range);
        let shadow = light.map(|l| bake_shadows(&vol, &p.settings, range, l, a.shadow_factor));
        let t = std::time::Instant::now();
        let px = mobivis_bake::raycast::render_lit(&vol, &p.settings, range, None, None, shadow.as_ref()).0;
        println!("cpu reference: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
        px
    } else {
        let gpu = Gpu::from_env()?;
        let c = gpu.capabilities();
        println!("gpu: {} ({}, tier {})", c.adapter, c.backend, c.tier);
        let gv = GpuVolume::new(&gpu, &vol, &req, renderer, asset.as_ref())?;
        println!("path: {}", gv.choice);
        for n in &gv.texture().notes {
            println!("note: {n}");
        }
        if gv.texture().dims != vol.dims() {
            p = prepare(&vol, gv.geometry(), &a.view)?;
        }
        let shadow = light.map(|l| bake_shadows(&vol, &p.settings, gv.texture().range, l, a.shadow_factor));
        let (px, stats) = gv.render_lit(&gpu, &vol, &p.settings, !a.no_skip, shadow.as_ref())?;
        println!("{}", format_stats(&stats));
        px
    };
    let s = &p.settings;
    println!(
        "{} {}×{}{}, step {:.3} voxels, {}",
        s.mode.name(),
        s.width,
        s.height,
        if p.exact { " (exact: one ray per voxel column)" } else { "" },
        s.step_voxels,
        if s.mode.is_greyscale() {
            format!("window {}…{}", s.window.0, s.window.1)
        } else if s.mode == mobivis_data::RenderMode::Iso {
            format!("iso {}", s.iso)
        } else {
            format!("transfer function {}", p.preset)
        }
    );
    mobivis_io::write_png(&a.output, s.width, s.height, &pixels)?;
    println!("wrote {}", a.output.display());
    if let Some(path) = &a.save_tf {
        mobivis_io::atomic_write(path, s.tf.to_json().as_bytes())?;
        println!("wrote the transfer function to {}", path.display());
    }
    Ok(())
}
