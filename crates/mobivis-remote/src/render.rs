//! The server's GPU side: datasets loaded once and shared by the sessions
//! that show them, and each session's frames — the view turned into
//! ray-cast settings, the interaction quality controller choosing each
//! frame's resolution, progressive refinement when still — plus the MPR
//! slices of the browser's slice view (on the CPU, from the loaded voxels).
//!
//! Everything here runs on the server's one render thread, which owns the
//! [`Gpu`]; the network side never touches it.

use std::sync::Arc;
use std::time::Instant;

use glam::Vec3;
use mobivis_data::bricks::BrickGrid;
use mobivis_data::gpu_volume::{SliceCodec, TexelFormat, VolumeCodec, VolumeRequest};
use mobivis_data::mesh::Aabb;
use mobivis_data::quality::{FramePlan, QualityController};
use mobivis_data::raycast::{Clip, ClipPlane};
use mobivis_data::{Camera, Lighting, RaycastSettings, RenderMode, TransferFunction, Volume};
use mobivis_gpu::{Gpu, GpuError};
use mobivis_render::scene::{
    DirectionalLight, PathPipelines, SceneEnvironment, SceneFrame, SceneRenderer, SceneView, ShadingPath,
};
use mobivis_render::volume::{FrameInputs, ProgressiveRenderer, brick_grid};
use mobivis_render::{VolumeRaycaster, VolumeTexture};

use crate::catalog::{Dataset, Kind};
use crate::session::{SliceRequest, TfChoice, View};

/// Bins of the histogram sent to the transfer-function editor.
pub const HISTOGRAM_BINS: usize = 256;

/// The block-format encoders of uploads (etcpak, astcenc).
fn codecs(c: VolumeCodec) -> Option<Box<dyn SliceCodec>> {
    Some(mobivis_bake::compress::slice_codec(c))
}

/// Why a frame or a dataset failed; the session gets it as an `error`
/// message and goes on with what it had.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// The dataset could not be read or uploaded.
    #[error("dataset '{name}': {why}")]
    Load {
        /// Its catalog name.
        name: String,
        /// What failed.
        why: String,
    },
    /// The dataset is listed but cannot be shown by this server.
    #[error("dataset '{0}' is a {1}: this server streams volumes and meshes")]
    NotShown(String, &'static str),
    /// The view asks for something the data or the GPU cannot do.
    #[error("{0}")]
    View(String),
    /// The GPU failed.
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

impl RenderError {
    /// The `code` of the `error` message.
    pub fn code(&self) -> &'static str {
        match self {
            RenderError::Load { .. } => "dataset-load",
            RenderError::NotShown(..) => "not-supported",
            RenderError::View(_) => "out-of-range",
            RenderError::Gpu(_) => "gpu",
        }
    }
}

/// A volume on the GPU with what the sessions need of its voxels.
#[derive(Debug)]
pub struct LoadedVolume {
    /// The catalog name.
    pub name: String,
    /// The voxels as read (histogram, MPR slices, the default iso value).
    pub volume: Volume,
    /// The GPU copy.
    pub texture: VolumeTexture,
    /// The brick grid of empty-space skipping, of the voxels the GPU holds.
    pub grid: BrickGrid,
    /// Counts in [`HISTOGRAM_BINS`] bins over the value range.
    pub histogram: Vec<u64>,
    /// The default iso value: 300 HU for CT, Otsu's threshold otherwise.
    pub default_iso: f32,
}

impl LoadedVolume {
    /// Reads `d` (at most `max_bytes` of voxels) and uploads it for the ray
    /// caster within the adapter's default budget.
    pub fn load(gpu: &Gpu, d: &Dataset, max_bytes: u64) -> Result<Self, RenderError> {
        let err = |why: String| RenderError::Load { name: d.name.clone(), why };
        let (volume, texture) = match d.kind {
            Kind::Volume | Kind::Dicom => {
                let opts = mobivis_io::ReadOptions { max_bytes, raw: None };
                let volume = mobivis_io::read_volume(&d.path, &opts).map_err(|e| err(e.to_string()))?;
                let texture = VolumeTexture::upload_with(gpu, &volume, &VolumeRequest::default(), &codecs)?;
                (volume, texture)
            }
            Kind::BakedVolume => {
                let (asset, _) = mobivis_io::read_mvol(&d.path).map_err(|e| err(e.to_string()))?;
                let codec = match asset.plan.format {
                    TexelFormat::Block(c) => codecs(c),
                    _ => None,
                };
                let volume = asset.decode(codec.as_deref()).map_err(err)?;
                let texture =
                    VolumeTexture::from_asset_or_replan(gpu, &asset, &volume, &VolumeRequest::default(), &codecs)?;
                (volume, texture)
            }
            Kind::Mesh => return Err(RenderError::View(format!("dataset '{}' is a mesh, not a volume", d.name))),
            Kind::Environment => return Err(RenderError::NotShown(d.name.clone(), "baked environment")),
        };
        let grid = brick_grid(&volume, texture.dims);
        let histogram = volume.histogram(HISTOGRAM_BINS);
        let default_iso = if volume.looks_like_ct() { 300.0 } else { volume.otsu_threshold() };
        Ok(LoadedVolume { name: d.name.clone(), volume, texture, grid, histogram, default_iso })
    }

    /// The transfer function of `choice` for this volume.
    pub fn transfer_function(&self, choice: &TfChoice) -> Result<TransferFunction, RenderError> {
        transfer_function(&self.volume, choice)
    }

    /// The grey window of `view`, else the value range.
    pub fn window(&self, view: &View) -> (f32, f32) {
        window(&self.volume, view)
    }

    /// The ray-cast settings of `view` at its full frame size.
    pub fn settings(&self, view: &View) -> Result<RaycastSettings, RenderError> {
        settings(&self.volume, self.texture.extent, self.texture.spacing, self.default_iso, view)
    }
}

/// A mesh (or glTF scene) on the GPU, shared by the sessions that show it:
/// physically based deferred shading (the 128-bit G-buffer, forward where
/// the tier cannot hold it) lit by the procedural sky and a sun.
pub struct LoadedMesh {
    /// The catalog name.
    pub name: String,
    /// The uploaded scene.
    pub renderer: SceneRenderer,
    /// Its bounds (the orbit's centre and fit).
    pub bounds: Aabb,
}

impl std::fmt::Debug for LoadedMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedMesh").field("name", &self.name).field("triangles", &self.renderer.triangles).finish()
    }
}

impl LoadedMesh {
    /// Reads `d` (at most `max_bytes`) and uploads it.
    pub fn load(gpu: &Gpu, d: &Dataset, env: &SceneEnvironment, max_bytes: u64) -> Result<Self, RenderError> {
        let err = |why: String| RenderError::Load { name: d.name.clone(), why };
        let opts = mobivis_io::MeshOptions { max_bytes, ..Default::default() };
        let scene = mobivis_io::read_mesh_y_up(&d.path, &opts, None).map_err(|e| err(e.to_string()))?;
        if scene.triangle_count() == 0 {
            return Err(err("the model has no triangles".into()));
        }
        let renderer = SceneRenderer::new(gpu, &scene, Some(env))?;
        Ok(LoadedMesh { name: d.name.clone(), renderer, bounds: scene.bounds() })
    }

    /// The camera of `view`: the orbit around the bounds' centre (azimuth
    /// about +Y from +Z), panned like a volume's.
    pub fn scene_view(&self, view: &View) -> SceneView {
        let o = view.orbit;
        let mut v = SceneView::orbit(&self.bounds, o.azimuth_deg, o.elevation_deg, o.distance * 1.1);
        if view.pan != [0.0, 0.0] {
            let (w, h) = view.size;
            let fwd = (v.target - v.eye).normalize_or(Vec3::NEG_Z);
            let right = fwd.cross(v.up).normalize_or(Vec3::X);
            let up = right.cross(fwd);
            let vh = 2.0 * (v.target - v.eye).length() * (v.fov_y_deg.to_radians() * 0.5).tan();
            let shift = -right * view.pan[0] * vh * (w as f32 / h as f32) + up * view.pan[1] * vh;
            v.eye += shift;
            v.target += shift;
        }
        v
    }
}

/// The light of streamed meshes: the procedural sky baked small on the CPU
/// (64² GGX cube with 5 mips, 64² DFG table) — what `mobivis render scene`
/// uses without `--env`.
pub fn sky_environment() -> SceneEnvironment {
    use mobivis_bake::env as cpu;
    let cube = cpu::build_mips(&cpu::equirect_to_cubemap(&mobivis_data::synthetic::sky(512), 64));
    SceneEnvironment {
        sh9: cpu::project_sh9(&cube),
        ggx: cpu::ggx_prefilter(&cube, 64, 5, 128),
        dfg: (64, cpu::dfg_lut(64, 128)),
    }
}

/// The key light of streamed meshes: a warm sun from the upper right (as
/// `mobivis render scene` lights them).
pub fn sun() -> DirectionalLight {
    DirectionalLight { direction: Vec3::new(0.5, 0.8, 0.3).normalize(), color: Vec3::new(2.0, 1.9, 1.7) }
}

/// The transfer function of `choice` for `vol`: `Auto` is `ct-bone` for a
/// CT, `mr-default` otherwise.
pub fn transfer_function(vol: &Volume, choice: &TfChoice) -> Result<TransferFunction, RenderError> {
    let preset = |name: &str| TransferFunction::preset(name).map_err(|e| RenderError::View(e.to_string()));
    match choice {
        TfChoice::Auto if vol.looks_like_ct() => preset("ct-bone"),
        TfChoice::Auto => preset("mr-default"),
        TfChoice::Preset(name) => preset(name),
        TfChoice::Custom(tf) => Ok((**tf).clone()),
    }
}

/// The grey window of `view`, else the value range of `vol`.
pub fn window(vol: &Volume, view: &View) -> (f32, f32) {
    let (lo, hi) = vol.range();
    view.window.unwrap_or(if hi > lo { (lo, hi) } else { (lo, lo + 1.0) })
}

/// The ray-cast settings of `view` for `vol` held on the GPU with `extent`
/// and `spacing` (those of the texture: a downsampled upload has coarser
/// voxels), at the view's full frame size: the orbit camera fitted to the
/// volume and panned, half-voxel steps, the iso value `default_iso` unless
/// the view sets one.
pub fn settings(
    vol: &Volume,
    extent: Vec3,
    spacing: Vec3,
    default_iso: f32,
    view: &View,
) -> Result<RaycastSettings, RenderError> {
    let (w, h) = view.size;
    let aspect = w as f32 / h as f32;
    let mut camera = Camera::orbit(vol.anatomical_axes(), extent, view.orbit, false, aspect);
    pan(&mut camera, view.pan, aspect);
    Ok(RaycastSettings {
        mode: view.mode,
        camera,
        width: w,
        height: h,
        step: 0.5 * spacing.min_element(),
        step_voxels: 0.5,
        jitter: true,
        window: window(vol, view),
        iso: view.iso.unwrap_or(default_iso),
        iso_color: [0.93, 0.88, 0.78],
        tf: transfer_function(vol, &view.tf)?,
        lighting: Lighting::default(),
        clip: clip(vol, extent, view)?,
        sampling: Default::default(),
    })
}

/// The crop box and planes of `view` (voxel coordinates of `vol` as read)
/// in the volume frame of a box of `extent`.
fn clip(vol: &Volume, extent: Vec3, view: &View) -> Result<Clip, RenderError> {
    let dims = vol.dims().map(|d| d as f32);
    let point = |v: [f32; 3]| (Vec3::from_array(v) / Vec3::from_array(dims) - 0.5) * extent;
    let mut clip = Clip::default();
    if let Some(c) = view.crop {
        clip.crop = Some((point([c[0], c[2], c[4]]), point([c[1], c[3], c[5]])));
    }
    for p in &view.planes {
        let plane = ClipPlane::through(point([p[0], p[1], p[2]]), Vec3::new(p[3], p[4], p[5]))
            .ok_or_else(|| RenderError::View(format!("clip plane {p:?}: the normal must not be zero")))?;
        clip.planes.push(plane);
    }
    Ok(clip)
}

/// Shifts `camera` by `pan` (fractions of the view's width and height at
/// the volume's centre), keeping its direction.
fn pan(camera: &mut Camera, pan: [f32; 2], aspect: f32) {
    if pan == [0.0, 0.0] {
        return;
    }
    let (vw, vh) = match camera.projection {
        mobivis_data::camera::Projection::Orthographic { width, height } => (width, height),
        mobivis_data::camera::Projection::Perspective { fovy_deg } => {
            let h = 2.0 * camera.eye.length() * (fovy_deg.to_radians() * 0.5).tan();
            (h * aspect, h)
        }
    };
    // Dragging the image right moves the camera left.
    camera.eye -= camera.right * pan[0] * vw - camera.up * pan[1] * vh;
}

/// A frame rendered for a session.
#[derive(Debug)]
pub struct Rendered {
    /// RGBA8 pixels, rows top first.
    pub rgba: Vec<u8>,
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// What the quality controller asked for.
    pub plan: FramePlan,
    /// Whether the image is the converged still one.
    pub converged: bool,
    /// Render and read-back time, ms.
    pub render_ms: f64,
}

/// A mesh a session shows: its pipelines (frame resources per size) and camera.
struct MeshShown {
    loaded: Arc<LoadedMesh>,
    pipes: PathPipelines,
    view: Option<SceneView>,
    size: (u32, u32),
}

impl std::fmt::Debug for MeshShown {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MeshShown").field("mesh", &self.loaded.name).field("path", &self.pipes.path()).finish()
    }
}

/// One session's rendering state.
#[derive(Debug, Default)]
pub struct SessionRender {
    /// The volume shown, if a volume is shown.
    pub loaded: Option<Arc<LoadedVolume>>,
    mesh: Option<MeshShown>,
    settings: Option<RaycastSettings>,
    inputs: Option<FrameInputs>,
    qc: Option<QualityController>,
    pr: Option<ProgressiveRenderer>,
    /// A change is waiting for its interactive frame.
    change_pending: bool,
    interacting: bool,
}

impl SessionRender {
    /// Takes the view `view` of the dataset `loaded`: settings rebuilt, the
    /// transfer-function tables and skipping rebuilt when they depend on
    /// what changed, the controller told. An error leaves the previous
    /// state.
    pub fn apply(
        &mut self,
        gpu: &Gpu,
        caster: &VolumeRaycaster,
        loaded: Arc<LoadedVolume>,
        view: &View,
    ) -> Result<(), RenderError> {
        let s = loaded.settings(view)?;
        let same_data = self.loaded.as_ref().is_some_and(|l| Arc::ptr_eq(l, &loaded));
        let old = self.settings.as_ref().filter(|_| same_data);
        let tables_same =
            old.is_some_and(|o| o.mode == s.mode && o.tf == s.tf && o.window == s.window && o.iso == s.iso);
        if !tables_same || self.inputs.is_none() {
            let grid = matches!(s.mode, RenderMode::Composite | RenderMode::Iso).then_some(&loaded.grid);
            self.inputs = Some(FrameInputs::build(gpu, caster, &loaded.texture, &s, grid)?);
        }
        let (w, h) = (s.width, s.height);
        if self.pr.as_ref().is_none_or(|p| (p.output.width, p.output.height) != (w, h)) {
            self.pr = Some(ProgressiveRenderer::new(gpu, w, h)?);
        }
        let qc = self.qc.get_or_insert_with(|| QualityController::new(w, h, view.target_ms as f64));
        qc.target_ms = view.target_ms as f64;
        qc.passes = mobivis_data::quality::MAX_PASSES;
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
        self.loaded = Some(loaded);
        self.mesh = None;
        Ok(())
    }

    /// Takes the view `view` of the mesh `loaded`: its camera, the
    /// controller told of a change (one full-resolution frame when still:
    /// rasterized frames need no refinement passes).
    pub fn apply_mesh(&mut self, gpu: &Gpu, loaded: Arc<LoadedMesh>, view: &View) -> Result<(), RenderError> {
        if self.mesh.as_ref().is_none_or(|m| !Arc::ptr_eq(&m.loaded, &loaded)) {
            let r = &loaded.renderer;
            let deferred = ShadingPath::Deferred {
                layout: mobivis_data::gbuffer::GBufferLayout::Metallic128,
                normals: mobivis_data::gbuffer::NormalEncoding::Oct,
            };
            let pipes = r.pipelines(gpu, deferred).or_else(|_| r.pipelines(gpu, ShadingPath::Forward))?;
            self.mesh = Some(MeshShown { loaded, pipes, view: None, size: (0, 0) });
            (self.loaded, self.settings, self.inputs, self.pr) = (None, None, None, None);
        }
        let Some(m) = self.mesh.as_mut() else { return Ok(()) };
        let sv = m.loaded.scene_view(view);
        let (w, h) = view.size;
        let qc = self.qc.get_or_insert_with(|| QualityController::new(w, h, view.target_ms as f64));
        qc.target_ms = view.target_ms as f64;
        qc.passes = 1;
        if m.size != (w, h) {
            qc.resize(w, h);
            self.change_pending = true;
        } else if m.view != Some(sv) {
            qc.changed();
            self.change_pending = true;
        }
        (m.view, m.size) = (Some(sv), (w, h));
        self.interacting = view.interacting;
        Ok(())
    }

    /// The mesh shown, if a mesh is shown.
    pub fn mesh(&self) -> Option<&Arc<LoadedMesh>> {
        self.mesh.as_ref().map(|m| &m.loaded)
    }

    /// Whether a frame is due: a change not yet shown, or refinement of a
    /// still view (deferred while a gesture is under way, so a pause in a
    /// drag does not queue full-resolution passes ahead of its next move).
    pub fn has_work(&self) -> bool {
        let Some(qc) = &self.qc else { return false };
        self.change_pending || (!self.interacting && !qc.converged())
    }

    /// Renders the next frame the controller plans and reads it back.
    pub fn render(&mut self, gpu: &Gpu, caster: &VolumeRaycaster) -> Result<Option<Rendered>, RenderError> {
        if !self.has_work() {
            return Ok(None);
        }
        if let (Some(m), Some(qc)) = (&self.mesh, &mut self.qc) {
            let Some(view) = m.view else { return Ok(None) };
            let Some(plan) = qc.next_frame() else { return Ok(None) };
            self.change_pending = false;
            let t = Instant::now();
            let lights = [sun()];
            let frame = SceneFrame { view, lights: &lights, points: &[], tonemap: Default::default(), exposure: 1.0 };
            let rgba = m.loaded.renderer.render(gpu, &m.pipes, &frame, plan.width, plan.height)?;
            return Ok(Some(Rendered {
                rgba,
                width: plan.width,
                height: plan.height,
                plan,
                converged: plan.converges(),
                render_ms: t.elapsed().as_secs_f64() * 1e3,
            }));
        }
        let (Some(loaded), Some(s), Some(inputs), Some(qc), Some(pr)) =
            (&self.loaded, &self.settings, &self.inputs, &mut self.qc, &mut self.pr)
        else {
            return Ok(None);
        };
        let Some(plan) = qc.next_frame() else { return Ok(None) };
        self.change_pending = false;
        let t = Instant::now();
        let f = pr.render(gpu, caster, &inputs.for_volume(&loaded.texture), s, &plan)?;
        let target = pr.rendered(&plan);
        let rgba = target.read(gpu)?;
        let (width, height) = (target.width, target.height);
        Ok(Some(Rendered {
            rgba,
            width,
            height,
            plan,
            converged: f.converged,
            render_ms: t.elapsed().as_secs_f64() * 1e3,
        }))
    }

    /// Tells the controller what frame `plan` cost in all (render, read
    /// back, encode), so interactive frames meet the target end to end.
    pub fn report(&mut self, plan: &FramePlan, ms: f64) {
        if let Some(qc) = &mut self.qc {
            qc.report(plan, ms);
        }
    }
}

/// An MPR slice: grey pixels, RGBA8.
#[derive(Debug, Clone)]
pub struct Slice {
    /// RGBA8 pixels.
    pub rgba: Vec<u8>,
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// The voxel slice shown.
    pub index: u32,
    /// Slices along the axis.
    pub count: u32,
}

/// The slice `req` of `vol` in the grey window `window`, resampled
/// (bilinear within the slice) so its longest side is `req.size` pixels
/// with square physical pixels. Orientation is the radiological one for
/// data in LPS order: axial (`z`) with the patient's front at the top,
/// coronal (`y`) and sagittal (`x`) with the head at the top.
pub fn mpr_slice(vol: &Volume, req: &SliceRequest, window: (f32, f32)) -> Slice {
    let dims = vol.dims();
    let sp = vol.spacing();
    let axis = req.axis.min(2);
    // Image columns and rows: voxel axes, and whether rows run down the axis.
    let (ca, ra, flip_rows) = match axis {
        0 => (1, 2, true),
        1 => (0, 2, true),
        _ => (0, 1, false),
    };
    let count = dims[axis];
    let index = ((req.position * count as f32) as u32).min(count - 1);
    let (wmm, hmm) = (dims[ca] as f32 * sp[ca], dims[ra] as f32 * sp[ra]);
    let longest = wmm.max(hmm).max(1e-6);
    let width = ((req.size as f32 * wmm / longest).round() as u32).max(1);
    let height = ((req.size as f32 * hmm / longest).round() as u32).max(1);
    let (lo, hi) = window;
    let inv = 1.0 / (hi - lo).max(1e-12);
    let mut rgba = vec![255u8; (width * height * 4) as usize];
    for py in 0..height {
        let v = (py as f32 + 0.5) / height as f32 * dims[ra] as f32 - 0.5;
        let v = if flip_rows { dims[ra] as f32 - 1.0 - v } else { v };
        for px in 0..width {
            let u = (px as f32 + 0.5) / width as f32 * dims[ca] as f32 - 0.5;
            let at = |cu: i64, cv: i64| {
                let mut p = [0i64; 3];
                p[axis] = index as i64;
                p[ca] = cu;
                p[ra] = cv;
                vol.voxel(p[0], p[1], p[2])
            };
            let (u0, v0) = (u.floor(), v.floor());
            let (fu, fv) = (u - u0, v - v0);
            let (u0, v0) = (u0 as i64, v0 as i64);
            let top = at(u0, v0) * (1.0 - fu) + at(u0 + 1, v0) * fu;
            let bottom = at(u0, v0 + 1) * (1.0 - fu) + at(u0 + 1, v0 + 1) * fu;
            let value = top * (1.0 - fv) + bottom * fv;
            let g = (((value - lo) * inv).clamp(0.0, 1.0) * 255.0).round() as u8;
            let i = ((py * width + px) * 4) as usize;
            rgba[i..i + 3].fill(g);
        }
    }
    Slice { rgba, width, height, index, count }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mobivis_data::VoxelData;

    fn ramp() -> Volume {
        // value = x + 10 y + 100 z on a 4×3×2 grid, spacing 1.
        let mut v = Vec::new();
        for z in 0..2 {
            for y in 0..3 {
                for x in 0..4 {
                    v.push((x + 10 * y + 100 * z) as f32);
                }
            }
        }
        Volume::new([4, 3, 2], Vec3::ONE, VoxelData::F32(v)).unwrap()
    }

    #[test]
    fn an_axial_slice_at_voxel_resolution_shows_the_voxels() {
        let vol = ramp();
        // One pixel per voxel: size = the longest side (4 voxels of x).
        let req = SliceRequest { axis: 2, position: 0.9, window: None, size: 4 };
        let s = mpr_slice(&vol, &req, (0.0, 255.0));
        assert_eq!((s.width, s.height, s.index, s.count), (4, 3, 1, 2));
        for y in 0..3 {
            for x in 0..4 {
                let want = (x + 10 * y + 100) as f32;
                let got = s.rgba[((y * 4 + x) * 4) as usize] as f32;
                assert!((got - want).abs() <= 0.5, "({x},{y}): {got} vs {want}");
            }
        }
    }

    #[test]
    fn coronal_slices_put_the_head_at_the_top_and_keep_the_aspect() {
        let vol = ramp();
        let req = SliceRequest { axis: 1, position: 0.0, window: None, size: 8 };
        let s = mpr_slice(&vol, &req, (0.0, 255.0));
        // x (4 mm) across, z (2 mm) down: 8×4 pixels.
        assert_eq!((s.width, s.height, s.index), (8, 4, 0));
        let top = s.rgba[0] as f32;
        let bottom = s.rgba[((3 * 8) * 4) as usize] as f32;
        assert!(top > 90.0 && bottom < 10.0, "z = 1 (value ≥ 100) on top: {top}, {bottom}");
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
