//! The render server: HTTP + WebSocket (axum) on a tokio runtime, one
//! render thread that owns the [`Gpu`] and serves every session in turn.
//!
//! - `GET /?token=T` — the browser client (`web/`: plain HTML, CSS, JS;
//!   nothing from a CDN), its local renderer's package and the datasets'
//!   files for its local mode ([`crate::web`]).
//! - `GET /ws?token=T` — the session's WebSocket (or the token in an
//!   `Authorization: Bearer T` header); the protocol is in
//!   `docs/remote-protocol.md`.
//! - `GET /api/datasets` — the catalog as JSON.
//! - `GET /metrics` — Prometheus text ([`crate::metrics`]).
//!
//! Every request without the token gets 401 before anything else happens.
//!
//! **Scheduling.** The render thread takes the sessions round-robin: each
//! turn renders one frame (one interactive frame or one refinement pass)
//! for the next session that has one due and room under its flow control,
//! so a session refining a still image never holds the GPU while another
//! waits with a moved camera for more than one frame.

use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, Weak};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Bytes;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::serve::ListenerExt;
use futures_util::{SinkExt, StreamExt};
use mobivis_gpu::Gpu;
use mobivis_render::VolumeRaycaster;
use tokio::sync::mpsc;

use crate::auth::Token;
use crate::catalog::Catalog;
use crate::catalog::Kind;
use crate::metrics::Metrics;
use crate::protocol::{DatasetInfo, DatasetMessage, MAX_MESSAGE_BYTES, PROTOCOL_VERSION, ServerMessage};
use crate::render::{LoadedMesh, LoadedVolume, RenderError, SessionRender, load_volume, sky_environment};
use crate::session::{Session, SessionError, TfChoice, View};
use mobivis_render::scene::SceneEnvironment;

/// WebSocket messages over this many bytes close the connection (code
/// 1009); between [`MAX_MESSAGE_BYTES`] and this they get a `too-large`
/// error and the session goes on.
pub const MAX_WS_MESSAGE: usize = 4 * MAX_MESSAGE_BYTES;

/// What `mobivis serve` is asked for.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// The data folder the catalog lists; nothing outside it is read.
    pub data: PathBuf,
    /// Where to listen (loopback by default).
    pub bind: SocketAddr,
    /// The token; `None` makes a random one.
    pub token: Option<Token>,
    /// Sessions at once; more are refused with 503.
    pub max_sessions: usize,
    /// A session silent this long is closed.
    pub idle_timeout: Duration,
    /// The most bytes of voxels a dataset may need.
    pub max_volume_bytes: u64,
    /// The dataset a session shows first (a catalog name); `None`: the
    /// catalog's first volume.
    pub default_dataset: Option<String>,
    /// The static viewer `web/build.sh` wrote (its `pkg/` is the local
    /// renderer the page loads); `None`: the page renders remotely only.
    pub web: Option<PathBuf>,
    /// Whether the page may download a dataset's files to render it on the
    /// device (local mode); `false` keeps the voxels on the server.
    pub share_data: bool,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            data: PathBuf::from("."),
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            token: None,
            max_sessions: 16,
            idle_timeout: Duration::from_secs(15 * 60),
            max_volume_bytes: 4 << 30,
            default_dataset: None,
            web: None,
            share_data: true,
        }
    }
}

/// Why the server did not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ServerError {
    /// The data folder cannot be listed.
    #[error("{0}: {1}")]
    Data(PathBuf, std::io::Error),
    /// The address cannot be bound.
    #[error("cannot listen on {0}: {1}")]
    Bind(SocketAddr, std::io::Error),
    /// The default dataset is not in the catalog.
    #[error("--dataset: {0}")]
    Dataset(crate::catalog::CatalogError),
    /// No token.
    #[error(transparent)]
    Token(#[from] crate::auth::TokenError),
    /// No GPU.
    #[error("gpu: {0}")]
    Gpu(String),
    /// The runtime failed.
    #[error("server: {0}")]
    Runtime(String),
}

/// A message for a session's socket.
#[derive(Debug)]
enum Out {
    Text(String),
    Binary(Vec<u8>),
    Close(u16, &'static str),
}

struct Slot {
    session: Session,
    out: mpsc::UnboundedSender<Out>,
}

#[derive(Default)]
struct HubState {
    sessions: BTreeMap<u64, Slot>,
    next_id: u64,
    shutdown: bool,
}

pub(crate) struct Shared {
    state: Mutex<HubState>,
    wake: Condvar,
    metrics: Metrics,
    pub(crate) catalog: Catalog,
    pub(crate) token: Token,
    pub(crate) config: ServerConfig,
}

impl Shared {
    /// The dataset sessions show first.
    pub(crate) fn default_dataset(&self) -> Option<&str> {
        self.config.default_dataset.as_deref().or(self.catalog.default_volume().map(|d| d.name.as_str()))
    }

    fn lock(&self) -> MutexGuard<'_, HubState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Sends `m` to session `id` (if it is still there).
    fn send(&self, id: u64, m: Out) {
        if let Some(s) = self.lock().sessions.get(&id) {
            let _ = s.out.send(m);
        }
    }

    fn send_json(&self, id: u64, m: &ServerMessage) {
        self.send(id, Out::Text(json(m)));
    }

    fn send_error(&self, id: u64, code: &str, message: String) {
        self.metrics.error(code);
        self.send_json(id, &ServerMessage::Error { code: code.into(), message });
    }
}

fn json(m: &ServerMessage) -> String {
    serde_json::to_string(m).unwrap_or_else(|e| format!(r#"{{"type":"error","code":"internal","message":"{e}"}}"#))
}

/// A started server; dropping it leaves it running until the process ends.
pub struct RunningServer {
    /// The address it listens on.
    pub addr: SocketAddr,
    /// Its token.
    pub token: Token,
    /// The GPU it renders on.
    pub capabilities: mobivis_gpu::Capabilities,
    shared: Arc<Shared>,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    net: Option<std::thread::JoinHandle<Result<(), String>>>,
    render: Option<std::thread::JoinHandle<()>>,
}

impl RunningServer {
    /// The URL to open: `http://ADDR/?token=TOKEN`.
    pub fn url(&self) -> String {
        format!("http://{}/?token={}", self.addr, self.token.as_str())
    }

    /// The static viewer the page's local renderer comes from, if any.
    pub fn web_folder(&self) -> Option<&std::path::Path> {
        self.shared.config.web.as_deref()
    }

    /// The Prometheus text of its metrics now.
    pub fn metrics(&self) -> String {
        self.shared.metrics.render()
    }

    /// The data folder it serves.
    pub fn data(&self) -> &std::path::Path {
        &self.shared.config.data
    }

    /// Sessions connected now.
    pub fn sessions(&self) -> usize {
        self.shared.lock().sessions.len()
    }

    /// Blocks until the server stops (it stops on its own only on an error).
    pub fn wait(mut self) -> Result<(), ServerError> {
        let r = self.net.take().map(|h| h.join());
        self.stop_render();
        match r {
            Some(Ok(Err(e))) => Err(ServerError::Runtime(e)),
            Some(Err(_)) => Err(ServerError::Runtime("the network thread panicked".into())),
            _ => Ok(()),
        }
    }

    /// Stops serving: open sessions are closed, the threads joined.
    pub fn shutdown(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        {
            let st = self.shared.lock();
            for s in st.sessions.values() {
                let _ = s.out.send(Out::Close(1001, "server shutting down"));
            }
        }
        if let Some(h) = self.net.take() {
            let _ = h.join();
        }
        self.stop_render();
    }

    fn stop_render(&mut self) {
        self.shared.lock().shutdown = true;
        self.shared.wake.notify_all();
        if let Some(h) = self.render.take() {
            let _ = h.join();
        }
    }
}

impl Drop for RunningServer {
    fn drop(&mut self) {
        if self.shutdown.is_some() {
            self.stop();
        }
    }
}

/// Starts the server: lists the data folder, binds, opens the GPU (from the
/// environment, as every command does) on the render thread, and serves
/// on a tokio runtime of its own. Returns once it accepts connections.
pub fn start(config: ServerConfig) -> Result<RunningServer, ServerError> {
    let catalog = Catalog::scan(&config.data).map_err(|e| ServerError::Data(config.data.clone(), e))?;
    if let Some(name) = &config.default_dataset {
        catalog.get(name).map_err(ServerError::Dataset)?;
    }
    let token = match &config.token {
        Some(t) => t.clone(),
        None => Token::random()?,
    };
    let listener = std::net::TcpListener::bind(config.bind).map_err(|e| ServerError::Bind(config.bind, e))?;
    let addr = listener.local_addr().map_err(|e| ServerError::Bind(config.bind, e))?;
    listener.set_nonblocking(true).map_err(|e| ServerError::Bind(config.bind, e))?;
    let shared = Arc::new(Shared {
        state: Mutex::new(HubState::default()),
        wake: Condvar::new(),
        metrics: Metrics::default(),
        catalog,
        token: token.clone(),
        config,
    });
    // The render thread opens the GPU and says whether it could.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let sh = shared.clone();
    let render = std::thread::Builder::new()
        .name("mobivis render".into())
        .spawn(move || {
            let opened = Gpu::from_env()
                .map_err(|e| e.to_string())
                .and_then(|gpu| VolumeRaycaster::new(&gpu).map(|c| (gpu, c)).map_err(|e| e.to_string()));
            match opened {
                Ok((gpu, caster)) => {
                    let _ = ready_tx.send(Ok(gpu.capabilities().clone()));
                    render_loop(&sh, &gpu, &caster);
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                }
            }
        })
        .map_err(|e| ServerError::Runtime(e.to_string()))?;
    let capabilities = match ready_rx.recv() {
        Ok(Ok(c)) => c,
        Ok(Err(e)) => return Err(ServerError::Gpu(e)),
        Err(_) => return Err(ServerError::Gpu("the render thread stopped".into())),
    };
    let (shutdown_tx, shutdown_rx) = tokio::sync::oneshot::channel::<()>();
    let app = router(shared.clone());
    let net = std::thread::Builder::new()
        .name("mobivis net".into())
        .spawn(move || -> Result<(), String> {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .map_err(|e| e.to_string())?;
            rt.block_on(async move {
                // No Nagle: a frame status, a camera input or an ack is a
                // small write that must not wait 40 ms for a delayed ACK.
                let listener = tokio::net::TcpListener::from_std(listener).map_err(|e| e.to_string())?.tap_io(|tcp| {
                    let _ = tcp.set_nodelay(true);
                });
                axum::serve(listener, app)
                    .with_graceful_shutdown(async move {
                        let _ = shutdown_rx.await;
                    })
                    .await
                    .map_err(|e| e.to_string())
            })
        })
        .map_err(|e| ServerError::Runtime(e.to_string()))?;
    Ok(RunningServer {
        addr,
        token,
        capabilities,
        shared,
        shutdown: Some(shutdown_tx),
        net: Some(net),
        render: Some(render),
    })
}

fn router(shared: Arc<Shared>) -> Router {
    crate::web::routes(Router::new())
        .route("/api/datasets", get(datasets))
        .route("/metrics", get(metrics))
        .route("/ws", get(ws_upgrade))
        .fallback(|| async { (StatusCode::NOT_FOUND, "404: no such page\n") })
        .layer(middleware::from_fn_with_state(shared.clone(), guard))
        .with_state(shared)
}

/// Refuses requests without the token (401); adds the security headers to
/// every response.
async fn guard(State(sh): State<Arc<Shared>>, req: Request, next: Next) -> Response {
    let query = req.uri().query();
    let auth = req.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok());
    let mut res = if sh.token.admits(query, auth) {
        next.run(req).await
    } else {
        sh.metrics.error("unauthorized");
        let mut r = (
            StatusCode::UNAUTHORIZED,
            "401: a valid token is required: open the URL `mobivis serve` printed (http://ADDR/?token=TOKEN)\n",
        )
            .into_response();
        r.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        r
    };
    let h = res.headers_mut();
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    // The token is in the page's URL: never hand it on as a referrer.
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'self'; script-src 'self' 'wasm-unsafe-eval'; img-src 'self' blob: data:; \
             connect-src 'self' ws: wss:; frame-ancestors 'none'",
        ),
    );
    res
}

fn dataset_infos(c: &Catalog) -> Vec<DatasetInfo> {
    c.datasets()
        .iter()
        .map(|d| DatasetInfo {
            name: d.name.clone(),
            kind: serde_json::to_value(d.kind).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default(),
        })
        .collect()
}

async fn datasets(State(sh): State<Arc<Shared>>) -> Response {
    let body = serde_json::to_string(&dataset_infos(&sh.catalog)).unwrap_or_else(|_| "[]".into());
    ([(header::CONTENT_TYPE, "application/json")], body).into_response()
}

async fn metrics(State(sh): State<Arc<Shared>>) -> Response {
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], sh.metrics.render()).into_response()
}

/// Removes its session when dropped (also when an upgrade never happens).
struct SlotGuard {
    shared: Arc<Shared>,
    id: u64,
}

impl Drop for SlotGuard {
    fn drop(&mut self) {
        if self.shared.lock().sessions.remove(&self.id).is_some() {
            self.shared.metrics.session_closed();
        }
        self.shared.wake.notify_all();
    }
}

async fn ws_upgrade(State(sh): State<Arc<Shared>>, ws: WebSocketUpgrade) -> Response {
    let (id, rx) = {
        let mut st = sh.lock();
        if st.sessions.len() >= sh.config.max_sessions {
            sh.metrics.session_refused();
            return (
                StatusCode::SERVICE_UNAVAILABLE,
                format!("503: the server holds {} sessions, its limit (--max-sessions)\n", sh.config.max_sessions),
            )
                .into_response();
        }
        let (tx, rx) = mpsc::unbounded_channel();
        st.next_id += 1;
        let id = st.next_id;
        st.sessions.insert(id, Slot { session: Session::new(Instant::now()), out: tx });
        (id, rx)
    };
    sh.metrics.session_opened();
    let guard = SlotGuard { shared: sh.clone(), id };
    ws.max_message_size(MAX_WS_MESSAGE).max_frame_size(MAX_WS_MESSAGE).on_upgrade(move |socket| async move {
        run_session(socket, guard, rx).await;
    })
}

/// One session's socket: the reader applies inputs, the writer forwards
/// what the render thread (and the reader's errors) queue.
async fn run_session(socket: WebSocket, guard: SlotGuard, mut rx: mpsc::UnboundedReceiver<Out>) {
    let (sh, id) = (guard.shared.clone(), guard.id);
    let (mut sink, mut stream) = socket.split();
    let hello = ServerMessage::Hello {
        protocol: PROTOCOL_VERSION,
        datasets: dataset_infos(&sh.catalog),
        dataset: sh.default_dataset().map(String::from),
        presets: mobivis_data::transfer::PRESET_NAMES.iter().map(|s| s.to_string()).collect(),
        max_message_bytes: MAX_MESSAGE_BYTES,
    };
    if sink.send(Message::Text(json(&hello).into())).await.is_err() {
        return;
    }
    // The first frame is due without any input.
    sh.wake.notify_all();
    let writer = tokio::spawn(async move {
        while let Some(m) = rx.recv().await {
            let msg = match m {
                Out::Text(t) => Message::Text(t.into()),
                Out::Binary(b) => Message::Binary(Bytes::from(b)),
                Out::Close(code, reason) => {
                    let _ = sink.send(Message::Close(Some(CloseFrame { code, reason: reason.into() }))).await;
                    break;
                }
            };
            if sink.send(msg).await.is_err() {
                break;
            }
        }
    });
    let idle = sh.config.idle_timeout;
    let mut quiet_until = Instant::now();
    loop {
        let next = match tokio::time::timeout(idle, stream.next()).await {
            Err(_) => {
                sh.send(id, Out::Close(1000, "idle timeout"));
                break;
            }
            Ok(n) => n,
        };
        let msg = match next {
            None | Some(Ok(Message::Close(_))) => break,
            Some(Err(_)) => {
                // Over MAX_WS_MESSAGE or a broken frame: close, said why.
                sh.send(id, Out::Close(1009, "message too large or malformed"));
                break;
            }
            Some(Ok(m @ (Message::Text(_) | Message::Binary(_)))) => m,
            Some(Ok(_)) => continue,
        };
        let now = Instant::now();
        let handled = match sh.lock().sessions.get_mut(&id) {
            Some(slot) => match &msg {
                Message::Text(t) => slot.session.receive(t.as_str(), now),
                _ => Err(slot.session.receive_binary(now)),
            },
            None => Ok(()),
        };
        match handled {
            Ok(()) => sh.wake.notify_all(),
            // One `rate-limited` a second: a flood must not make the server
            // queue an answer to each message.
            Err(SessionError::RateLimited) if now < quiet_until => sh.metrics.error("rate-limited"),
            Err(e) => {
                if e == SessionError::RateLimited {
                    quiet_until = now + Duration::from_secs(1);
                }
                sh.send_error(id, e.code(), e.to_string());
            }
        }
    }
    // Let the writer flush what is queued (a close frame, an error).
    drop(guard);
    let _ = tokio::time::timeout(Duration::from_secs(2), writer).await;
}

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

fn pick(st: &mut HubState, renders: &BTreeMap<u64, RenderSlot>, cursor: u64) -> Option<Job> {
    let ids: Vec<u64> = st.sessions.range(cursor + 1..).chain(st.sessions.range(..=cursor)).map(|(k, _)| *k).collect();
    for id in ids {
        let slot = st.sessions.get_mut(&id)?;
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

fn render_loop(sh: &Shared, gpu: &Gpu, caster: &VolumeRaycaster) {
    let mut renders: BTreeMap<u64, RenderSlot> = BTreeMap::new();
    let mut caches = Caches::default();
    let mut cursor = 0u64;
    loop {
        let job = {
            let mut st = sh.lock();
            loop {
                if st.shutdown {
                    return;
                }
                renders.retain(|id, _| st.sessions.contains_key(id));
                if let Some(job) = pick(&mut st, &renders, cursor) {
                    break job;
                }
                st = sh.wake.wait_timeout(st, Duration::from_millis(200)).unwrap_or_else(|e| e.into_inner()).0;
            }
        };
        caches.retain();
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
        sh.send_error(id, e.code(), e.to_string());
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
        caches.meshes.insert(name.to_string(), Arc::downgrade(&l));
        return Ok(Shown::Mesh(l));
    }
    let l = Arc::new(load_volume(gpu, d, max).map_err(fail)?);
    caches.volumes.insert(name.to_string(), Arc::downgrade(&l));
    Ok(Shown::Volume(l))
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
    let mut st = sh.lock();
    if let Some(s) = st.sessions.get_mut(&id) {
        s.session.sent(&ticket, jpeg.len(), now);
        let _ = s.out.send(Out::Text(json(&status)));
        let _ = s.out.send(Out::Binary(jpeg));
    }
}
