//! What the server tests share: a data folder, a server on an ephemeral
//! loopback port, a WebSocket client and its events.

#![allow(dead_code)] // each test binary uses some of it

use std::io::{Read, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use mobivis_remote::auth::Token;
use mobivis_remote::server::{RunningServer, ServerConfig};
use serde_json::{Value, json};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::{self, Message};
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

pub(crate) const TOKEN: &str = "test-token-0123456789abcdef";

/// A data folder with one phantom volume (48³ Shepp-Logan, NRRD float).
pub(crate) fn data_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mobivis-remote-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    mobivis_io::write_nrrd_f32(&dir.join("phantom.nrrd"), &phantom()).unwrap();
    std::fs::write(dir.join("cube.obj"), CUBE_OBJ).unwrap();
    dir
}

/// A unit cube, 12 triangles, outward winding.
pub(crate) const CUBE_OBJ: &str = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 4 8 7\nf 4 7 3\nf 1 5 8\nf 1 8 4\nf 2 3 7\nf 2 7 6\n";

pub(crate) fn phantom() -> mobivis_data::Volume {
    mobivis_data::synthetic::shepp_logan(48)
}

/// A server on an ephemeral loopback port, or `None` (skipped) without a GPU.
pub(crate) fn server(tag: &str, f: impl FnOnce(&mut ServerConfig)) -> Option<RunningServer> {
    mobivis_gpu::test_gpu()?;
    let mut c = ServerConfig {
        data: data_dir(tag),
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        token: Some(Token::new(TOKEN).unwrap()),
        ..Default::default()
    };
    f(&mut c);
    Some(mobivis_remote::server::start(c).expect("server starts"))
}

pub(crate) type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

pub(crate) async fn connect(addr: SocketAddr) -> Ws {
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws?token={TOKEN}")).await.expect("connects");
    ws
}

/// What the server sent, a frame or slice status joined to its image.
#[derive(Debug)]
pub(crate) enum Event {
    /// A JSON message.
    Json(Value),
    /// A frame or slice status and its image.
    Image(Value, Vec<u8>),
    /// The connection closed (with its close code).
    Closed(Option<u16>),
}

pub(crate) async fn next(ws: &mut Ws) -> Event {
    let read = async {
        loop {
            match ws.next().await {
                None => return Event::Closed(None),
                Some(Err(_)) => return Event::Closed(None),
                Some(Ok(Message::Close(c))) => return Event::Closed(c.map(|c| c.code.into())),
                Some(Ok(Message::Text(t))) => {
                    let v: Value = serde_json::from_str(t.as_str()).expect("the server sends JSON text");
                    if v["type"] == "frame" || v["type"] == "slice" {
                        match ws.next().await {
                            Some(Ok(Message::Binary(b))) => return Event::Image(v, b.to_vec()),
                            other => panic!("a {} status is followed by its image, not {other:?}", v["type"]),
                        }
                    }
                    return Event::Json(v);
                }
                Some(Ok(_)) => continue,
            }
        }
    };
    tokio::time::timeout(Duration::from_secs(60), read).await.expect("the server answers within 60 s")
}

pub(crate) async fn send(ws: &mut Ws, v: Value) {
    ws.send(Message::Text(v.to_string().into())).await.unwrap();
}

/// Reads until `want` matches, acking frames on the way; returns the match.
pub(crate) async fn until(ws: &mut Ws, mut want: impl FnMut(&Event) -> bool) -> Event {
    loop {
        let e = next(ws).await;
        if let Event::Image(s, _) = &e
            && s["type"] == "frame"
        {
            send(ws, json!({"type": "ack", "frame": s["frame"]})).await;
        }
        if want(&e) {
            return e;
        }
        if let Event::Closed(c) = e {
            panic!("closed ({c:?}) before the expected message");
        }
    }
}

pub(crate) fn http_status(addr: SocketAddr, path: &str, auth: Option<&str>) -> (u16, String) {
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    let auth = auth.map(|t| format!("Authorization: Bearer {t}\r\n")).unwrap_or_default();
    write!(s, "GET {path} HTTP/1.1\r\nHost: {addr}\r\n{auth}Connection: close\r\n\r\n").unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    let code = text.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    (code, text)
}

pub(crate) fn ws_refusal(addr: SocketAddr, url: &str, header: Option<&str>) -> u16 {
    let mut req = format!("ws://{addr}{url}").into_client_request().unwrap();
    if let Some(h) = header {
        req.headers_mut().insert("Authorization", h.parse().unwrap());
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    match rt.block_on(tokio_tungstenite::connect_async(req)) {
        Ok(_) => 101,
        Err(tungstenite::Error::Http(r)) => r.status().as_u16(),
        Err(e) => panic!("{e}"),
    }
}

/// This process's resident memory, bytes (`VmRSS`; 0 where there is no
/// `/proc`).
pub(crate) fn rss_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

/// The value of the metric line that starts with `name ` (or `name{…} `).
pub(crate) fn metric(text: &str, name: &str) -> Option<f64> {
    text.lines().find(|l| l.starts_with(name) && !l.starts_with('#')).and_then(|l| l.rsplit(' ').next()?.parse().ok())
}
