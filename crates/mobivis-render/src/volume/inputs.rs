//! What a ray-cast frame binds besides the volume, built once per transfer
//! function: the transfer-function tables and, where it pays, the brick
//! occupancy of empty-space skipping. One builder for the CLI, the benches
//! and the render server.

use web_time::Instant;

use mobivis_data::bricks::{BRICK, BrickGrid};
use mobivis_data::{RaycastSettings, Volume};
use mobivis_gpu::{Gpu, GpuError};

use crate::frame::VolumeInputs;
use crate::volume::{ShadowTexture, SkipTexture, TransferTables, VolumeRaycaster, VolumeTexture};

/// Below this fraction of empty bricks, empty-space skipping is left off:
/// on the VTK wavelet (no brick empty) checking the bricks cost 60 % more
/// per frame than sampling them (llvmpipe, 900×900).
pub const MIN_EMPTY_FRACTION: f64 = 0.1;

/// The owned inputs of a frame; [`FrameInputs::for_volume`] lends them to
/// the ray caster.
#[derive(Debug)]
pub struct FrameInputs {
    /// The transfer-function tables.
    pub lut: TransferTables,
    /// Empty-space skipping, where on.
    pub skip: Option<SkipTexture>,
    /// The brick occupancy (one byte per brick), where computed.
    pub occupancy: Option<Vec<u8>>,
    /// Milliseconds the occupancy took to rebuild from the grid.
    pub occupancy_ms: Option<f64>,
    /// Why skipping is off although asked for, if it is.
    pub skip_note: Option<String>,
    /// Volume shadows, where on.
    pub shadow: Option<ShadowTexture>,
}

impl FrameInputs {
    /// The tables of `s` for `tex` and, where `grid` is given (skipping
    /// asked for) and the mode skips (composite, iso), the occupancy of
    /// `grid` — left unbound, with a note, when fewer than
    /// [`MIN_EMPTY_FRACTION`] of the bricks are empty.
    pub fn build(
        gpu: &Gpu,
        caster: &VolumeRaycaster,
        tex: &VolumeTexture,
        s: &RaycastSettings,
        grid: Option<&BrickGrid>,
    ) -> Result<Self, GpuError> {
        let lut = caster.lut_table(gpu, tex, s)?;
        let mut inputs =
            FrameInputs { lut, skip: None, occupancy: None, occupancy_ms: None, skip_note: None, shadow: None };
        let Some(grid) = grid else { return Ok(inputs) };
        let margin = (tex.range.1 - tex.range.0) / (1u64 << tex.encoding.bits.min(16)) as f32;
        let t = Instant::now();
        if let Some(occ) = grid.occupancy(s, tex.range, margin) {
            inputs.occupancy_ms = Some(t.elapsed().as_secs_f64() * 1e3);
            let empty = occ.iter().filter(|&&o| o == 0).count() as f64 / occ.len().max(1) as f64;
            if empty < MIN_EMPTY_FRACTION {
                // Checking bricks costs more than the few it could jump.
                inputs.skip_note = Some(format!(
                    "empty-space skipping off: {:.1} % of the bricks are empty for this transfer function \
                     (it pays from {:.0} %)",
                    empty * 100.0,
                    MIN_EMPTY_FRACTION * 100.0
                ));
            } else {
                inputs.skip = Some(SkipTexture::new(gpu, grid, &occ)?);
            }
            inputs.occupancy = Some(occ);
        }
        Ok(inputs)
    }

    /// What the ray caster binds of these for the volume `vol`.
    pub fn for_volume<'a>(&'a self, vol: &'a VolumeTexture) -> VolumeInputs<'a> {
        VolumeInputs { vol, lut: &self.lut, skip: self.skip.as_ref(), backdrop: None, shadow: self.shadow.as_ref() }
    }
}

/// The brick grid of `vol` as a texture of `dims` holds it: of the
/// downsampled voxels where the upload reduced them.
pub fn brick_grid(vol: &Volume, dims: [u32; 3]) -> BrickGrid {
    if dims == vol.dims() {
        BrickGrid::build(vol, BRICK)
    } else {
        BrickGrid::build(&vol.downsample([0, 1, 2].map(|i| vol.dims()[i].div_ceil(dims[i]))), BRICK)
    }
}
