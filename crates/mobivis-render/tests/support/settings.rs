//! The ray-casting settings every volume test uses (shared with `#[path]`):
//! a transfer function with a transparent low end and ramps, the window
//! over the data range, the isosurface at 45 % of it, half-voxel steps.

use mobivis_data::{Camera, Lighting, Orbit, RaycastSettings, RenderMode, TransferFunction, Volume};
use mobivis_render::volume::{BackdropTexture, ShadowTexture, SkipTexture};
use mobivis_render::{VolumeInputs, VolumeRaycaster, VolumeTexture};

/// The test settings of `vol` in `mode` from `camera`, `size`² pixels.
pub(crate) fn settings(vol: &Volume, mode: RenderMode, camera: Camera, size: u32, jitter: bool) -> RaycastSettings {
    let (lo, hi) = vol.range();
    let tf = TransferFunction::from_json(
        r#"{"name":"test","units":"normalized",
            "color":[[0,0.1,0.1,0.4],[0.3,0.9,0.4,0.2],[0.6,1,0.9,0.7],[1,1,1,1]],
            "opacity":[[0,0],[0.15,0],[0.3,0.15],[0.6,0.5],[1,0.9]]}"#,
    )
    .unwrap();
    RaycastSettings {
        mode,
        camera,
        width: size,
        height: size,
        step: 0.5 * vol.spacing().min_element(),
        step_voxels: 0.5,
        jitter,
        window: (lo, hi),
        iso: lo + 0.45 * (hi - lo),
        iso_color: [0.95, 0.9, 0.8],
        tf,
        lighting: Lighting::default(),
        clip: Default::default(),
        sampling: Default::default(),
    }
}

/// An orbit camera around `vol` at `az`, `el` degrees and the fitted distance
/// times `distance`, square images.
#[allow(dead_code)]
pub(crate) fn orbit_camera(vol: &Volume, az: f32, el: f32, distance: f32, ortho: bool) -> Camera {
    let orbit = Orbit { azimuth_deg: az, elevation_deg: el, distance };
    Camera::orbit(vol.anatomical_axes(), vol.extent(), orbit, ortho, 1.0)
}

/// The texture paths this tier has: the mosaic always, the 3D texture where it exists.
#[allow(dead_code)]
pub(crate) fn paths(gpu: &mobivis_gpu::Gpu) -> Vec<mobivis_render::volume::VolumePath> {
    use mobivis_render::volume::VolumePath;
    let mut v = vec![VolumePath::Mosaic];
    if gpu.tier().has_3d_textures() {
        v.push(VolumePath::Texture3d);
    }
    v
}

/// What a test frame binds besides the volume and its transfer function.
#[allow(dead_code)]
#[derive(Default, Clone, Copy)]
pub(crate) struct Extra<'a> {
    pub(crate) skip: Option<&'a SkipTexture>,
    pub(crate) backdrop: Option<&'a BackdropTexture>,
    pub(crate) shadow: Option<&'a ShadowTexture>,
}

/// One GPU frame of `tex` with `s` and `extra`, read back (RGBA8).
#[allow(dead_code)]
pub(crate) fn gpu_frame(
    gpu: &mobivis_gpu::Gpu,
    c: &VolumeRaycaster,
    tex: &VolumeTexture,
    s: &RaycastSettings,
    extra: Extra<'_>,
) -> Vec<u8> {
    let lut = c.lut_table(gpu, tex, s).unwrap();
    let target = mobivis_gpu::OffscreenTarget::new(gpu, s.width, s.height, "test frame").unwrap();
    let inputs = VolumeInputs { vol: tex, lut: &lut, skip: extra.skip, backdrop: extra.backdrop, shadow: extra.shadow };
    mobivis_render::render_volume_frame(gpu, c, &inputs, s, &target).unwrap();
    target.read(gpu).unwrap()
}
