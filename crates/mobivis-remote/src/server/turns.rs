//! The render thread's turns: which session goes next (the one that used
//! the thread least lately, among those with a frame or a slice due and
//! room under their flow control), a view turned into loaded data and
//! settings, a frame rendered, encoded and queued, an MPR slice. Datasets
//! are shared by the sessions that show them and dropped when none does;
//! `--gpu-memory` bounds what they hold together.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

use mobivis_gpu::Gpu;
use mobivis_render::VolumeRaycaster;
use mobivis_render::scene::SceneEnvironment;

use super::{HubState, Out, Shared, json};
use crate::catalog::Kind;
use crate::protocol::{DatasetMessage, ServerMessage};
use crate::render::{LoadedMesh, LoadedVolume, RenderError, SessionRender, load_volume, sky_environment};
use crate::session::{TfChoice, View};

/// What the render thread does next.
enum Job {
    /// Render the next frame of a session, first taking its new view.
    Frame(u64, Option<(View, Option<(u64, Instant)>)>),
    /// An MPR slice.
    Slice(u64, crate::session::SliceRequest),
}

/// The render thread's state of one session.
#[derive(Default)]
struct RenderSlot {
    render: SessionRender,
    /// The newest numbered input the next sent frame answers.
    answers: Option<(u64, Instant)>,
    /// A dataset that failed to load (not retried until the view names another).
    failed: Option<String>,
    /// The transfer-function choice last applied.
    tf: Option<crate::session::TfChoice>,
}

/// How long a session used the render thread lately: seconds, decayed
/// with a time constant of [`Usage::TAU_S`]. The next turn goes to the
/// session with work due that used least (round-robin among equals), so a
/// session whose turns are expensive (large slices, large frames) gets the
/// same share of the thread as the others, not more.
#[derive(Default)]
struct Usage {
    used: HashMap<u64, f64>,
    last: Option<Instant>,
}

impl Usage {
    const TAU_S: f64 = 1.0;

    fn charge(&mut self, id: u64, secs: f64, now: Instant) {
        if let Some(last) = self.last {
            let k = (-now.saturating_duration_since(last).as_secs_f64() / Self::TAU_S).exp();
            self.used.values_mut().for_each(|u| *u *= k);
        }
        self.last = Some(now);
        *self.used.entry(id).or_default() += secs;
    }

    fn of(&self, id: u64) -> f64 {
        self.used.get(&id).copied().unwrap_or(0.0)
    }
}

fn pick(st: &mut HubState, renders: &BTreeMap<u64, RenderSlot>, usage: &Usage, cursor: u64) -> Option<Job> {
    let mut ids: Vec<u64> =
        st.sessions.range(cursor + 1..).chain(st.sessions.range(..=cursor)).map(|(k, _)| *k).collect();
    // Least used first; the sort is stable, so equals keep the round-robin order.
    ids.sort_by(|a, b| usage.of(*a).total_cmp(&usage.of(*b)));
    for id in ids {
        let slot = st.sessions.get_mut(&id)?;
        if slot.ended {
            continue;
        }
        let r = renders.get(&id);
        let loaded = r.is_some_and(|r| r.render.loaded.is_some() || r.render.mesh().is_some());
        if loaded && let Some(req) = slot.session.slice.take() {
            return Some(Job::Slice(id, req));
        }
        if !slot.session.may_send() {
            continue;
        }
        if let Some(v) = slot.session.take_view() {
            return Some(Job::Frame(id, Some(v)));
        }
        if r.is_some_and(|r| r.render.has_work()) {
            return Some(Job::Frame(id, None));
        }
    }
    None
}

pub(super) fn render_loop(sh: &Shared, gpu: &Gpu, caster: &VolumeRaycaster) {
    let mut renders: BTreeMap<u64, RenderSlot> = BTreeMap::new();
    let mut caches = Caches::default();
    let mut cursor = 0u64;
    let mut usage = Usage::default();
    loop {
        let job = {
            let mut st = sh.lock();
            loop {
                if st.shutdown {
                    return;
                }
                renders.retain(|id, _| st.sessions.contains_key(id));
                usage.used.retain(|id, _| st.sessions.contains_key(id));
                if let Some(job) = pick(&mut st, &renders, &usage, cursor) {
                    break job;
                }
                st = sh.wake.wait_timeout(st, Duration::from_millis(200)).unwrap_or_else(|e| e.into_inner()).0;
            }
        };
        caches.retain();
        let started = Instant::now();
        let job_id = match &job {
            Job::Frame(id, _) | Job::Slice(id, _) => *id,
        };
        match job {
            Job::Slice(id, req) => {
                cursor = id;
                match renders.get(&id).and_then(|r| r.render.loaded.clone()) {
                    Some(l) => send_slice(sh, id, &l, &req),
                    None => {
                        sh.send_error(id, "not-supported", "MPR slices need a volume; this dataset is a mesh".into())
                    }
                }
            }
            Job::Frame(id, view) => {
                cursor = id;
                let slot = renders.entry(id).or_default();
                if let Some((view, answers)) = view {
                    if answers.is_some() {
                        slot.answers = answers;
                    }
                    take_view(sh, gpu, caster, &mut caches, id, slot, &view);
                }
                frame(sh, gpu, caster, id, slot);
            }
        }
        let now = Instant::now();
        usage.charge(job_id, now.saturating_duration_since(started).as_secs_f64(), now);
    }
}

/// The datasets the render thread holds (weakly: a dataset no session
/// shows is dropped) and the light of meshes (made on first use).
#[derive(Default)]
struct Caches {
    volumes: HashMap<String, Weak<LoadedVolume>>,
    meshes: HashMap<String, Weak<LoadedMesh>>,
    sky: Option<SceneEnvironment>,
}

impl Caches {
    fn retain(&mut self) {
        self.volumes.retain(|_, w| w.strong_count() > 0);
        self.meshes.retain(|_, w| w.strong_count() > 0);
    }
}

/// A dataset loaded for a session.
#[derive(Clone)]
enum Shown {
    Volume(Arc<LoadedVolume>),
    Mesh(Arc<LoadedMesh>),
}

impl Shown {
    fn of(r: &SessionRender) -> Option<Shown> {
        r.loaded.clone().map(Shown::Volume).or_else(|| r.mesh().cloned().map(Shown::Mesh))
    }

    fn name(&self) -> &str {
        match self {
            Shown::Volume(v) => &v.name,
            Shown::Mesh(m) => &m.name,
        }
    }
}

/// Applies a new view: the dataset it names loaded (or shared from the
/// cache), the settings rebuilt; errors go to the session, which keeps
/// showing what it showed.
fn take_view(
    sh: &Shared,
    gpu: &Gpu,
    caster: &VolumeRaycaster,
    caches: &mut Caches,
    id: u64,
    slot: &mut RenderSlot,
    view: &View,
) {
    let Some(name) = view.dataset.as_deref().or(sh.default_dataset()).map(String::from) else {
        sh.send_error(id, "no-dataset", "the data folder holds no volume to show".into());
        return;
    };
    let before = Shown::of(&slot.render);
    let shown = match &before {
        Some(b) if b.name() == name => Some(b.clone()),
        // A dataset that failed is not retried until the view names another.
        _ if slot.failed.as_deref() == Some(name.as_str()) => before.clone(),
        _ => match load(sh, gpu, caches, &name) {
            Ok(l) => {
                slot.failed = None;
                Some(l)
            }
            Err((code, message)) if code == "gpu" => {
                sh.end_session(id, code, message);
                return;
            }
            Err((code, message)) => {
                slot.failed = Some(name);
                sh.send_error(id, code, message);
                before.clone()
            }
        },
    };
    let Some(shown) = shown else { return };
    let new_data = before.as_ref().is_none_or(|b| b.name() != shown.name());
    let applied = match &shown {
        Shown::Volume(v) => slot.render.apply(gpu, caster, v.clone(), view),
        Shown::Mesh(m) => slot.render.apply_mesh(gpu, m.clone(), view),
    };
    if let Err(e) = applied {
        match e {
            RenderError::Gpu(_) => sh.end_session(id, e.code(), e.to_string()),
            e => sh.send_error(id, e.code(), e.to_string()),
        }
        return;
    }
    match &shown {
        _ if new_data => send_dataset(sh, id, &shown, view),
        Shown::Volume(v) if slot.tf.as_ref() != Some(&view.tf) && !matches!(view.tf, TfChoice::Custom(_)) => {
            sh.send_json(id, &ServerMessage::Tf { tf: tf_value(v, &view.tf) });
        }
        _ => {}
    }
    slot.tf = Some(view.tf.clone());
}

fn load(sh: &Shared, gpu: &Gpu, caches: &mut Caches, name: &str) -> Result<Shown, (&'static str, String)> {
    if let Some(l) = caches.volumes.get(name).and_then(Weak::upgrade) {
        return Ok(Shown::Volume(l));
    }
    if let Some(l) = caches.meshes.get(name).and_then(Weak::upgrade) {
        return Ok(Shown::Mesh(l));
    }
    let d = sh.catalog.get(name).map_err(|e| ("dataset", e.to_string()))?;
    let max = sh.config.max_volume_bytes;
    let fail = |e: RenderError| (e.code(), e.to_string());
    if d.kind == Kind::Mesh {
        let sky = caches.sky.get_or_insert_with(sky_environment);
        let l = Arc::new(LoadedMesh::load(gpu, d, sky, max).map_err(fail)?);
        within_gpu_memory(sh, caches, name, mesh_bytes(&l))?;
        caches.meshes.insert(name.to_string(), Arc::downgrade(&l));
        return Ok(Shown::Mesh(l));
    }
    let l = Arc::new(load_volume(gpu, d, max).map_err(fail)?);
    within_gpu_memory(sh, caches, name, l.texture.gpu_bytes())?;
    caches.volumes.insert(name.to_string(), Arc::downgrade(&l));
    Ok(Shown::Volume(l))
}

/// GPU bytes of a mesh's buffers, estimated: three vertices of position,
/// normal, texture coordinate and tangent per triangle.
fn mesh_bytes(m: &LoadedMesh) -> u64 {
    m.renderer.triangles * 3 * 48
}

/// Whether `bytes` more for dataset `name` keep the datasets loaded within
/// `--gpu-memory`; a GPU out-of-memory error when they do not (the dataset
/// just loaded is dropped with it).
fn within_gpu_memory(sh: &Shared, caches: &Caches, name: &str, bytes: u64) -> Result<(), (&'static str, String)> {
    let Some(limit) = sh.config.gpu_memory else { return Ok(()) };
    let held: u64 = caches.volumes.values().filter_map(Weak::upgrade).map(|v| v.texture.gpu_bytes()).sum::<u64>()
        + caches.meshes.values().filter_map(Weak::upgrade).map(|m| mesh_bytes(&m)).sum::<u64>();
    if held.saturating_add(bytes) <= limit {
        return Ok(());
    }
    let mb = |b: u64| format!("{:.1} MB", b as f64 / (1 << 20) as f64);
    let e = mobivis_gpu::GpuError::OutOfMemory {
        context: format!(
            "dataset '{name}': it needs {}, and {} of the server's {} (--gpu-memory) are held by the datasets shown",
            mb(bytes),
            mb(held),
            mb(limit)
        ),
    };
    Err(("gpu", e.to_string()))
}

/// The transfer function of `choice` for `l` in the TF file format.
fn tf_value(l: &LoadedVolume, choice: &TfChoice) -> serde_json::Value {
    l.facts.transfer_function(choice).ok().and_then(|t| serde_json::to_value(t).ok()).unwrap_or_default()
}

fn send_dataset(sh: &Shared, id: u64, shown: &Shown, view: &View) {
    let m = match shown {
        Shown::Volume(l) => {
            DatasetMessage::volume(&l.name, &l.facts, l.volume.spacing(), &l.histogram, view, &l.texture.choice)
        }
        Shown::Mesh(m) => DatasetMessage {
            name: m.name.clone(),
            kind: "mesh".into(),
            triangles: Some(m.renderer.triangles),
            dims: [0; 3],
            spacing: [0.0; 3],
            range: [0.0; 2],
            histogram: vec![],
            tf: serde_json::Value::Null,
            window: [0.0; 2],
            iso: 0.0,
            ct: false,
            path: "mesh: physically based shading, the procedural sky and a sun".into(),
        },
    };
    sh.send_json(id, &ServerMessage::Dataset(m));
}

fn send_slice(sh: &Shared, id: u64, l: &LoadedVolume, req: &crate::session::SliceRequest) {
    let window = req.window.unwrap_or(l.facts.default_window());
    let s = mobivis_data::slices::axis_slice(&l.volume, req, window);
    // Slices are small and grey: high quality costs little.
    match crate::encode::jpeg(&s.rgba, s.width, s.height, 90) {
        Ok(jpeg) => {
            let m = ServerMessage::Slice {
                axis: ["x", "y", "z"][req.axis.min(2)].into(),
                index: s.index,
                count: s.count,
                width: s.width,
                height: s.height,
                bytes: jpeg.len(),
            };
            sh.metrics.slice(jpeg.len());
            sh.send_json(id, &m);
            sh.send(id, Out::Binary(jpeg));
        }
        Err(e) => sh.send_error(id, "encode", e.to_string()),
    }
}

/// Renders the session's next frame; sends it when it is one the client
/// should see (interactive frames, the first full-resolution pass and the
/// converged one — the passes between only accumulate).
fn frame(sh: &Shared, gpu: &Gpu, caster: &VolumeRaycaster, id: u64, slot: &mut RenderSlot) {
    let f = match slot.render.render(gpu, caster) {
        Ok(Some(f)) => f,
        Ok(None) => return,
        Err(e @ RenderError::Gpu(_)) => {
            sh.end_session(id, e.code(), e.to_string());
            return;
        }
        Err(e) => {
            sh.send_error(id, e.code(), e.to_string());
            return;
        }
    };
    let plan = f.plan;
    let show = plan.interactive || plan.sampling.pass == 0 || f.converged;
    if !show {
        slot.render.report(&plan, f.render_ms);
        return;
    }
    let pixels = f.width as u64 * f.height as u64;
    let ticket = {
        let mut st = sh.lock();
        let Some(s) = st.sessions.get_mut(&id) else { return };
        s.session.ticket(plan.interactive, pixels, slot.answers.take())
    };
    let t = Instant::now();
    let jpeg = match crate::encode::jpeg(&f.rgba, f.width, f.height, ticket.quality) {
        Ok(j) => j,
        Err(e) => {
            sh.send_error(id, "encode", e.to_string());
            return;
        }
    };
    let encode_ms = t.elapsed().as_secs_f64() * 1e3;
    slot.render.report(&plan, f.render_ms + encode_ms);
    let now = Instant::now();
    let latency_ms = ticket.latency_ms(now);
    let status = ServerMessage::Frame {
        frame: ticket.frame,
        width: f.width,
        height: f.height,
        bytes: jpeg.len(),
        quality: ticket.quality,
        render_ms: f.render_ms,
        encode_ms,
        interactive: plan.interactive,
        pass: if plan.interactive { 0 } else { plan.sampling.pass },
        converged: f.converged,
        input_seq: ticket.input_seq,
        latency_ms,
        format: "jpeg".into(),
    };
    sh.metrics.frame(plan.interactive, jpeg.len(), f.render_ms, encode_ms, latency_ms);
    let cap = sh.config.max_queued_bytes;
    let mut st = sh.lock();
    if let Some(s) = st.sessions.get_mut(&id) {
        s.session.sent(&ticket, jpeg.len(), now);
        s.push(Out::Text(json(&status)), cap, &sh.metrics);
        s.push(Out::Binary(jpeg), cap, &sh.metrics);
    }
}
