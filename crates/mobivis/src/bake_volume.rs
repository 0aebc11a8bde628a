//! `mobivis bake volume INPUT -o OUT.mvol`: plans a volume for a target
//! device (or this machine's adapter), builds its texels — laid out,
//! quantized and block-compressed — and writes them as a GPU-ready asset
//! (`manifest.json` + `texels.ktx2`) that every renderer loads as is.

use std::path::PathBuf;

use anyhow::Result;
use mobivis_data::gpu_volume::{TexelFormat, VolumeAsset, VolumeCaps, plan_volume};

use crate::errors::bad;
use crate::render::{InputArgs, VolumeGpuArgs, codecs, describe, load};

/// Options of `mobivis bake volume`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct BakeVolumeArgs {
    #[command(flatten)]
    pub(crate) input: InputArgs,
    /// Output folder (NAME.mvol).
    #[arg(short, long, value_name = "OUT.mvol")]
    pub(crate) output: PathBuf,
    /// The device to bake for: phone (OpenGL ES 3.2 / WebGL2 phone: ETC2, EAC and ASTC, 4096² pages, 256 MB), webgl2
    /// (the WebGL2 minimums: no block formats, 2048² pages), desktop (BC, also in 3D textures, 2 GB), or gpu (this
    /// machine's adapter, opened through MOBIVIS_BACKEND / MOBIVIS_TIER).
    #[arg(long, default_value = "phone")]
    pub(crate) target: String,
    #[command(flatten)]
    pub(crate) gpu: VolumeGpuArgs,
}

pub(crate) fn run(a: &BakeVolumeArgs) -> Result<()> {
    if a.output.extension().is_none_or(|e| !e.eq_ignore_ascii_case("mvol")) {
        return Err(bad(format!("{}: the output must be a NAME.mvol folder", a.output.display())));
    }
    let req = a.gpu.request()?;
    let caps = match a.target.as_str() {
        "gpu" => {
            let gpu = mobivis_gpu::Gpu::from_env()?;
            let c = gpu.capabilities();
            println!("target: {} ({}, tier {})", c.adapter, c.backend, c.tier);
            mobivis_render::volume::volume_caps(&gpu)
        }
        t => VolumeCaps::target(t)
            .ok_or_else(|| bad(format!("--target '{t}': expected phone, webgl2, desktop or gpu")))?,
    };
    let vol = load(&a.input)?;
    let name = a.input.input.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    println!("{}", describe(&name, &vol));
    let plan = plan_volume(&caps, vol.dims(), vol.voxel_type(), &req)
        .map_err(|e| bad(format!("{}: {e} (target {})", a.input.input.display(), caps.tier)))?;
    println!("path: {}", plan.choice);
    for n in &plan.notes {
        println!("note: {n}");
    }
    let codec = match plan.format {
        TexelFormat::Block(c) => codecs(c),
        _ => None,
    };
    let t = std::time::Instant::now();
    let asset = VolumeAsset::build(&vol, &plan, codec.as_deref()).map_err(anyhow::Error::msg)?;
    let secs = t.elapsed().as_secs_f64();
    let (lo, hi) = vol.range();
    let source = mobivis_io::MvolSource {
        name,
        dims: vol.dims(),
        voxel_type: vol.voxel_type().name().into(),
        spacing: vol.spacing().to_array(),
        range: [lo, hi],
        world: vol.world().to_cols_array(),
    };
    let bytes = mobivis_io::write_mvol(&a.output, &asset, &source)?;
    println!(
        "built {} of {} in {secs:.2} s ({:.2}:1 against the source's {:.1} MB)",
        fmt_mb(asset.plan.bytes),
        plan.format.name(),
        vol.byte_size() as f64 / asset.plan.bytes as f64,
        vol.byte_size() as f64 / 1e6
    );
    println!("wrote {} ({})", a.output.display(), fmt_mb(bytes));
    Ok(())
}

fn fmt_mb(b: u64) -> String {
    format!("{:.1} MB", b as f64 / 1e6)
}
