//! The ray-casting settings every volume test uses (shared with `#[path]`):
//! a transfer function with a transparent low end and ramps, the window
//! over the data range, the isosurface at 45 % of it, half-voxel steps.

use mobivis_data::{Camera, Lighting, RaycastSettings, RenderMode, TransferFunction, Volume};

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
