//! `mobivis render volume`.

use std::path::{Path, PathBuf};

use anyhow::Result;
use mobivis_data::gpu_volume::{Compress, SliceCodec, TexelFormat, VolumeAsset, VolumeCodec, VolumeRequest};
use mobivis_data::{RaycastSettings, Volume};
use mobivis_gpu::{Gpu, GpuError, OffscreenTarget};
use mobivis_io::{RawParams, ReadOptions};
use mobivis_render::frame::FrameStats;
use mobivis_render::volume::VolumePath;
use mobivis_render::{VolumeRaycaster, VolumeTexture, render_volume_frame};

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
}

/// How a volume goes on the GPU.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct VolumeGpuArgs {
    /// Texture layout on the GPU: auto (a 3D texture where it holds the volume, else a mosaic of 2D slices), 3d or
    /// mosaic.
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
}

impl VolumeGpuArgs {
    /// The request these options make (checked before the GPU is opened).
    pub(crate) fn request(&self) -> Result<VolumeRequest> {
        let path = parse_path(&self.path)?;
        let compress: Compress = self.compress.parse().map_err(|e: String| bad(format!("--compress: {e}")))?;
        let budget = match self.gpu_memory {
            Some(0) => return Err(bad("--gpu-memory must be at least 1 MB")),
            Some(mb) if mb > 1 << 24 => return Err(bad("--gpu-memory: at most 16777216 MB")),
            Some(mb) => Some(mb << 20),
            None => None,
        };
        Ok(VolumeRequest { path, compress, budget })
    }
}

/// Parses `--path`.
pub(crate) fn parse_path(s: &str) -> Result<VolumePath> {
    s.parse().map_err(|e: String| bad(format!("--path: {e}")))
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

/// A GPU ready to ray cast one volume.
pub(crate) struct GpuVolume {
    pub(crate) caster: VolumeRaycaster,
    pub(crate) texture: VolumeTexture,
}

impl GpuVolume {
    /// Uploads `asset` where given and the adapter samples it, else plans
    /// `vol` for `req` (with a note when a baked asset had to be re-planned).
    pub(crate) fn new(gpu: &Gpu, vol: &Volume, req: &VolumeRequest, asset: Option<&VolumeAsset>) -> Result<Self> {
        let caster = VolumeRaycaster::new(gpu)?;
        let texture = match asset.map(|a| VolumeTexture::from_asset(gpu, a)) {
            Some(Ok(mut t)) => {
                t.choice = format!("baked: {}", t.choice);
                t
            }
            Some(Err(GpuError::Unsupported(why))) => {
                let mut t = VolumeTexture::upload_with(gpu, vol, req, &codecs)?;
                t.notes.insert(
                    0,
                    format!("the baked layout does not suit this adapter ({why}): re-planned from its voxels"),
                );
                t
            }
            Some(Err(e)) => return Err(e.into()),
            None => VolumeTexture::upload_with(gpu, vol, req, &codecs)?,
        };
        Ok(GpuVolume { caster, texture })
    }

    pub(crate) fn geometry(&self) -> Geometry {
        Geometry { dims: self.texture.dims, extent: self.texture.extent, spacing: self.texture.spacing }
    }

    /// Renders one frame and reads it back.
    pub(crate) fn render(&self, gpu: &Gpu, s: &RaycastSettings) -> Result<(Vec<u8>, FrameStats)> {
        let lut = self.caster.lut_texture(gpu, &self.texture, s)?;
        let target = OffscreenTarget::new(gpu, s.width, s.height, "volume frame")?;
        let stats = render_volume_frame(gpu, &self.caster, &self.texture, &lut, s, &target)?;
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
    format!("{} (frame {:.2} ms wall), {:.3e} samples", passes.join(", "), stats.wall_ms, stats.samples as f64)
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
    let pixels = if a.cpu {
        let t = std::time::Instant::now();
        let range = asset.as_ref().map_or(vol.range(), |a| a.range);
        let px = mobivis_bake::raycast::render_in_range(&vol, &p.settings, range);
        println!("cpu reference: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
        px
    } else {
        let gpu = Gpu::from_env()?;
        let c = gpu.capabilities();
        println!("gpu: {} ({}, tier {})", c.adapter, c.backend, c.tier);
        let gv = GpuVolume::new(&gpu, &vol, &req, asset.as_ref())?;
        println!("path: {}", gv.texture.choice);
        for n in &gv.texture.notes {
            println!("note: {n}");
        }
        if gv.texture.dims != vol.dims() {
            p = prepare(&vol, gv.geometry(), &a.view)?;
        }
        let (px, stats) = gv.render(&gpu, &p.settings)?;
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
    Ok(())
}
