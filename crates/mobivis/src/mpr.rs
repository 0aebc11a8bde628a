//! `mobivis render mpr`: a multiplanar reformat — one plane through the
//! volume with a grey window, the view clinicians keep beside the 3D one.

use std::path::PathBuf;

use anyhow::Result;
use glam::Vec3;
use mobivis_data::ViewAxis;
use mobivis_data::slices::MprPlane;
use mobivis_gpu::{Gpu, OffscreenTarget};
use mobivis_render::volume::SliceRenderer;

use crate::errors::bad;
use crate::render::{GpuVolume, InputArgs, Renderer, describe, format_stats, load_input, parse_path};
use crate::view::{parse_list, parse_vec3};

/// Options of `mobivis render mpr`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct RenderMprArgs {
    #[command(flatten)]
    pub(crate) input: InputArgs,
    /// Output PNG.
    #[arg(short, long, value_name = "OUT.png")]
    pub(crate) output: PathBuf,
    /// An axis slice seen from this side (+x, -x, +y, -y, +z, -z), one pixel per voxel, oriented as the exact mode
    /// orients that view.
    #[arg(long, default_value = "+z")]
    pub(crate) view: String,
    /// The voxel slice of an axis view (default: the middle one).
    #[arg(long)]
    pub(crate) slice: Option<u32>,
    /// An oblique plane instead: its normal in the volume frame (voxel axes), X,Y,Z.
    #[arg(long, value_name = "X,Y,Z")]
    pub(crate) normal: Option<String>,
    /// The oblique plane's centre in mm from the volume's centre (default 0,0,0).
    #[arg(long, value_name = "X,Y,Z")]
    pub(crate) at: Option<String>,
    /// Oblique planes: image size WxH (default 256x256).
    #[arg(long)]
    pub(crate) size: Option<String>,
    /// Oblique planes: pixel size in mm (default: the smallest voxel spacing).
    #[arg(long)]
    pub(crate) pixel: Option<f32>,
    /// Grey window LO,HI in voxel values (default: the data range).
    #[arg(long, value_name = "LO,HI")]
    pub(crate) window: Option<String>,
    /// Grey window as DICOM's width and centre, W,C (e.g. 80,40 for brain CT; 1500,300 for bone).
    #[arg(long, value_name = "W,C")]
    pub(crate) wl: Option<String>,
    /// Texture layout on the GPU: auto, 3d or mosaic.
    #[arg(long, default_value = "auto")]
    pub(crate) path: String,
    /// Render with the CPU reference instead of the GPU.
    #[arg(long)]
    pub(crate) cpu: bool,
}

pub(crate) fn run(a: &RenderMprArgs) -> Result<()> {
    if a.output.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad(format!("{}: the output must be a .png file", a.output.display())));
    }
    let (path, renderer) = parse_path(&a.path)?;
    if renderer != Renderer::Raycast {
        return Err(bad("--path: an MPR samples one texture: auto, 3d or mosaic"));
    }
    let (vol, asset) = load_input(&a.input)?;
    let name = a.input.input.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    println!("{}", describe(&name, &vol));
    let (lo, hi) = vol.range();
    let window = match (&a.window, &a.wl) {
        (Some(_), Some(_)) => return Err(bad("give --window LO,HI or --wl W,C, not both")),
        (Some(w), None) => {
            let v = parse_list("--window", w, 2, 2)?;
            (v[0], v[1])
        }
        (None, Some(w)) => {
            let v = parse_list("--wl", w, 2, 2)?;
            if v[0] <= 0.0 {
                return Err(bad(format!("--wl '{w}': the width must be positive")));
            }
            (v[1] - v[0] * 0.5, v[1] + v[0] * 0.5)
        }
        (None, None) if hi > lo => (lo, hi),
        (None, None) => (lo, lo + 1.0),
    };
    if window.1 <= window.0 {
        return Err(bad("the window's high end must be above its low end"));
    }
    let dims = vol.dims();
    let extent = vol.extent();
    let plane = match &a.normal {
        None => {
            if a.at.is_some() || a.size.is_some() || a.pixel.is_some() {
                return Err(bad("--at, --size and --pixel are for oblique planes (--normal X,Y,Z)"));
            }
            let view: ViewAxis = a.view.parse().map_err(|e: String| bad(format!("--view: {e}")))?;
            let n = dims[view.axis()];
            let slice = a.slice.unwrap_or(n / 2);
            if slice >= n {
                return Err(bad(format!("--slice {slice}: the volume has {n} slices along that axis (0…{})", n - 1)));
            }
            MprPlane::axis(view, dims, extent, slice)
        }
        Some(nrm) => {
            if a.slice.is_some() {
                return Err(bad("--slice is for axis planes; an oblique plane takes --at X,Y,Z"));
            }
            let n = parse_vec3("--normal", nrm)?;
            if !n.is_finite() || n.length() < 1e-6 {
                return Err(bad(format!("--normal '{nrm}': not a direction")));
            }
            let at = match &a.at {
                Some(s) => parse_vec3("--at", s)?,
                None => Vec3::ZERO,
            };
            let (w, h) = match &a.size {
                Some(s) => crate::view::parse_size(s)?,
                None => (256, 256),
            };
            let pixel = a.pixel.unwrap_or(vol.spacing().min_element());
            if !(pixel.is_finite() && pixel > 0.0) {
                return Err(bad(format!("--pixel {pixel}: expected a positive size in mm")));
            }
            MprPlane::oblique(at, n, Vec3::Z, pixel, w, h)
        }
    };
    println!(
        "plane: centre {:.2},{:.2},{:.2} mm, {}×{} pixels of {:.3} mm, window {}…{}",
        plane.origin.x,
        plane.origin.y,
        plane.origin.z,
        plane.width,
        plane.height,
        plane.right.length(),
        window.0,
        window.1
    );
    let pixels = if a.cpu {
        mobivis_bake::raycast::mpr(&vol, &plane, window)
    } else {
        let gpu = Gpu::from_env()?;
        let c = gpu.capabilities();
        println!("gpu: {} ({}, tier {})", c.adapter, c.backend, c.tier);
        let req = mobivis_data::gpu_volume::VolumeRequest { path, ..Default::default() };
        let gv = GpuVolume::new(&gpu, &vol, &req, Renderer::Raycast, asset.as_ref())?;
        let tex = gv.texture();
        println!("path: {}", tex.choice);
        for n in &tex.notes {
            println!("note: {n}");
        }
        if tex.dims != dims {
            return Err(bad(
                "the volume had to be downsampled for this GPU: the MPR needs every voxel (raise --gpu-memory or use --cpu)",
            ));
        }
        let r = SliceRenderer::new(&gpu)?;
        let target = OffscreenTarget::new(&gpu, plane.width, plane.height, "MPR frame")?;
        let stats = r.mpr(&gpu, tex, &plane, window, &target)?;
        println!("{}", format_stats(&stats));
        target.read(&gpu)?
    };
    mobivis_io::write_png(&a.output, plane.width, plane.height, &pixels)?;
    println!("wrote {}", a.output.display());
    Ok(())
}
