//! A volume shown to a user: the one orchestration the CLI, the render
//! server and the page share. [`LoadedVolume`] is a volume on the GPU with
//! what its views need (the voxels as read for the brick grid, histogram
//! and MPR slices; the [`VolumeFacts`] the view defaults come from);
//! [`VolumeShow`] is one view of it being rendered — the
//! [`View`] turned into settings, the transfer-function tables and the
//! brick occupancy rebuilt only when they depend on what changed, the
//! interaction [`QualityController`] choosing each frame's resolution and
//! the [`ProgressiveRenderer`] refining the still image.
//!
//! Frames are recorded into the caller's encoder ([`VolumeShow::record_next`]):
//! the native driver [`VolumeShow::render_next`] submits and waits; a page
//! submits itself and reports the frame's time when the GPU is done.

use mobivis_data::bricks::BrickGrid;
use mobivis_data::gpu_volume::{SliceCodec, VolumeAsset, VolumeCodec, VolumeRequest};
use mobivis_data::quality::{FramePlan, MAX_PASSES, QualityController};
use mobivis_data::view::{Geometry, View, ViewError, VolumeFacts};
use mobivis_data::{RaycastSettings, RenderMode, TransferFunction, Volume};
use mobivis_gpu::{FrameEncoder, Gpu, GpuError, OffscreenTarget, wgpu};

use crate::frame::submit_frame;
use crate::volume::{FrameInputs, ProgressiveRenderer, RefineFrame, VolumeRaycaster, VolumeTexture, brick_grid};

/// Bins of the value histogram (the transfer-function editor's backdrop).
pub const HISTOGRAM_BINS: usize = 256;

/// Why a view could not be shown.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ShowError {
    /// The view asks for something the data cannot show.
    #[error(transparent)]
    View(#[from] ViewError),
    /// The GPU failed.
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

/// A volume on the GPU with what its views need.
#[derive(Debug)]
pub struct LoadedVolume {
    /// The name shown to the user (a catalog name, a file name).
    pub name: String,
    /// The voxels as read (histogram, MPR slices, the brick grid).
    pub volume: Volume,
    /// The GPU copy.
    pub texture: VolumeTexture,
    /// The brick grid of empty-space skipping, of the voxels the GPU holds.
    pub grid: BrickGrid,
    /// Counts in [`HISTOGRAM_BINS`] bins over the value range.
    pub histogram: Vec<u64>,
    /// What the view defaults come from.
    pub facts: VolumeFacts,
}

impl LoadedVolume {
    /// `volume` uploaded under `req` (planned for this adapter; block
    /// formats encoded by `codecs`).
    pub fn upload(
        gpu: &Gpu,
        name: &str,
        volume: Volume,
        req: &VolumeRequest,
        codecs: &dyn Fn(VolumeCodec) -> Option<Box<dyn SliceCodec>>,
    ) -> Result<Self, GpuError> {
        let texture = VolumeTexture::upload_with(gpu, &volume, req, codecs)?;
        Ok(Self::new(name, volume, texture))
    }

    /// A baked `asset` of `volume` (its decoded voxels) uploaded as baked
    /// where the adapter samples it, else `volume` re-planned for `req`.
    pub fn from_asset(
        gpu: &Gpu,
        name: &str,
        asset: &VolumeAsset,
        volume: Volume,
        req: &VolumeRequest,
        codecs: &dyn Fn(VolumeCodec) -> Option<Box<dyn SliceCodec>>,
    ) -> Result<Self, GpuError> {
        let texture = VolumeTexture::from_asset_or_replan(gpu, asset, &volume, req, codecs)?;
        Ok(Self::new(name, volume, texture))
    }

    /// `volume` as `texture` holds it.
    pub fn new(name: &str, volume: Volume, texture: VolumeTexture) -> Self {
        let grid = brick_grid(&volume, texture.dims);
        let histogram = volume.histogram(HISTOGRAM_BINS);
        let facts = VolumeFacts::of(&volume);
        LoadedVolume { name: name.to_string(), volume, texture, grid, histogram, facts }
    }

    /// The volume as the GPU holds it.
    pub fn geometry(&self) -> Geometry {
        Geometry { dims: self.texture.dims, extent: self.texture.extent, spacing: self.texture.spacing }
    }

    /// The ray-cast settings of `view`.
    pub fn settings(&self, view: &View) -> Result<RaycastSettings, ViewError> {
        view.settings(&self.facts, &self.geometry())
    }

    /// The transfer function `view` shows.
    pub fn transfer_function(&self, view: &View) -> Result<TransferFunction, ViewError> {
        self.facts.transfer_function(&view.tf)
    }
}

/// One view of a [`LoadedVolume`] being rendered.
#[derive(Debug, Default)]
pub struct VolumeShow {
    /// The texture shown (identity: another volume resets the state).
    shown: Option<wgpu::Texture>,
    settings: Option<RaycastSettings>,
    inputs: Option<FrameInputs>,
    qc: Option<QualityController>,
    pr: Option<ProgressiveRenderer>,
    /// A change is waiting for its interactive frame.
    change_pending: bool,
    interacting: bool,
    /// Empty-space skipping turned off (a benchmark's comparison).
    no_skip: bool,
}

impl VolumeShow {
    /// Takes `view` of `loaded`: settings rebuilt, the transfer-function
    /// tables and skipping rebuilt when they depend on what changed, the
    /// controller told. An error leaves the previous state.
    pub fn apply(
        &mut self,
        gpu: &Gpu,
        caster: &VolumeRaycaster,
        loaded: &LoadedVolume,
        view: &View,
    ) -> Result<(), ShowError> {
        let s = loaded.settings(view)?;
        let same_data = self.shown.as_ref() == Some(&loaded.texture.texture);
        let old = self.settings.as_ref().filter(|_| same_data);
        let tables_same =
            old.is_some_and(|o| o.mode == s.mode && o.tf == s.tf && o.window == s.window && o.iso == s.iso);
        if !tables_same || self.inputs.is_none() {
            let skips = !self.no_skip && matches!(s.mode, RenderMode::Composite | RenderMode::Iso);
            let grid = skips.then_some(&loaded.grid);
            self.inputs = Some(FrameInputs::build(gpu, caster, &loaded.texture, &s, grid)?);
        }
        let (w, h) = (s.width, s.height);
        if self.pr.as_ref().is_none_or(|p| (p.output.width, p.output.height) != (w, h)) {
            self.pr = Some(ProgressiveRenderer::new(gpu, w, h)?);
        }
        let qc = self.qc.get_or_insert_with(|| QualityController::new(w, h, view.target_ms as f64));
        qc.target_ms = view.target_ms as f64;
        // The exact mode samples the voxel lattice itself: offset passes
        // would only blur it.
        qc.passes = if view.exact_axis().is_some() { 1 } else { MAX_PASSES };
        if old.is_none_or(|o| o != &s) {
            if old.is_none_or(|o| (o.width, o.height) != (w, h)) {
                qc.resize(w, h);
            } else {
                qc.changed();
            }
            self.change_pending = true;
        }
        self.interacting = view.interacting;
        self.settings = Some(s);
        self.shown = Some(loaded.texture.texture.clone());
        Ok(())
    }

    /// Turns empty-space skipping on (the default) or off; the next
    /// [`Self::apply`] rebuilds what the frames bind.
    pub fn set_skipping(&mut self, on: bool) {
        if self.no_skip == on {
            self.no_skip = !on;
            self.inputs = None;
        }
    }

    /// Renders the current view again as an interactive frame next (what a
    /// client probes the interactive frame time with, as a drag would).
    pub fn redo(&mut self) {
        if let Some(qc) = &mut self.qc {
            qc.changed();
            self.change_pending = true;
        }
    }

    /// Forgets the view (another kind of dataset is shown).
    pub fn clear(&mut self) {
        *self = VolumeShow { qc: self.qc.take(), no_skip: self.no_skip, ..Default::default() };
    }

    /// Whether a frame is due: a change not yet shown, or refinement of a
    /// still view (deferred while a gesture is under way, so a pause in a
    /// drag does not queue full-resolution passes ahead of its next move).
    pub fn has_work(&self) -> bool {
        let Some(qc) = &self.qc else { return false };
        self.settings.is_some() && (self.change_pending || (!self.interacting && !qc.converged()))
    }

    /// Whether the still image of the current view has converged and no
    /// change is pending: the frame shown is final.
    pub fn is_final(&self) -> bool {
        self.settings.is_some() && !self.change_pending && self.qc.as_ref().is_some_and(|q| q.converged())
    }

    /// The settings of the current view.
    pub fn settings(&self) -> Option<&RaycastSettings> {
        self.settings.as_ref()
    }

    /// What the frames bind besides the volume (the skip note, the occupancy).
    pub fn inputs(&self) -> Option<&FrameInputs> {
        self.inputs.as_ref()
    }

    /// The progressive renderer (its output is the image shown).
    pub fn renderer(&mut self) -> Option<&mut ProgressiveRenderer> {
        self.pr.as_mut()
    }

    /// The image of frame `plan` as rendered (an interactive frame's reduced target, else the output).
    pub fn rendered(&self, plan: &FramePlan) -> Option<&OffscreenTarget> {
        self.pr.as_ref().map(|p| p.rendered(plan))
    }

    /// The full-resolution output, where a view was applied.
    pub fn output(&self) -> Option<&OffscreenTarget> {
        self.pr.as_ref().map(|p| &p.output)
    }

    /// Records the next frame the controller plans into `enc` (records
    /// only); `None` when no frame is due.
    pub fn record_next(
        &mut self,
        gpu: &Gpu,
        enc: &mut FrameEncoder,
        caster: &VolumeRaycaster,
        loaded: &LoadedVolume,
    ) -> Result<Option<FramePlan>, GpuError> {
        if !self.has_work() {
            return Ok(None);
        }
        let (Some(s), Some(inputs), Some(qc), Some(pr)) = (&self.settings, &self.inputs, &mut self.qc, &mut self.pr)
        else {
            return Ok(None);
        };
        if self.shown.as_ref() != Some(&loaded.texture.texture) {
            return Err(GpuError::Unsupported("the view was applied to another volume".into()));
        }
        let Some(plan) = qc.next_frame() else { return Ok(None) };
        self.change_pending = false;
        pr.record(gpu, enc, caster, &inputs.for_volume(&loaded.texture), s, &plan)?;
        Ok(Some(plan))
    }

    /// Renders the next planned frame and waits for it (the native driver
    /// of [`Self::record_next`]); the caller reports its time
    /// ([`Self::report`]) once it is shown.
    pub fn render_next(
        &mut self,
        gpu: &Gpu,
        caster: &VolumeRaycaster,
        loaded: &LoadedVolume,
    ) -> Result<Option<RefineFrame>, GpuError> {
        let mut enc = FrameEncoder::new(gpu, "volume show", 2);
        let Some(plan) = self.record_next(gpu, &mut enc, caster, loaded)? else { return Ok(None) };
        let stats = submit_frame(gpu, enc, "volume frame")?;
        Ok(Some(RefineFrame { stats, plan, converged: plan.converges() }))
    }

    /// Tells the controller what frame `plan` cost in all (render, read
    /// back, encode or present), so interactive frames meet the target end
    /// to end.
    pub fn report(&mut self, plan: &FramePlan, ms: f64) {
        if let Some(qc) = &mut self.qc {
            qc.report(plan, ms);
        }
    }

    /// The smallest scale per side interactive frames go down to.
    pub fn min_scale(&self) -> f32 {
        self.qc.as_ref().map_or(QualityController::new(1, 1, 1.0).min_scale, |q| q.min_scale)
    }

    /// The controller's cost per pixel so far, ms (what the hybrid policy measures).
    pub fn ms_per_pixel(&self) -> Option<f64> {
        self.qc.as_ref().and_then(|q| q.ms_per_pixel())
    }
}
