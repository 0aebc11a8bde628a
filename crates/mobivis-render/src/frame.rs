//! The story of a frame, passes in the order they run.
//!
//! A volume frame today is one pass:
//!
//! 1. **raycast** — one fullscreen triangle; each fragment casts its ray
//!    through the 3D texture or mosaic ([`crate::volume::VolumeRaycaster::record`]),
//!    between the box's and the clipping's bounds and the opaque geometry's
//!    depth (a [`crate::volume::BackdropTexture`]), jumping empty bricks;
//!
//! then a timestamp resolve and, when asked, the readback of the target.
//!
//! Passes only record into the caller's encoder and draw into the caller's
//! [`TargetView`](mobivis_gpu::TargetView) (any format: pipelines are made
//! per format), so a host program or a page drives them with its own device
//! and frame loop. Submitting, waiting and timing live in one native driver
//! here ([`render_volume_frame`], [`submit_frame`]); a page submits itself
//! and times with `onSubmittedWorkDone`. Statistics that cost CPU work —
//! the samples a frame takes, [`count_samples`] — are computed on request,
//! never per frame.
//! Under the quality controller ([`crate::volume::ProgressiveRenderer`]) a
//! second pass follows:
//!
//! 2. **present** — the ray-cast image upsampled into the output
//!    (interactive frames) or blended into it as the running mean of the
//!    refinement passes.
//!
//! A scene frame ([`crate::scene::SceneRenderer::render_into`]) is, along
//! the deferred path:
//!
//! 0. **shadow map** — where one is set: the casters' depth from the first
//!    point light through a frustum fitted to their bounding sphere
//!    (`scene::shadow_map`);
//! 1. **geometry** — every mesh, back faces of single-sided materials
//!    culled, into the G-buffer of the layout (`fs_store`, generated for the
//!    attachments in use) and a depth buffer (transient where it is not read
//!    back); emissive and lightmapped diffuse go into the light accumulation;
//! 2. **lighting** — one fullscreen triangle: position from depth, SH9 +
//!    GGX split-sum IBL, the lights (point lights shadowed by the static
//!    local cubemap when one is set: one fetch per light per pixel, no pass
//!    of its own; the first one by the shadow map, PCF or PCSS), tone
//!    mapping and sRGB encoding into the
//!    RGBA8 target (`fat`: into an RGBA16F buffer, then
//! 3. **tonemap** — the naive pipeline's separate tone-mapping pass).
//!
//! Along the forward path: **background** (the environment behind the
//! model), then **forward** (material, shading and tone mapping per
//! fragment). The bandwidth model of `scene::traffic` names these passes.
//! Later issues add passes here (empty-space skipping, upsampling, SSAO,
//! shadows) in the order they run.

use mobivis_data::RaycastSettings;
use mobivis_data::raycast::{intersect_box, sample_count};
use mobivis_gpu::{FrameEncoder, Gpu, GpuError, OffscreenTarget, PassTime};
use web_time::Instant;

use crate::volume::{BackdropTexture, ShadowTexture, SkipTexture, TransferTables, VolumeRaycaster, VolumeTexture};

/// What a frame cost.
#[derive(Debug, Clone)]
pub struct FrameStats {
    /// GPU time per pass (where the adapter has timestamps).
    pub passes: Vec<PassTime>,
    /// Wall-clock milliseconds from submit to the GPU being idle.
    pub wall_ms: f64,
    /// Samples or fragments the frame took, where they cost nothing to
    /// count (the slice renderers); the ray caster leaves it `None`:
    /// [`count_samples`] computes its count on request.
    pub samples: Option<u64>,
}

impl FrameStats {
    /// Total GPU milliseconds over passes, if timestamps were recorded.
    pub fn gpu_ms(&self) -> Option<f64> {
        self.passes.iter().map(|p| p.gpu_ms).sum()
    }
}

/// Pixels [`count_samples`] traces exactly; larger images are estimated
/// from an even grid of about this many rays.
pub const EXACT_SAMPLE_COUNT_PIXELS: u64 = 256 * 256;

/// Samples the rays of `settings` take through a box of `extent` before any
/// early termination (computed on the CPU from the same ray setup): exact
/// up to [`EXACT_SAMPLE_COUNT_PIXELS`] pixels, above that scaled up from an
/// even grid of rays (every `k`-th pixel per side) — the count is a
/// statistic, asked for by benches and the CLI, never computed per frame.
pub fn count_samples(extent: glam::Vec3, s: &RaycastSettings) -> u64 {
    let pixels = s.width as u64 * s.height as u64;
    let k = ((pixels as f64 / EXACT_SAMPLE_COUNT_PIXELS as f64).sqrt().ceil() as u32).max(1);
    let (mut total, mut rays) = (0u64, 0u64);
    for py in (0..s.height).step_by(k as usize) {
        for px in (0..s.width).step_by(k as usize) {
            // The centre of the k × k block the ray stands for.
            let (fx, fy) = if k == 1 {
                (px as f32, py as f32)
            } else {
                ((px + k / 2).min(s.width - 1) as f32, (py + k / 2).min(s.height - 1) as f32)
            };
            let (o, d) = s.camera.ray(fx, fy, s.width, s.height);
            let (tn, tf) = intersect_box(o, d, extent * 0.5);
            let t0 = tn.max(0.0);
            if tf > t0 {
                total += sample_count(t0, tf, s.step) as u64;
            }
            rays += 1;
        }
    }
    if k == 1 { total } else { (total as f64 * pixels as f64 / rays.max(1) as f64).round() as u64 }
}

/// What a volume frame reads besides its settings.
#[derive(Debug, Clone, Copy)]
pub struct VolumeInputs<'a> {
    /// The volume.
    pub vol: &'a VolumeTexture,
    /// Its transfer-function table ([`VolumeRaycaster::lut_table`]).
    pub lut: &'a TransferTables,
    /// Empty-space skipping, where on.
    pub skip: Option<&'a SkipTexture>,
    /// Opaque geometry to composite with, where there is some.
    pub backdrop: Option<&'a BackdropTexture>,
    /// Volume shadows, where on.
    pub shadow: Option<&'a ShadowTexture>,
}

impl<'a> VolumeInputs<'a> {
    /// The volume and its tables, nothing else.
    pub fn new(vol: &'a VolumeTexture, lut: &'a TransferTables) -> Self {
        VolumeInputs { vol, lut, skip: None, backdrop: None, shadow: None }
    }
}

/// Renders one volume frame of every input of `inputs` into `target` and
/// waits for it (the native driver); returns its cost.
pub fn render_volume_frame(
    gpu: &Gpu,
    caster: &VolumeRaycaster,
    inputs: &VolumeInputs<'_>,
    settings: &RaycastSettings,
    target: &OffscreenTarget,
) -> Result<FrameStats, GpuError> {
    let mut frame = None;
    caster.prepare(gpu, &mut frame, inputs, settings, target.format)?;
    let frame = frame.ok_or_else(|| GpuError::Unsupported("the ray caster prepared no frame".into()))?;
    let mut enc = FrameEncoder::new(gpu, "volume frame", 1);
    caster.record(&mut enc, target.target(), inputs.vol, &frame)?;
    submit_frame(gpu, enc, "volume frame")
}

/// The native driver: submits the frame `enc` recorded, waits for the GPU
/// and returns its cost (its passes' times and the wall time from submit to
/// idle).
pub fn submit_frame(gpu: &Gpu, enc: FrameEncoder, context: &str) -> Result<FrameStats, GpuError> {
    let (commands, mut timer) = enc.finish();
    let start = Instant::now();
    gpu.queue.submit([commands]);
    gpu.wait()?;
    let wall_ms = start.elapsed().as_secs_f64() * 1e3;
    gpu.check(context)?;
    let passes = timer.read(gpu)?;
    Ok(FrameStats { passes, wall_ms, samples: None })
}
