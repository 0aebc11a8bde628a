//! Turns the CLI's view options into [`RaycastSettings`]: the one place that
//! decides default cameras, presets, windows and the exact mode.

use anyhow::Result;
use mobivis_data::raycast::{Clip, ClipPlane, MAX_CLIP_PLANES};
use mobivis_data::{Camera, Lighting, Orbit, RaycastSettings, RenderMode, TransferFunction, ViewAxis, Volume};

use crate::errors::bad;

/// View options shared by `render volume`, `demo` and `bench volume`.
#[derive(Debug, Clone, Default, clap::Args)]
pub(crate) struct ViewArgs {
    /// Rendering mode.
    #[arg(long, default_value = "composite", value_parser = parse_mode)]
    pub(crate) mode: RenderMode,
    /// Transfer-function preset (ct-bone, ct-soft-tissue, ct-lung, ct-muscle, ct-aaa, ct-cardiac, ct-chest-contrast,
    /// ct-coronary, mr-default, mr-angio, mr-t2-brain, mip-grey, vtk-wavelet, ct-boundaries-2d (a 2D value × gradient function); sources in each preset file).
    #[arg(long, conflicts_with = "tf")]
    pub(crate) preset: Option<String>,
    /// Transfer function JSON file (see the README for the format).
    #[arg(long, value_name = "FILE.json")]
    pub(crate) tf: Option<std::path::PathBuf>,
    /// Greyscale window LO,HI in voxel values for mip/minip/average (default: the data range).
    #[arg(long, value_name = "LO,HI", allow_hyphen_values = true)]
    pub(crate) window: Option<String>,
    /// Isosurface value (default: 300 HU for CT, Otsu's threshold otherwise).
    #[arg(long, value_name = "VALUE", allow_hyphen_values = true)]
    pub(crate) iso: Option<f32>,
    /// View along a voxel axis: +x, -x, +y, -y, +z or -z (camera on that side).
    #[arg(long, conflicts_with = "camera", allow_hyphen_values = true)]
    pub(crate) view: Option<String>,
    /// Orbit camera `AZ,EL[,DIST]` in degrees around the patient's superior axis, 0,0 = facing the patient; DIST scales the fitted distance.
    #[arg(long, value_name = "AZ,EL[,DIST]", allow_hyphen_values = true)]
    pub(crate) camera: Option<String>,
    /// Orthographic projection (with --view and no --size: the exact mode).
    #[arg(long)]
    pub(crate) ortho: bool,
    /// Image size WxH (default 512x512; exact mode: one pixel per voxel).
    #[arg(long, value_name = "WxH")]
    pub(crate) size: Option<String>,
    /// Sample distance in voxels of the smallest spacing (default 0.5; exact mode: 1 voxel along the view axis).
    #[arg(long, value_name = "VOXELS")]
    pub(crate) step: Option<f32>,
    /// Turn off jittered ray starts.
    #[arg(long)]
    pub(crate) no_jitter: bool,
    /// Window/level of the transfer function, WIDTH,CENTER in its units: its points are shifted and scaled so their
    /// span becomes CENTER ± WIDTH/2 (3D Slicer's shift/scale of a preset).
    #[arg(long, value_name = "WIDTH,CENTER", allow_hyphen_values = true)]
    pub(crate) tf_wl: Option<String>,
    /// Replace the transfer function's colours with a colour map over its span: grey, cool-warm, hot, bone.
    #[arg(long, value_name = "NAME")]
    pub(crate) colormap: Option<String>,
    /// Crop box in voxel coordinates (voxel i spans [i, i+1); 0,NX,0,NY,0,NZ is the whole volume).
    #[arg(long, value_name = "X0,X1,Y0,Y1,Z0,Z1", allow_hyphen_values = true)]
    pub(crate) crop: Option<String>,
    /// Clip plane through the point PX,PY,PZ (voxel coordinates) keeping the side its normal NX,NY,NZ (volume axes)
    /// points to; up to six.
    #[arg(long, value_name = "PX,PY,PZ,NX,NY,NZ", allow_hyphen_values = true)]
    pub(crate) clip: Vec<String>,
    /// A transfer function given in code (demo, bench); wins over the others.
    #[arg(skip)]
    pub(crate) tf_value: Option<TransferFunction>,
}

fn parse_mode(s: &str) -> Result<RenderMode, String> {
    s.parse()
}

/// `X,Y,Z` of flag `flag` as a vector (exit 2 otherwise).
pub(crate) fn parse_vec3(flag: &str, s: &str) -> Result<glam::Vec3> {
    let v = parse_list(flag, s, 3, 3)?;
    Ok(glam::Vec3::new(v[0], v[1], v[2]))
}

/// Parses `A,B` (or more) numbers for `flag`.
pub(crate) fn parse_list(flag: &str, s: &str, min: usize, max: usize) -> Result<Vec<f32>> {
    let v: Result<Vec<f32>, _> = s.split(',').map(|p| p.trim().parse::<f32>()).collect();
    match v {
        Ok(v) if (min..=max).contains(&v.len()) && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => Err(bad(format!(
            "{flag} '{s}': expected {} comma-separated numbers",
            if min == max { min.to_string() } else { format!("{min} to {max}") }
        ))),
    }
}

/// Parses `WxH`.
pub(crate) fn parse_size(s: &str) -> Result<(u32, u32)> {
    let err = || bad(format!("--size '{s}': expected WxH with 1 ≤ W, H ≤ 16384, e.g. 512x512"));
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(err)?;
    let w: u32 = w.trim().parse().map_err(|_| err())?;
    let h: u32 = h.trim().parse().map_err(|_| err())?;
    if !(1..=16384).contains(&w) || !(1..=16384).contains(&h) {
        return Err(err());
    }
    Ok((w, h))
}

/// The transfer function the options ask for, or the default for the data,
/// with `--tf-wl` and `--colormap` applied.
pub(crate) fn transfer_function(vol: &Volume, a: &ViewArgs) -> Result<TransferFunction> {
    let mut tf = base_transfer_function(vol, a)?;
    if let Some(wl) = &a.tf_wl {
        let v = parse_list("--tf-wl", wl, 2, 2)?;
        tf.set_window_level(v[0], v[1]).map_err(|e| bad(format!("--tf-wl '{wl}': {e}")))?;
    }
    if let Some(c) = &a.colormap {
        tf.set_colormap(c).map_err(|e| bad(format!("--colormap: {e}")))?;
    }
    Ok(tf)
}

fn base_transfer_function(vol: &Volume, a: &ViewArgs) -> Result<TransferFunction> {
    if let Some(tf) = &a.tf_value {
        return Ok(tf.clone());
    }
    if let Some(path) = &a.tf {
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("{}: {e}", path.display())))?;
        return TransferFunction::from_json(&text).map_err(|e| bad(format!("{}: {e}", path.display())));
    }
    let name = match &a.preset {
        Some(p) => p.as_str(),
        None if vol.looks_like_ct() => "ct-bone",
        None => "mr-default",
    };
    TransferFunction::preset(name).map_err(|e| bad(format!("--preset: {e}")))
}

/// What the renderer sees of the volume (after any downsampling).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Geometry {
    pub(crate) dims: [u32; 3],
    pub(crate) extent: glam::Vec3,
    pub(crate) spacing: glam::Vec3,
}

impl Geometry {
    pub(crate) fn of(vol: &Volume) -> Self {
        Geometry { dims: vol.dims(), extent: vol.extent(), spacing: vol.spacing() }
    }
}

/// Settings plus what the user should be told about them.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    pub(crate) settings: RaycastSettings,
    pub(crate) exact: bool,
    pub(crate) preset: String,
}

/// The orbit of `--camera`, or the default: facing the patient for
/// projections, a three-quarter view (30°, 15°) for composite and iso.
pub(crate) fn orbit(a: &ViewArgs) -> Result<Orbit> {
    let default = if a.mode.is_greyscale() { (0.0, 0.0) } else { (30.0, 15.0) };
    Ok(match &a.camera {
        Some(c) => {
            let v = parse_list("--camera", c, 2, 3)?;
            let distance = v.get(2).copied().unwrap_or(1.0);
            if !(0.05..=100.0).contains(&distance) {
                return Err(bad(format!("--camera '{c}': DIST must be between 0.05 and 100")));
            }
            Orbit { azimuth_deg: v[0], elevation_deg: v[1], distance }
        }
        None => Orbit { azimuth_deg: default.0, elevation_deg: default.1, distance: 1.0 },
    })
}

/// The volume-frame point of voxel coordinates `v` (voxel i spans [i, i+1)).
fn voxel_point(geom: &Geometry, v: [f32; 3]) -> glam::Vec3 {
    let d = glam::Vec3::new(geom.dims[0] as f32, geom.dims[1] as f32, geom.dims[2] as f32);
    (glam::Vec3::from_array(v) / d - 0.5) * geom.extent
}

/// The crop box and clip planes of `--crop` and `--clip`.
pub(crate) fn clip(geom: &Geometry, a: &ViewArgs) -> Result<Clip> {
    let mut clip = Clip::default();
    if let Some(c) = &a.crop {
        let v = parse_list("--crop", c, 6, 6)?;
        for axis in 0..3 {
            let (lo, hi) = (v[2 * axis], v[2 * axis + 1]);
            if hi <= lo {
                return Err(bad(format!("--crop '{c}': axis {} has an empty range {lo}…{hi}", ["x", "y", "z"][axis])));
            }
        }
        clip.crop = Some((voxel_point(geom, [v[0], v[2], v[4]]), voxel_point(geom, [v[1], v[3], v[5]])));
    }
    if a.clip.len() > MAX_CLIP_PLANES {
        return Err(bad(format!("--clip: {} planes given, at most {MAX_CLIP_PLANES}", a.clip.len())));
    }
    for c in &a.clip {
        let v = parse_list("--clip", c, 6, 6)?;
        let plane = ClipPlane::through(voxel_point(geom, [v[0], v[1], v[2]]), glam::Vec3::new(v[3], v[4], v[5]))
            .ok_or_else(|| bad(format!("--clip '{c}': the normal must not be zero")))?;
        clip.planes.push(plane);
    }
    Ok(clip)
}

/// Builds the ray-cast settings for `vol` rendered with geometry `geom`.
pub(crate) fn prepare(vol: &Volume, geom: Geometry, a: &ViewArgs) -> Result<Prepared> {
    let tf = transfer_function(vol, a)?;
    let range = vol.range();
    let window = match &a.window {
        Some(w) => {
            let v = parse_list("--window", w, 2, 2)?;
            if v[1] <= v[0] {
                return Err(bad(format!("--window '{w}': HI must be greater than LO")));
            }
            (v[0], v[1])
        }
        None if range.1 > range.0 => range,
        None => (range.0, range.0 + 1.0),
    };
    let view: Option<ViewAxis> = match &a.view {
        Some(v) => Some(v.parse().map_err(|e: String| bad(format!("--view: {e}")))?),
        None => None,
    };
    if let Some(s) = a.step
        && !(s.is_finite() && (0.01..=64.0).contains(&s))
    {
        return Err(bad(format!("--step {s}: expected a sample distance between 0.01 and 64 voxels")));
    }
    let min_sp = geom.spacing.min_element();
    let exact = a.ortho && view.is_some() && a.size.is_none();
    let (width, height, camera, step, jitter) = if let (true, Some(v)) = (exact, view) {
        let (ca, ra) = v.image_axes();
        let step = geom.spacing[v.axis()] * a.step.unwrap_or(1.0);
        (geom.dims[ca], geom.dims[ra], Camera::exact_view(v, geom.extent), step, false)
    } else {
        let (w, h) = match &a.size {
            Some(s) => parse_size(s)?,
            None => (512, 512),
        };
        let aspect = w as f32 / h as f32;
        let camera = if let Some(v) = view {
            Camera::axis_view(v, geom.extent, a.ortho, aspect)
        } else {
            Camera::orbit(vol.anatomical_axes(), geom.extent, orbit(a)?, a.ortho, aspect)
        };
        (w, h, camera, a.step.unwrap_or(0.5) * min_sp, !a.no_jitter)
    };
    let iso = a.iso.unwrap_or_else(|| if vol.looks_like_ct() { 300.0 } else { vol.otsu_threshold() });
    let preset = if a.tf.is_some() {
        format!("file {}", a.tf.as_ref().map(|p| p.display().to_string()).unwrap_or_default())
    } else {
        tf.name.clone()
    };
    Ok(Prepared {
        settings: RaycastSettings {
            mode: a.mode,
            camera,
            width,
            height,
            step,
            step_voxels: step / min_sp,
            jitter,
            window,
            iso,
            iso_color: [0.93, 0.88, 0.78],
            tf,
            lighting: Lighting::default(),
            clip: clip(&geom, a)?,
            sampling: Default::default(),
        },
        exact,
        preset,
    })
}
