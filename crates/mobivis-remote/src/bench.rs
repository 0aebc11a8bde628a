//! `mobivis bench remote`: a server on loopback and WebSocket clients that
//! drag like a user (camera moves at [`INPUT_HZ`], every frame acked), then
//! let go; measured from both ends.
//!
//! 1. **One session** at the asked size: the converged still image first
//!    (warm-up), then a drag of `drag_s` seconds (interactive frames), then
//!    the release (refinement until converged). Per frame: the server's
//!    render + encode ms and the bytes; per numbered input: the
//!    client-measured input-to-frame latency.
//! 2. **Sessions at ≥ 10 fps**: 1, 2, 3… sessions drag at once for
//!    `probe_s` seconds each; the largest count whose slowest session still
//!    received ≥ 10 interactive frames per second. [`probe`] runs this
//!    phase against several servers (`--servers N`), the sessions spread
//!    over them.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

use std::net::SocketAddr;

use crate::server::RunningServer;

/// Camera inputs per second of a scripted drag.
pub const INPUT_HZ: f64 = 30.0;
/// The frame rate a session must keep to count as held.
pub const MIN_FPS: f64 = 10.0;

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Frame size.
    pub width: u32,
    /// Frame size.
    pub height: u32,
    /// Seconds of the one-session drag.
    pub drag_s: f64,
    /// Seconds each session count is probed.
    pub probe_s: f64,
    /// The most sessions probed.
    pub max_sessions: usize,
}

/// What a phase measured (frames as the client received them).
#[derive(Debug, Clone, Default)]
pub struct Phase {
    /// Server render + encode ms of each frame.
    pub ms: Vec<f64>,
    /// JPEG bytes of each frame.
    pub bytes: Vec<usize>,
    /// Client-measured input-to-frame latencies, ms.
    pub latency_ms: Vec<f64>,
    /// The same, as the server measured them (arrival to send), ms.
    pub server_latency_ms: Vec<f64>,
    /// Frame sizes seen, pixels.
    pub pixels: Vec<u64>,
    /// Seconds the phase took.
    pub seconds: f64,
}

/// The bench's figures.
#[derive(Debug, Clone, Default)]
pub struct BenchResult {
    /// The drag.
    pub interactive: Phase,
    /// The release: refinement to the converged image.
    pub still: Phase,
    /// ms from the release to the converged frame, client-measured.
    pub converge_ms: f64,
    /// `(sessions, slowest session's fps)` of each probe.
    pub probes: Vec<(usize, f64)>,
    /// The most sessions that each kept [`MIN_FPS`].
    pub max_sessions_at_10fps: usize,
}

/// The `p`-quantile of `v` (nearest rank; NaN when empty).
pub fn percentile(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return f64::NAN;
    }
    s[((s.len() - 1) as f64 * p).round() as usize]
}

type Ws = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

struct Client {
    ws: Ws,
    seq: u64,
    sent: HashMap<u64, Instant>,
    azimuth: f64,
}

/// A frame as the client saw it.
struct Got {
    status: Value,
    at: Instant,
}

impl Client {
    async fn connect(addr: SocketAddr, token: &str, width: u32, height: u32) -> Result<Self, String> {
        let url = format!("ws://{addr}/ws?token={token}");
        // No Nagle on the client either (a browser's WebSocket sets none).
        let (ws, _) =
            tokio_tungstenite::connect_async_with_config(url, None, true).await.map_err(|e| format!("connect: {e}"))?;
        let mut c = Client { ws, seq: 0, sent: HashMap::new(), azimuth: 30.0 };
        c.send(json!({"type": "quality", "width": width, "height": height, "target_ms": 50})).await?;
        Ok(c)
    }

    async fn send(&mut self, v: Value) -> Result<(), String> {
        self.ws.send(Message::Text(v.to_string().into())).await.map_err(|e| format!("send: {e}"))
    }

    async fn move_camera(&mut self) -> Result<(), String> {
        self.seq += 1;
        self.sent.insert(self.seq, Instant::now());
        self.azimuth += 2.0;
        let m = json!({"type": "camera", "azimuth": self.azimuth, "elevation": 15, "seq": self.seq});
        self.send(m).await
    }

    /// The next frame (acked), or `None` when `deadline` passes first.
    async fn frame(&mut self, deadline: Instant) -> Result<Option<Got>, String> {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let m = match tokio::time::timeout(left, self.ws.next()).await {
                Err(_) => return Ok(None),
                Ok(None) => return Err("the server closed the session".into()),
                Ok(Some(m)) => m.map_err(|e| format!("receive: {e}"))?,
            };
            let Message::Text(t) = m else { continue };
            let v: Value = serde_json::from_str(t.as_str()).map_err(|e| e.to_string())?;
            match v["type"].as_str() {
                Some("frame") => {
                    // Its JPEG follows.
                    let _ = self.ws.next().await;
                    let at = Instant::now();
                    self.send(json!({"type": "ack", "frame": v["frame"]})).await?;
                    return Ok(Some(Got { status: v, at }));
                }
                Some("error") => return Err(format!("server error: {v}")),
                _ => {}
            }
        }
    }

    fn record(&mut self, g: &Got, phase: &mut Phase) {
        let s = &g.status;
        phase.ms.push(s["render_ms"].as_f64().unwrap_or(0.0) + s["encode_ms"].as_f64().unwrap_or(0.0));
        phase.bytes.push(s["bytes"].as_u64().unwrap_or(0) as usize);
        phase.pixels.push(s["width"].as_u64().unwrap_or(0) * s["height"].as_u64().unwrap_or(0));
        if let Some(l) = s["latency_ms"].as_f64() {
            phase.server_latency_ms.push(l);
        }
        if let Some(q) = s["input_seq"].as_u64() {
            if let Some(t) = self.sent.remove(&q) {
                phase.latency_ms.push(g.at.saturating_duration_since(t).as_secs_f64() * 1e3);
            }
            self.sent.retain(|&k, _| k > q);
        }
    }

    /// Frames until the still image converges (or `timeout`).
    async fn converge(&mut self, timeout: Duration, mut phase: Option<&mut Phase>) -> Result<(), String> {
        let deadline = Instant::now() + timeout;
        while let Some(g) = self.frame(deadline).await? {
            // A drag's last interactive frame may land after the release.
            if let Some(p) = phase.as_deref_mut()
                && g.status["interactive"] == false
            {
                self.record(&g, p);
            }
            if g.status["converged"] == true {
                return Ok(());
            }
        }
        Err(format!("no converged frame within {timeout:?}"))
    }

    /// Drags for `secs`: a camera move every 1/[`INPUT_HZ`] s, frames
    /// recorded into `phase` as they come.
    async fn drag(&mut self, secs: f64, phase: &mut Phase) -> Result<(), String> {
        self.send(json!({"type": "interact", "active": true})).await?;
        let start = Instant::now();
        let end = start + Duration::from_secs_f64(secs);
        let period = Duration::from_secs_f64(1.0 / INPUT_HZ);
        let mut next_input = start;
        while Instant::now() < end {
            if Instant::now() >= next_input {
                self.move_camera().await?;
                next_input += period;
            }
            let until = next_input.min(end);
            if let Some(g) = self.frame(until).await? {
                self.record(&g, phase);
            }
        }
        phase.seconds = start.elapsed().as_secs_f64();
        // The last move's frame, so the release is answered by a still one.
        let deadline = Instant::now() + Duration::from_secs(5);
        while !self.sent.is_empty() {
            match self.frame(deadline).await? {
                Some(g) => self.record(&g, phase),
                None => break,
            }
        }
        // The release is numbered: the first still frame answers it.
        self.seq += 1;
        self.sent.clear();
        self.sent.insert(self.seq, Instant::now());
        self.send(json!({"type": "interact", "active": false, "seq": self.seq})).await
    }
}

fn runtime() -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| e.to_string())
}

/// Runs the bench against `server`; see the module docs.
pub fn run(server: &RunningServer, c: &BenchConfig) -> Result<BenchResult, String> {
    let (addr, token) = (server.addr, server.token.as_str());
    runtime()?.block_on(async {
        let mut r = BenchResult::default();
        let settle = Duration::from_secs(120);
        let mut one = Client::connect(addr, token, c.width, c.height).await?;
        one.converge(settle, None).await?;
        one.drag(c.drag_s, &mut r.interactive).await?;
        let released = Instant::now();
        one.converge(settle, Some(&mut r.still)).await?;
        r.converge_ms = released.elapsed().as_secs_f64() * 1e3;
        r.still.seconds = r.converge_ms / 1e3;
        drop(one);
        (r.probes, r.max_sessions_at_10fps) = probe_sessions(&[addr], token, c).await?;
        Ok(r)
    })
}

/// Phase 2 alone, against several servers that share `token` (the
/// processes of a scale-out): `n` sessions spread round-robin over
/// `servers`, as a proxy would, for `n` = 1, 2, 3… Returns each probe
/// `(sessions, slowest session's fps)` and the most sessions that each kept
/// [`MIN_FPS`].
pub fn probe(servers: &[SocketAddr], token: &str, c: &BenchConfig) -> Result<(Vec<(usize, f64)>, usize), String> {
    runtime()?.block_on(probe_sessions(servers, token, c))
}

async fn probe_sessions(
    servers: &[SocketAddr],
    token: &str,
    c: &BenchConfig,
) -> Result<(Vec<(usize, f64)>, usize), String> {
    let settle = Duration::from_secs(120);
    let (mut probes, mut held) = (Vec::new(), 0);
    for n in 1..=c.max_sessions {
        let mut clients = Vec::with_capacity(n);
        for k in 0..n {
            clients.push(Client::connect(servers[k % servers.len()], token, c.width, c.height).await?);
        }
        for cl in clients.iter_mut() {
            cl.converge(settle, None).await?;
        }
        let probe_s = c.probe_s;
        let tasks: Vec<_> = clients
            .into_iter()
            .map(|mut cl| {
                tokio::spawn(async move {
                    let mut p = Phase::default();
                    cl.drag(probe_s, &mut p).await.map(|()| p.ms.len() as f64 / p.seconds.max(1e-9))
                })
            })
            .collect();
        let mut slowest = f64::INFINITY;
        for t in tasks {
            slowest = slowest.min(t.await.map_err(|e| e.to_string())??);
        }
        probes.push((n, slowest));
        if slowest < MIN_FPS {
            break;
        }
        held = n;
    }
    Ok((probes, held))
}
