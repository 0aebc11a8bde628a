//! The view of a volume as a user sets it — camera, projection, mode,
//! transfer function, grey window, iso value, clipping, frame size — and its
//! one conversion into [`RaycastSettings`]: the defaults and meanings that
//! the CLI's flags (`--view`, `--camera`, `--ortho`, `--size`, …), the
//! render server's protocol messages ([`crate::message`]) and the browser's
//! view URLs share. The CLI, the server and the page all build a [`View`]
//! and call [`View::settings`]; none of them has a copy.
//!
//! Defaults (what a view that sets nothing shows):
//! - camera: a three-quarter orbit (azimuth 30°, elevation 15°) for
//!   composite and iso, facing the patient (0°, 0°) for the projections;
//! - transfer function: `ct-bone` for CT (values that look like Hounsfield
//!   units), `mr-default` otherwise;
//! - grey window: the value range; iso value: 300 HU for CT, Otsu's
//!   threshold otherwise; MinIP's object threshold (its `iso`): −500 HU for
//!   CT (between air and tissue, so lungs and airways inside the body
//!   count), Otsu's threshold otherwise ([`VolumeFacts`]);
//! - samples every half voxel of the smallest spacing, jittered;
//! - the **exact mode** — an orthographic axis view with no frame size
//!   given (`exact`): one ray per voxel column, the frame as large as the
//!   volume's face, one voxel per step along the axis, no jitter.
//!
//! Clip planes and the crop box come in voxel coordinates of the volume as
//! read (voxel `i` spans `[i, i + 1)`), whatever the GPU holds.

use glam::Vec3;

use crate::raycast::{Clip, ClipPlane, MAX_CLIP_PLANES};
use crate::{Camera, Lighting, Orbit, RaycastSettings, RenderMode, TransferFunction, ViewAxis, Volume};

/// Everything a user has set about how a volume is shown.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Orbit camera (`None`: the mode's default, see the module docs).
    pub orbit: Option<Orbit>,
    /// An axis-aligned view instead of the orbit (`+x` … `-z`: the camera on that side).
    pub axis: Option<ViewAxis>,
    /// Orthographic projection.
    pub ortho: bool,
    /// View-centre shift, fractions of the view (not in the exact mode).
    pub pan: [f32; 2],
    /// Rendering mode.
    pub mode: RenderMode,
    /// Transfer function: the dataset's default, a preset's name or a function.
    pub tf: TfChoice,
    /// Grey window of the projections, if set.
    pub window: Option<(f32, f32)>,
    /// Iso value, if set.
    pub iso: Option<f32>,
    /// Clip planes `[px, py, pz, nx, ny, nz]` (voxel coordinates; the side
    /// the normal points to is kept).
    pub planes: Vec<[f32; 6]>,
    /// Crop box `[x0, x1, y0, y1, z0, z1]` (voxel coordinates).
    pub crop: Option<[f32; 6]>,
    /// The dataset asked for (a catalog name), if any.
    pub dataset: Option<String>,
    /// Frame size, pixels (ignored in the exact mode).
    pub size: (u32, u32),
    /// The exact mode when the camera is an orthographic axis view: one ray
    /// per voxel column, the frame sized to the volume.
    pub exact: bool,
    /// Sample distance in voxels of the smallest spacing (`None`: ½; exact
    /// mode: one voxel along the view axis).
    pub step_voxels: Option<f32>,
    /// Jittered ray starts (off in the exact mode).
    pub jitter: bool,
    /// Interactive frame-time target, ms.
    pub target_ms: f32,
    /// JPEG quality cap of a remote renderer's frames.
    pub jpeg_cap: u8,
    /// A gesture is under way.
    pub interacting: bool,
}

/// The transfer function asked for.
#[derive(Debug, Clone, PartialEq)]
pub enum TfChoice {
    /// The dataset's default: `ct-bone` for CT, `mr-default` otherwise.
    Auto,
    /// A built-in preset.
    Preset(String),
    /// A function given by the user.
    Custom(Box<TransferFunction>),
}

/// An MPR slice asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct SliceRequest {
    /// Voxel axis 0, 1, 2.
    pub axis: usize,
    /// 0…1 along it.
    pub position: f32,
    /// Grey window, voxel values.
    pub window: Option<(f32, f32)>,
    /// Longest side, pixels.
    pub size: u32,
}

impl Default for View {
    fn default() -> Self {
        View {
            orbit: None,
            axis: None,
            ortho: false,
            pan: [0.0; 2],
            mode: RenderMode::Composite,
            tf: TfChoice::Auto,
            window: None,
            iso: None,
            planes: vec![],
            crop: None,
            dataset: None,
            size: (1280, 720),
            exact: false,
            step_voxels: None,
            jitter: true,
            target_ms: 50.0,
            jpeg_cap: 100,
            interacting: false,
        }
    }
}

/// What [`View::settings`] needs to know of a volume, computed once when it
/// is loaded ([`VolumeFacts::of`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VolumeFacts {
    /// Voxels per axis as read.
    pub dims: [u32; 3],
    /// Smallest and largest value.
    pub range: (f32, f32),
    /// Whether the values look like CT Hounsfield units.
    pub ct: bool,
    /// The default iso value: 300 HU for CT, Otsu's threshold otherwise.
    pub default_iso: f32,
    /// MinIP's default object threshold: −500 HU for CT, Otsu's threshold
    /// otherwise.
    pub object_threshold: f32,
    /// Anterior and superior directions in the volume frame (default cameras).
    pub axes: (Vec3, Vec3),
}

impl VolumeFacts {
    /// The facts of `vol` (one pass over the voxels for Otsu's threshold
    /// where the volume is not CT).
    pub fn of(vol: &Volume) -> Self {
        let ct = vol.looks_like_ct();
        let otsu = if ct { 0.0 } else { vol.otsu_threshold() };
        VolumeFacts {
            dims: vol.dims(),
            range: vol.range(),
            ct,
            default_iso: if ct { 300.0 } else { otsu },
            object_threshold: if ct { -500.0 } else { otsu },
            axes: vol.anatomical_axes(),
        }
    }

    /// The grey window of a view that sets none: the value range (one unit
    /// wide for a constant volume).
    pub fn default_window(&self) -> (f32, f32) {
        let (lo, hi) = self.range;
        if hi > lo { (lo, hi) } else { (lo, lo + 1.0) }
    }

    /// The transfer function of `choice`: `Auto` is `ct-bone` for CT,
    /// `mr-default` otherwise.
    pub fn transfer_function(&self, choice: &TfChoice) -> Result<TransferFunction, ViewError> {
        let preset = |name: &str| TransferFunction::preset(name).map_err(|e| ViewError::Preset(e.to_string()));
        match choice {
            TfChoice::Auto if self.ct => preset("ct-bone"),
            TfChoice::Auto => preset("mr-default"),
            TfChoice::Preset(name) => preset(name),
            TfChoice::Custom(tf) => Ok((**tf).clone()),
        }
    }
}

/// The volume as the renderer holds it: voxels per axis, extent and spacing
/// (of a downsampled upload where the GPU holds fewer voxels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Voxels per axis.
    pub dims: [u32; 3],
    /// Physical extent.
    pub extent: Vec3,
    /// Voxel spacing.
    pub spacing: Vec3,
}

impl Geometry {
    /// The geometry of `vol` as read.
    pub fn of(vol: &Volume) -> Self {
        Geometry { dims: vol.dims(), extent: vol.extent(), spacing: vol.spacing() }
    }
}

/// Why a view has no settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ViewError {
    /// A preset that does not exist.
    #[error("{0}")]
    Preset(String),
    /// A clip plane with a zero normal.
    #[error("clip plane {0:?}: the normal must not be zero")]
    ZeroNormal([f32; 6]),
    /// More clip planes than the casters take.
    #[error("{0} clip planes, at most {MAX_CLIP_PLANES}")]
    TooManyPlanes(usize),
}

impl View {
    /// The orbit shown: the one set, else the mode's default.
    pub fn orbit_or_default(&self) -> Orbit {
        self.orbit.unwrap_or(if self.mode.is_greyscale() {
            Orbit { azimuth_deg: 0.0, elevation_deg: 0.0, distance: 1.0 }
        } else {
            Orbit { azimuth_deg: 30.0, elevation_deg: 15.0, distance: 1.0 }
        })
    }

    /// The axis of the exact mode, when the view is in it (orthographic,
    /// an axis view and `exact`).
    pub fn exact_axis(&self) -> Option<ViewAxis> {
        self.axis.filter(|_| self.ortho && self.exact)
    }

    /// The frame size of this view of a volume held as `held`.
    pub fn frame_size(&self, held: &Geometry) -> (u32, u32) {
        match self.exact_axis() {
            Some(v) => {
                let (ca, ra) = v.image_axes();
                (held.dims[ca], held.dims[ra])
            }
            None => self.size,
        }
    }

    /// The ray-cast settings of this view of the volume of `facts`, held by
    /// the renderer as `held`.
    pub fn settings(&self, facts: &VolumeFacts, held: &Geometry) -> Result<RaycastSettings, ViewError> {
        let tf = facts.transfer_function(&self.tf)?;
        let min_sp = held.spacing.min_element();
        let (width, height) = self.frame_size(held);
        let (camera, step, jitter) = match self.exact_axis() {
            Some(v) => {
                (Camera::exact_view(v, held.extent), held.spacing[v.axis()] * self.step_voxels.unwrap_or(1.0), false)
            }
            None => {
                let aspect = width as f32 / height.max(1) as f32;
                let mut camera = match self.axis {
                    Some(v) => Camera::axis_view(v, held.extent, self.ortho, aspect),
                    None => Camera::orbit(facts.axes, held.extent, self.orbit_or_default(), self.ortho, aspect),
                };
                pan(&mut camera, self.pan, aspect);
                (camera, self.step_voxels.unwrap_or(0.5) * min_sp, self.jitter)
            }
        };
        Ok(RaycastSettings {
            mode: self.mode,
            camera,
            width,
            height,
            step,
            step_voxels: step / min_sp,
            jitter,
            window: self.window.unwrap_or(facts.default_window()),
            iso: self.iso.unwrap_or(if self.mode == RenderMode::MinIp {
                facts.object_threshold
            } else {
                facts.default_iso
            }),
            iso_color: [0.93, 0.88, 0.78],
            tf,
            lighting: Lighting::default(),
            clip: self.clip(facts, held)?,
            sampling: Default::default(),
        })
    }

    /// The crop box and planes in the volume frame of a box of `held.extent`.
    fn clip(&self, facts: &VolumeFacts, held: &Geometry) -> Result<Clip, ViewError> {
        if self.planes.len() > MAX_CLIP_PLANES {
            return Err(ViewError::TooManyPlanes(self.planes.len()));
        }
        let dims = Vec3::from_array(facts.dims.map(|d| d.max(1) as f32));
        let point = |v: [f32; 3]| (Vec3::from_array(v) / dims - 0.5) * held.extent;
        let mut clip = Clip::default();
        if let Some(c) = self.crop {
            clip.crop = Some((point([c[0], c[2], c[4]]), point([c[1], c[3], c[5]])));
        }
        for p in &self.planes {
            let plane = ClipPlane::through(point([p[0], p[1], p[2]]), Vec3::new(p[3], p[4], p[5]))
                .ok_or(ViewError::ZeroNormal(*p))?;
            clip.planes.push(plane);
        }
        Ok(clip)
    }
}

/// Shifts `camera` by `pan` (fractions of the view's width and height at
/// the volume's centre), keeping its direction.
fn pan(camera: &mut Camera, pan: [f32; 2], aspect: f32) {
    if pan == [0.0, 0.0] {
        return;
    }
    let (vw, vh) = match camera.projection {
        crate::camera::Projection::Orthographic { width, height } => (width, height),
        crate::camera::Projection::Perspective { fovy_deg } => {
            let h = 2.0 * camera.eye.length() * (fovy_deg.to_radians() * 0.5).tan();
            (h * aspect, h)
        }
    };
    // Dragging the image right moves the camera left.
    camera.eye -= camera.right * pan[0] * vw - camera.up * pan[1] * vh;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::VoxelData;

    fn ramp() -> Volume {
        let v: Vec<f32> = (0..4 * 3 * 2).map(|i| i as f32).collect();
        Volume::new([4, 3, 2], Vec3::new(1.0, 2.0, 3.0), VoxelData::F32(v)).unwrap()
    }

    #[test]
    fn the_exact_mode_casts_one_ray_per_voxel_column() {
        let vol = ramp();
        let facts = VolumeFacts::of(&vol);
        let v = View { axis: Some(ViewAxis::PosZ), ortho: true, exact: true, ..Default::default() };
        let s = v.settings(&facts, &Geometry::of(&vol)).unwrap();
        // Looking along z: x across (4), y down (3); one voxel (3 mm) a step.
        assert_eq!((s.width, s.height, s.jitter), (4, 3, false));
        assert!((s.step - 3.0).abs() < 1e-6 && (s.step_voxels - 3.0).abs() < 1e-6, "{} {}", s.step, s.step_voxels);
        // Without `exact` (a size given) the same axis view has the frame size.
        let v = View { exact: false, size: (64, 32), ..v };
        let s = v.settings(&facts, &Geometry::of(&vol)).unwrap();
        assert_eq!((s.width, s.height, s.jitter), (64, 32, true));
        assert!((s.step - 0.5).abs() < 1e-6);
    }

    #[test]
    fn defaults_follow_the_mode_and_the_data() {
        let vol = ramp();
        let facts = VolumeFacts::of(&vol);
        let g = Geometry::of(&vol);
        let composite = View::default().settings(&facts, &g).unwrap();
        let mip = View { mode: RenderMode::Mip, ..Default::default() }.settings(&facts, &g).unwrap();
        // The projections face the patient, composite looks from three quarters.
        let facing = Camera::orbit(facts.axes, g.extent, Orbit::default(), false, 1280.0 / 720.0);
        assert!((mip.camera.eye - facing.eye).length() < 1e-4);
        assert!((composite.camera.eye - facing.eye).length() > 1.0);
        assert_eq!(mip.window, (0.0, 23.0));
        assert_eq!(composite.tf.name, TransferFunction::preset("mr-default").unwrap().name);
        assert_eq!(composite.iso, facts.default_iso);
    }

    #[test]
    fn clip_coordinates_are_voxels_of_the_volume_as_read() {
        let vol = ramp();
        let facts = VolumeFacts::of(&vol);
        // The GPU holds a 2×2×1 downsampled copy of the same extent.
        let held = Geometry { dims: [2, 2, 1], extent: vol.extent(), spacing: Vec3::new(2.0, 3.0, 6.0) };
        let v = View {
            crop: Some([0.0, 2.0, 0.0, 3.0, 0.0, 2.0]),
            planes: vec![[2.0, 1.5, 1.0, 1.0, 0.0, 0.0]],
            ..Default::default()
        };
        let s = v.settings(&facts, &held).unwrap();
        let (lo, hi) = s.clip.crop.unwrap();
        assert!((lo - Vec3::new(-2.0, -3.0, -3.0)).length() < 1e-5, "{lo}");
        assert!((hi - Vec3::new(0.0, 3.0, 3.0)).length() < 1e-5, "{hi}");
        assert!(s.clip.planes[0].offset.abs() < 1e-5, "the plane through the centre");
        let bad = View { planes: vec![[0.0; 6]], ..Default::default() };
        assert_eq!(bad.settings(&facts, &held).unwrap_err(), ViewError::ZeroNormal([0.0; 6]));
    }

    #[test]
    fn pan_moves_the_eye_across_the_view() {
        let mut c = Camera::orbit((Vec3::NEG_Y, Vec3::Z), Vec3::splat(100.0), Default::default(), false, 1.0);
        let before = c;
        pan(&mut c, [0.5, 0.0], 1.0);
        assert_eq!(c.forward, before.forward);
        let moved = c.eye - before.eye;
        assert!(moved.dot(before.right) < 0.0 && moved.dot(before.up).abs() < 1e-3, "{moved}");
    }
}
