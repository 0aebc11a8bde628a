//! Turns the CLI's view options into a [`View`] — flags parsed and checked
//! here, their meanings and defaults (cameras, presets, windows, the exact
//! mode) in the library's [`View::settings`], which the server and the page
//! share.

use anyhow::Result;
use mobivis_data::raycast::MAX_CLIP_PLANES;
use mobivis_data::view::{TfChoice, View, VolumeFacts};
use mobivis_data::{Orbit, RaycastSettings, RenderMode, TransferFunction, ViewAxis, Volume};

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
    /// Isosurface value (default: 300 HU for CT, Otsu's threshold otherwise); for minip, the object threshold: the
    /// minimum is taken from the first to the last sample at or above it (default: -500 HU for CT, Otsu's otherwise).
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
pub(crate) use mobivis_data::view::Geometry;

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

/// The view the options describe (checked: a bad flag is exit 2 before
/// any GPU work); [`View::settings`] turns it into ray-cast settings.
pub(crate) fn view(vol: &Volume, a: &ViewArgs) -> Result<View> {
    let window = match &a.window {
        Some(w) => {
            let v = parse_list("--window", w, 2, 2)?;
            if v[1] <= v[0] {
                return Err(bad(format!("--window '{w}': HI must be greater than LO")));
            }
            Some((v[0], v[1]))
        }
        None => None,
    };
    let axis: Option<ViewAxis> = match &a.view {
        Some(v) => Some(v.parse().map_err(|e: String| bad(format!("--view: {e}")))?),
        None => None,
    };
    if let Some(s) = a.step
        && !(s.is_finite() && (0.01..=64.0).contains(&s))
    {
        return Err(bad(format!("--step {s}: expected a sample distance between 0.01 and 64 voxels")));
    }
    let size = match &a.size {
        Some(s) => parse_size(s)?,
        None => (512, 512),
    };
    let (planes, crop) = clip(a)?;
    Ok(View {
        orbit: Some(orbit(a)?),
        axis,
        ortho: a.ortho,
        mode: a.mode,
        tf: TfChoice::Custom(Box::new(transfer_function(vol, a)?)),
        window,
        iso: a.iso,
        planes,
        crop,
        size,
        exact: a.size.is_none(),
        step_voxels: a.step,
        jitter: !a.no_jitter,
        ..Default::default()
    })
}

/// The crop box and clip planes of `--crop` and `--clip` (voxel coordinates).
#[allow(clippy::type_complexity)]
fn clip(a: &ViewArgs) -> Result<(Vec<[f32; 6]>, Option<[f32; 6]>)> {
    let mut crop = None;
    if let Some(c) = &a.crop {
        let v = parse_list("--crop", c, 6, 6)?;
        for axis in 0..3 {
            let (lo, hi) = (v[2 * axis], v[2 * axis + 1]);
            if hi <= lo {
                return Err(bad(format!("--crop '{c}': axis {} has an empty range {lo}…{hi}", ["x", "y", "z"][axis])));
            }
        }
        crop = Some(std::array::from_fn(|i| v[i]));
    }
    if a.clip.len() > MAX_CLIP_PLANES {
        return Err(bad(format!("--clip: {} planes given, at most {MAX_CLIP_PLANES}", a.clip.len())));
    }
    let mut planes = Vec::new();
    for c in &a.clip {
        let v = parse_list("--clip", c, 6, 6)?;
        if v[3..].iter().all(|&x| x == 0.0) {
            return Err(bad(format!("--clip '{c}': the normal must not be zero")));
        }
        planes.push(std::array::from_fn(|i| v[i]));
    }
    Ok((planes, crop))
}

/// Builds the ray-cast settings for `vol` rendered with geometry `geom`
/// (the library's conversion of the options' [`View`]).
pub(crate) fn prepare(vol: &Volume, geom: Geometry, a: &ViewArgs) -> Result<Prepared> {
    let v = view(vol, a)?;
    let settings = v.settings(&VolumeFacts::of(vol), &geom).map_err(|e| bad(e.to_string()))?;
    let preset = match &a.tf {
        Some(path) => format!("file {}", path.display()),
        None => settings.tf.name.clone(),
    };
    Ok(Prepared { settings, exact: v.exact_axis().is_some(), preset })
}
