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
//! **Scheduling.** Each turn of the render thread renders one frame (one
//! interactive frame or one refinement pass) or one MPR slice, for a
//! session that has one due and room under its flow control: the one that
//! used the thread least lately (round-robin among equals). A session
//! refining a still image never holds the GPU while another waits with a
//! moved camera for more than one turn, and a session whose turns are
//! expensive gets the same share of the thread as the others, not more.

use std::collections::BTreeMap;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Bytes;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::serve::ListenerExt;
use futures_util::{SinkExt, StreamExt};
use mobivis_gpu::Gpu;
use mobivis_render::VolumeRaycaster;
use tokio::sync::mpsc;

mod turns;

use crate::auth::Token;
use crate::catalog::Catalog;
use crate::limits::{AuthLimiter, QueueMeter};
use crate::metrics::Metrics;
use crate::protocol::{DatasetInfo, MAX_MESSAGE_BYTES, PROTOCOL_VERSION, ServerMessage};
use crate::session::{Session, SessionError};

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
    /// Bytes of GPU memory the datasets loaded at once may take (volume
    /// textures, mesh buffers); a load past it is a GPU out-of-memory
    /// error, which ends that session. `None`: no limit but the device's.
    pub gpu_memory: Option<u64>,
    /// Bytes a session may have queued unsent before it is closed (1008).
    pub max_queued_bytes: usize,
    /// Behind a reverse proxy: take the client's address (for the
    /// wrong-token limit) from the proxy's `X-Real-IP` header.
    pub trust_proxy: bool,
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
            gpu_memory: None,
            max_queued_bytes: crate::limits::MAX_QUEUED_BYTES,
            trust_proxy: false,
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

impl Out {
    /// Bytes it holds (what the session's queue cap counts).
    fn len(&self) -> usize {
        match self {
            Out::Text(t) => t.len(),
            Out::Binary(b) => b.len(),
            Out::Close(..) => 0,
        }
    }
}

struct Slot {
    session: Session,
    out: mpsc::UnboundedSender<Out>,
    /// Bytes queued on `out` and not yet written to the socket.
    meter: QueueMeter,
    /// Closed by the server (a GPU error, a queue over its cap): nothing
    /// more is rendered or queued for it.
    ended: bool,
}

impl Slot {
    /// Queues `m` unless the session's unsent bytes would pass `cap`; then
    /// the session is closed with 1008 instead (once).
    fn push(&mut self, m: Out, cap: usize, metrics: &Metrics) {
        if self.ended {
            return;
        }
        let n = m.len();
        if matches!(m, Out::Close(..)) || self.meter.take(n, cap) {
            if self.out.send(m).is_err() {
                self.meter.give(n);
            }
            return;
        }
        metrics.error("slow-client");
        self.end(Out::Close(1008, "client too slow: too much unsent"));
    }

    /// Ends the session from the server's side with `close`.
    fn end(&mut self, close: Out) {
        self.ended = true;
        let _ = self.out.send(close);
    }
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
    auth: AuthLimiter,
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

    /// Sends `m` to session `id` (if it is still there), within its queue cap.
    fn send(&self, id: u64, m: Out) {
        let cap = self.config.max_queued_bytes;
        if let Some(s) = self.lock().sessions.get_mut(&id) {
            s.push(m, cap, &self.metrics);
        }
    }

    /// Ends session `id` after a failure of the server's (a GPU error):
    /// the error message, then a close (1011); the other sessions go on.
    fn end_session(&self, id: u64, code: &str, message: String) {
        tracing_line(id, &message);
        self.send_error(id, code, message);
        if let Some(s) = self.lock().sessions.get_mut(&id) {
            s.end(Out::Close(1011, "the server failed on this session (GPU error)"));
        }
    }

    /// The Prometheus text: the counters, and the bytes queued unsent now.
    fn metrics_text(&self) -> String {
        let queued: usize = self.lock().sessions.values().map(|s| s.meter.queued()).sum();
        let mut t = self.metrics.render();
        t.push_str(&format!(
            "# HELP mobivis_queued_bytes Bytes queued for the sessions' sockets and not yet written.\n\
             # TYPE mobivis_queued_bytes gauge\nmobivis_queued_bytes {queued}\n"
        ));
        t
    }

    fn send_json(&self, id: u64, m: &ServerMessage) {
        self.send(id, Out::Text(json(m)));
    }

    fn send_error(&self, id: u64, code: &str, message: String) {
        self.metrics.error(code);
        self.send_json(id, &ServerMessage::Error { code: code.into(), message });
    }
}

/// A session's end on the server's side, on standard error (the server
/// has no other log).
fn tracing_line(id: u64, message: &str) {
    eprintln!("mobivis serve: session {id} ended: {message}");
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
        self.shared.metrics_text()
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
        auth: AuthLimiter::default(),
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
                    turns::render_loop(&sh, &gpu, &caster);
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
                axum::serve(listener, app.into_make_service_with_connect_info::<SocketAddr>())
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

/// The address a request comes from: the peer's, or behind a trusted
/// proxy the one its `X-Real-IP` (else the last `X-Forwarded-For`) names.
fn client_ip(sh: &Shared, req: &Request) -> Option<IpAddr> {
    let peer = req.extensions().get::<ConnectInfo<SocketAddr>>().map(|c| c.0.ip());
    if !sh.config.trust_proxy {
        return peer;
    }
    let h = req.headers();
    let real = h.get("x-real-ip").and_then(|v| v.to_str().ok()).and_then(|v| v.trim().parse().ok());
    let forwarded = || {
        let v = h.get("x-forwarded-for")?.to_str().ok()?;
        v.rsplit(',').next()?.trim().parse().ok()
    };
    real.or_else(forwarded).or(peer)
}

/// Refuses requests without the token (401) and, from an address that sent
/// too many wrong ones lately, every request (429 with `Retry-After`,
/// [`crate::limits`]); adds the security headers to every response.
async fn guard(State(sh): State<Arc<Shared>>, req: Request, next: Next) -> Response {
    let ip = client_ip(&sh, &req);
    let now = Instant::now();
    let query = req.uri().query();
    let auth = req.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok());
    let blocked = ip.and_then(|ip| sh.auth.blocked(ip, now));
    let mut res = if let Some(wait) = blocked {
        sh.metrics.error("auth-rate-limited");
        let secs = wait.as_secs_f64().ceil().max(1.0) as u64;
        let mut r = (
            StatusCode::TOO_MANY_REQUESTS,
            format!("429: too many wrong tokens from this address: retry in {secs} s\n"),
        )
            .into_response();
        if let Ok(v) = HeaderValue::from_str(&secs.to_string()) {
            r.headers_mut().insert(header::RETRY_AFTER, v);
        }
        r
    } else if sh.token.admits(query, auth) {
        next.run(req).await
    } else {
        if let Some(ip) = ip {
            sh.auth.failed(ip, now);
        }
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
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], sh.metrics_text()).into_response()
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
        let slot = Slot { session: Session::new(Instant::now()), out: tx, meter: QueueMeter::default(), ended: false };
        st.sessions.insert(id, slot);
        (id, rx)
    };
    sh.metrics.session_opened();
    let guard = SlotGuard { shared: sh.clone(), id };
    let meter = sh.lock().sessions.get(&id).map(|s| s.meter.clone()).unwrap_or_default();
    ws.max_message_size(MAX_WS_MESSAGE).max_frame_size(MAX_WS_MESSAGE).on_upgrade(move |socket| async move {
        run_session(socket, guard, rx, meter).await;
    })
}

/// One session's socket: the reader applies inputs, the writer forwards
/// what the render thread (and the reader's errors) queue.
async fn run_session(socket: WebSocket, guard: SlotGuard, mut rx: mpsc::UnboundedReceiver<Out>, meter: QueueMeter) {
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
    // The writer says when it stops (a close it sent, a dead socket), so
    // the reader stops waiting for a client that will not answer.
    let writer_done = Arc::new(tokio::sync::Notify::new());
    let done = writer_done.clone();
    let writer = tokio::spawn(async move {
        while let Some(m) = rx.recv().await {
            let n = m.len();
            let msg = match m {
                Out::Text(t) => Message::Text(t.into()),
                Out::Binary(b) => Message::Binary(Bytes::from(b)),
                Out::Close(code, reason) => {
                    let _ = sink.send(Message::Close(Some(CloseFrame { code, reason: reason.into() }))).await;
                    break;
                }
            };
            let sent = sink.send(msg).await;
            meter.give(n);
            if sent.is_err() {
                break;
            }
        }
        done.notify_one();
    });
    let idle = sh.config.idle_timeout;
    let mut quiet_until = Instant::now();
    loop {
        let next = tokio::select! {
            n = tokio::time::timeout(idle, stream.next()) => n,
            _ = writer_done.notified() => break,
        };
        let next = match next {
            Err(_) => {
                sh.send(id, Out::Close(1000, "idle timeout"));
                break;
            }
            Ok(n) => n,
        };
        let msg = match next {
            None | Some(Ok(Message::Close(_))) => break,
            Some(Err(e)) => {
                // Over MAX_WS_MESSAGE or a broken frame: close, said why.
                sh.send(id, ws_error_close(&e.to_string()));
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

/// The close for a WebSocket error (from its text: axum's WebSocket
/// library is not ours to match on): too large 1009, text that is not
/// UTF-8 1007, any other broken frame 1002.
fn ws_error_close(e: &str) -> Out {
    if e.contains("Space limit exceeded") || e.contains("too long") {
        Out::Close(1009, "message too large")
    } else if e.contains("UTF-8") {
        Out::Close(1007, "text that is not UTF-8")
    } else {
        Out::Close(1002, "malformed WebSocket frame")
    }
}
