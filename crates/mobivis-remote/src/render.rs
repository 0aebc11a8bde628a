//! The server's GPU side: datasets loaded once and shared by the sessions
//! that show them, and each session's frames — a volume's through the
//! library's [`VolumeShow`] (the view turned into ray-cast settings, the
//! interaction quality controller choosing each frame's resolution,
//! progressive refinement when still), a mesh's through the scene renderer
//! — plus the MPR slices of the browser's slice view (on the CPU, from the
//! loaded voxels: [`mobivis_data::slices::axis_slice`]).
//!
//! Everything here runs on the server's one render thread, which owns the
//! [`Gpu`]; the network side never touches it.

use std::sync::Arc;
use std::time::Instant;

use glam::Vec3;
use mobivis_data::gpu_volume::{SliceCodec, TexelFormat, VolumeCodec, VolumeRequest};
use mobivis_data::mesh::Aabb;
use mobivis_data::quality::{FramePlan, QualityController};
use mobivis_gpu::{Gpu, GpuError};
use mobivis_render::VolumeRaycaster;
use mobivis_render::scene::{
    DirectionalLight, PathPipelines, SceneEnvironment, SceneFrame, SceneRenderer, SceneView, ShadingPath,
};
pub use mobivis_render::volume::{HISTOGRAM_BINS, LoadedVolume};
use mobivis_render::volume::{ShowError, VolumeShow};

use crate::catalog::{Dataset, Kind};
use crate::session::View;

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

impl From<ShowError> for RenderError {
    fn from(e: ShowError) -> Self {
        match e {
            ShowError::Gpu(g) => RenderError::Gpu(g),
            other => RenderError::View(other.to_string()),
        }
    }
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

/// Reads the catalog's volume `d` (at most `max_bytes` of voxels) and
/// uploads it for the ray caster within the adapter's default budget.
pub fn load_volume(gpu: &Gpu, d: &Dataset, max_bytes: u64) -> Result<LoadedVolume, RenderError> {
    let err = |why: String| RenderError::Load { name: d.name.clone(), why };
    Ok(match d.kind {
        Kind::Volume | Kind::Dicom => {
            let opts = mobivis_io::ReadOptions { max_bytes, raw: None };
            let volume = mobivis_io::read_volume(&d.path, &opts).map_err(|e| err(e.to_string()))?;
            LoadedVolume::upload(gpu, &d.name, volume, &VolumeRequest::default(), &codecs)?
        }
        Kind::BakedVolume => {
            let (asset, _) = mobivis_io::read_mvol(&d.path).map_err(|e| err(e.to_string()))?;
            let codec = match asset.plan.format {
                TexelFormat::Block(c) => codecs(c),
                _ => None,
            };
            let volume = asset.decode(codec.as_deref()).map_err(err)?;
            LoadedVolume::from_asset(gpu, &d.name, &asset, volume, &VolumeRequest::default(), &codecs)?
        }
        Kind::Mesh => return Err(RenderError::View(format!("dataset '{}' is a mesh, not a volume", d.name))),
        Kind::Environment => return Err(RenderError::NotShown(d.name.clone(), "baked environment")),
    })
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
        let o = view.orbit_or_default();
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
    let sky = mobivis_data::synthetic::sky(512);
    let cube = cpu::build_mips(&cpu::equirect_to_cubemap(&sky, 64));
    SceneEnvironment {
        sh9: cpu::project_sh9_equirect(&sky),
        ggx: cpu::ggx_prefilter(&cube, 64, 5, 128),
        dfg: (64, cpu::dfg_lut(64, 128)),
    }
}

/// The key light of streamed meshes: a warm sun from the upper right (as
/// `mobivis render scene` lights them).
pub fn sun() -> DirectionalLight {
    DirectionalLight { direction: Vec3::new(0.5, 0.8, 0.3).normalize(), color: Vec3::new(2.0, 1.9, 1.7) }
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
    volume: VolumeShow,
    mesh: Option<MeshShown>,
    /// The mesh view's controller (a volume's is the [`VolumeShow`]'s).
    qc: Option<QualityController>,
    /// A mesh change is waiting for its frame.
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
        self.volume.apply(gpu, caster, &loaded, view)?;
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
            self.loaded = None;
            self.volume.clear();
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
    /// still view (deferred while a gesture is under way).
    pub fn has_work(&self) -> bool {
        match (&self.mesh, &self.qc) {
            (Some(_), Some(qc)) => self.change_pending || (!self.interacting && !qc.converged()),
            (Some(_), None) => false,
            (None, _) => self.volume.has_work(),
        }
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
        let Some(loaded) = &self.loaded else { return Ok(None) };
        let t = Instant::now();
        let Some(f) = self.volume.render_next(gpu, caster, loaded)? else { return Ok(None) };
        let target = self.volume.rendered(&f.plan).ok_or_else(|| RenderError::View("no frame rendered".into()))?;
        let rgba = target.read(gpu)?;
        let (width, height) = (target.width, target.height);
        Ok(Some(Rendered {
            rgba,
            width,
            height,
            plan: f.plan,
            converged: f.converged,
            render_ms: t.elapsed().as_secs_f64() * 1e3,
        }))
    }

    /// Tells the controller what frame `plan` cost in all (render, read
    /// back, encode), so interactive frames meet the target end to end.
    pub fn report(&mut self, plan: &FramePlan, ms: f64) {
        match &mut self.qc {
            Some(qc) if self.mesh.is_some() => qc.report(plan, ms),
            _ => self.volume.report(plan, ms),
        }
    }
}
