//! The server under abuse and faults, on loopback, bounded in time and
//! count: slow consumers (one that never acks, one that reads at 10 KB/s,
//! one that asks for slices and never reads), 1,000 connect / disconnect
//! cycles half of them reset mid-frame, malformed WebSocket frames, wrong
//! tokens from one address, and a GPU out-of-memory error in one session.
//! In each, what the others see is measured too. `MOBIVIS_REMOTE_CYCLES`
//! changes the number of cycles.

mod common;

use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::{Context, Poll, ready};
use std::time::{Duration, Instant};

use common::*;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadBuf};
use tokio::net::{TcpSocket, TcpStream};
use tokio_tungstenite::tungstenite::Message;

/// A TCP stream that reads at most `bytes_per_s`.
struct Throttled {
    inner: TcpStream,
    bytes_per_s: f64,
    start: Instant,
    read: u64,
    sleep: Option<Pin<Box<tokio::time::Sleep>>>,
}

impl Throttled {
    async fn connect(addr: SocketAddr, bytes_per_s: f64) -> Self {
        let s = TcpSocket::new_v4().unwrap();
        // A small receive buffer, so the kernel does not read ahead for us.
        s.set_recv_buffer_size(8 << 10).unwrap();
        let inner = s.connect(addr).await.unwrap();
        Throttled { inner, bytes_per_s, start: Instant::now(), read: 0, sleep: None }
    }
}

impl AsyncRead for Throttled {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        let this = &mut *self;
        let budget = loop {
            let allowed = (this.start.elapsed().as_secs_f64() * this.bytes_per_s) as u64;
            if allowed > this.read {
                break allowed - this.read;
            }
            let wait = Duration::from_secs_f64((this.read + 512 - allowed) as f64 / this.bytes_per_s);
            let sleep = this.sleep.get_or_insert_with(|| Box::pin(tokio::time::sleep(wait)));
            ready!(sleep.as_mut().poll(cx));
            this.sleep = None;
        };
        let mut tmp = vec![0u8; (budget as usize).min(buf.remaining()).min(2048)];
        let mut rb = ReadBuf::new(&mut tmp);
        ready!(Pin::new(&mut this.inner).poll_read(cx, &mut rb))?;
        let n = rb.filled().len();
        buf.put_slice(&tmp[..n]);
        this.read += n as u64;
        Poll::Ready(Ok(()))
    }
}

impl AsyncWrite for Throttled {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, b: &[u8]) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, b)
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// One test at a time: each measures frame rates that a test beside it
/// (on the same two cores) would change.
static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

fn text(v: Value) -> Message {
    Message::Text(v.to_string().into())
}

/// A well-behaved client for `secs`: a camera move every 50 ms, every
/// frame acked. Returns (frames per second, p95 input-to-frame latency ms).
async fn polite(addr: SocketAddr, secs: f64) -> (f64, f64) {
    let (mut sink, mut stream) = connect(addr).await.split();
    sink.send(text(json!({"type": "quality", "width": 160, "height": 120, "target_ms": 50}))).await.unwrap();
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    let (mut seq, mut frames) = (0u64, 0u64);
    let mut sent = std::collections::HashMap::new();
    let mut latencies = Vec::new();
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < secs {
        tokio::select! {
            _ = tick.tick() => {
                seq += 1;
                sent.insert(seq, Instant::now());
                sink.send(text(json!({"type": "camera", "azimuth": seq as f64 * 3.0, "elevation": 10, "seq": seq})))
                    .await
                    .unwrap();
            }
            m = stream.next() => match m {
                Some(Ok(Message::Text(t))) => {
                    let v: Value = serde_json::from_str(t.as_str()).unwrap();
                    if v["type"] == "frame" {
                        frames += 1;
                        sink.send(text(json!({"type": "ack", "frame": v["frame"]}))).await.unwrap();
                        if let Some(t) = v["input_seq"].as_u64().and_then(|q| sent.remove(&q)) {
                            latencies.push(t.elapsed().as_secs_f64() * 1e3);
                        }
                    }
                    assert_ne!(v["type"], "error", "the polite client: {v}");
                }
                Some(Ok(_)) => {}
                other => panic!("the polite client was dropped: {other:?}"),
            }
        }
    }
    sink.send(Message::Close(None)).await.ok();
    latencies.sort_by(f64::total_cmp);
    let p95 = latencies.get((latencies.len().max(1) - 1) * 95 / 100).copied().unwrap_or(f64::NAN);
    (frames as f64 / secs, p95)
}

/// Samples `mobivis_queued_bytes` and the process's RSS every 250 ms for
/// `secs` or until `stop` is set; returns the samples (seconds, queued, RSS).
fn sample_memory(
    srv: &mobivis_remote::server::RunningServer,
    secs: f64,
    stop: Arc<AtomicBool>,
) -> impl std::future::Future<Output = Vec<(f64, f64, f64)>> + use<> {
    let metrics = {
        let addr = srv.addr;
        move || http_status(addr, "/metrics", Some(TOKEN)).1
    };
    async move {
        let mut out = Vec::new();
        let start = Instant::now();
        while start.elapsed().as_secs_f64() < secs && !stop.load(Ordering::Relaxed) {
            let t = tokio::task::spawn_blocking(metrics).await.unwrap();
            let q = metric(&t, "mobivis_queued_bytes").unwrap_or(f64::NAN);
            out.push((start.elapsed().as_secs_f64(), q, rss_bytes() as f64));
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        out
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_consumers_neither_grow_the_server_nor_slow_the_others() {
    let _serial = SERIAL.lock().await;
    let Some(srv) = server("slow", |_| {}) else { return };
    let addr = srv.addr;
    let (fps_alone, p95_alone) = polite(addr, 4.0).await;

    // 1. Never acks (reads everything): two frames, then nothing is rendered for it.
    let never_acks = tokio::spawn(async move {
        let mut ws = connect(addr).await;
        ws.send(text(json!({"type": "quality", "width": 320, "height": 240}))).await.unwrap();
        let mut frames = 0;
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(6) {
            tokio::select! {
                _ = tick.tick() => {
                    let az = start.elapsed().as_secs_f64() * 30.0;
                    ws.send(text(json!({"type": "camera", "azimuth": az, "elevation": 0}))).await.unwrap();
                }
                m = ws.next() => if let Some(Ok(Message::Text(t))) = m && t.as_str().contains("\"type\":\"frame\"") {
                    frames += 1;
                }
            }
        }
        frames
    });
    // 2. Reads at 10 KB/s and acks what it has read: flow control keeps
    //    the server from queueing more than two frames for it.
    let ten_kb = tokio::spawn(async move {
        let s = Throttled::connect(addr, 10e3).await;
        let (mut ws, _) =
            tokio_tungstenite::client_async(format!("ws://{addr}/ws?token={TOKEN}"), s).await.expect("connects");
        ws.send(text(json!({"type": "quality", "width": 320, "height": 240}))).await.unwrap();
        let (mut frames, mut bytes) = (0u64, 0u64);
        let start = Instant::now();
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        while start.elapsed() < Duration::from_secs(6) {
            tokio::select! {
                _ = tick.tick() => {
                    let az = start.elapsed().as_secs_f64() * 30.0;
                    ws.send(text(json!({"type": "camera", "azimuth": az, "elevation": 0}))).await.unwrap();
                }
                m = ws.next() => match m {
                    Some(Ok(Message::Text(t))) => {
                        let v: Value = serde_json::from_str(t.as_str()).unwrap();
                        if v["type"] == "frame" {
                            frames += 1;
                            bytes += v["bytes"].as_u64().unwrap();
                            ws.send(text(json!({"type": "ack", "frame": v["frame"]}))).await.unwrap();
                        }
                    }
                    Some(Ok(_)) => {}
                    other => panic!("the 10 KB/s client was dropped: {other:?}"),
                }
            }
        }
        (frames, bytes as f64 / start.elapsed().as_secs_f64())
    });
    let memory = tokio::spawn(sample_memory(&srv, 6.5, Arc::default()));
    let (fps_with, p95_with) = polite(addr, 6.0).await;
    let frames_never_acked = never_acks.await.unwrap();
    let (frames_10kb, rate_10kb) = ten_kb.await.unwrap();
    let memory = memory.await.unwrap();
    let max_queued = memory.iter().map(|m| m.1).fold(0.0, f64::max);
    let rss: Vec<f64> = memory.iter().map(|m| m.2 / 1e6).collect();
    println!("slow consumers:");
    println!(
        "  polite client alone: {fps_alone:.1} fps, p95 {p95_alone:.0} ms; beside them: {fps_with:.1} fps, p95 {p95_with:.0} ms"
    );
    println!(
        "  never acks: {frames_never_acked} frames in 6 s; 10 KB/s reader: {frames_10kb} frames, {rate_10kb:.0} B/s"
    );
    println!("  the largest queue {max_queued:.0} B");
    println!(
        "  memory curve (s, queued KB, RSS MB): {}",
        memory
            .iter()
            .map(|(t, q, r)| format!("({t:.1}, {:.0}, {:.0})", q / 1e3, r / 1e6))
            .collect::<Vec<_>>()
            .join(" ")
    );
    assert!(frames_never_acked <= 2, "flow control: {frames_never_acked} frames without an ack");
    assert!(frames_10kb >= 1 && rate_10kb < 12e3, "{frames_10kb} frames at {rate_10kb:.0} B/s");
    // Two frames of 320×240 at most.
    assert!(max_queued <= 200e3, "{max_queued} bytes queued");
    assert!(rss.last().unwrap() - rss[0] < 64.0, "RSS {:.0} → {:.0} MB", rss[0], rss.last().unwrap());
    // Flow control keeps both from costing the render thread much: the
    // 10 KB/s reader's few frames are all they take. Measured: 41.7 fps
    // beside them, 39.2 alone (lavapipe); 26.3 and 32.0 (llvmpipe GL, a
    // build running beside) — the frame rates of a shared 2-core machine
    // move by 15 %.
    assert!(fps_with > 0.7 * fps_alone, "{fps_with:.1} fps beside slow clients, {fps_alone:.1} alone");
    srv.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_asks_for_slices_and_never_reads_is_closed_at_its_queue_cap() {
    let _serial = SERIAL.lock().await;
    const CAP: usize = 256 << 10;
    let Some(srv) = server("hoard", |c| c.max_queued_bytes = CAP) else { return };
    let addr = srv.addr;
    let (fps_alone, _) = polite(addr, 3.0).await;
    // Asks for large slices (they are not flow-controlled) and never
    // reads: once the kernel's buffers are full its queue reaches the cap
    // and the server closes it.
    let hoarder = tokio::spawn(async move {
        let s = TcpSocket::new_v4().unwrap();
        s.set_recv_buffer_size(8 << 10).unwrap();
        let tcp = s.connect(addr).await.unwrap();
        let (ws, _) =
            tokio_tungstenite::client_async(format!("ws://{addr}/ws?token={TOKEN}"), tcp).await.expect("connects");
        let (mut sink, stream) = ws.split();
        let start = Instant::now();
        for i in 0..2000u32 {
            let position = f64::from(i % 48) / 47.0;
            let slice = json!({"type": "slice", "axis": "z", "position": position, "size": 2048});
            if sink.send(text(slice)).await.is_err() || start.elapsed() > Duration::from_secs(40) {
                break;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        // Sends fail once the server has closed and reset the connection.
        drop(stream);
        start.elapsed().as_secs_f64()
    });
    let stop = Arc::new(AtomicBool::new(false));
    let memory = tokio::spawn(sample_memory(&srv, 45.0, stop.clone()));
    let (fps_with, _) = polite(addr, 5.0).await;
    let hoarder_s = hoarder.await.unwrap();
    stop.store(true, Ordering::Relaxed);
    let memory = memory.await.unwrap();
    let max_queued = memory.iter().map(|m| m.1).fold(0.0, f64::max);
    let m = srv.metrics();
    println!(
        "slice hoarder closed after {hoarder_s:.1} s; the largest queue {max_queued:.0} B (cap {CAP}); a polite client \
         beside it {fps_with:.1} fps, alone {fps_alone:.1}"
    );
    assert!(metric(&m, "mobivis_errors_total{code=\"slow-client\"}") == Some(1.0), "the hoarder was closed: {m}");
    assert!(hoarder_s < 40.0, "closed before its 40 s were up");
    // The cap plus one 2048² slice.
    assert!(max_queued <= (CAP + (1 << 20)) as f64, "{max_queued} bytes queued");
    // The render thread is shared fairly: the hoarder's expensive turns
    // take half of it, not more (18.6 fps beside it, 36.7 alone; without
    // the fair share, round-robin turns gave it 8 fps beside 1024² slices
    // and two slow clients).
    assert!(fps_with > 0.4 * fps_alone, "{fps_with:.1} fps beside the hoarder, {fps_alone:.1} alone");
    srv.shutdown();
}

/// A raw HTTP/1.1 WebSocket upgrade; returns the stream after the 101.
async fn raw_upgrade(addr: SocketAddr) -> TcpStream {
    let mut s = TcpStream::connect(addr).await.unwrap();
    let req = format!(
        "GET /ws?token={TOKEN} HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
    );
    s.write_all(req.as_bytes()).await.unwrap();
    let mut head = Vec::new();
    let mut b = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        assert_eq!(s.read(&mut b).await.unwrap(), 1, "the upgrade answer is cut off");
        head.push(b[0]);
    }
    assert!(head.starts_with(b"HTTP/1.1 101"), "{}", String::from_utf8_lossy(&head));
    s
}

/// A client frame, masked with a zero key unless `masked` is false.
fn frame(first: u8, payload: &[u8], masked: bool) -> Vec<u8> {
    let mut f = vec![first];
    let m = if masked { 0x80 } else { 0 };
    match payload.len() {
        n if n < 126 => f.push(m | n as u8),
        n if n < 65536 => {
            f.push(m | 126);
            f.extend((n as u16).to_be_bytes());
        }
        n => {
            f.push(m | 127);
            f.extend((n as u64).to_be_bytes());
        }
    }
    if masked {
        f.extend([0, 0, 0, 0]);
    }
    f.extend(payload);
    f
}

/// Reads until the server closes (EOF, reset, or a close frame);
/// returns the close code when one came, within `limit`.
async fn closed_within(s: &mut TcpStream, limit: Duration) -> Option<Option<u16>> {
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let read = async {
        loop {
            match s.read(&mut buf).await {
                Ok(0) | Err(_) => return None,
                Ok(n) => got.extend(&buf[..n]),
            }
            // A server frame: no mask; find a close frame (opcode 8).
            let mut at = 0;
            while at + 2 <= got.len() {
                let (op, len) = (got[at] & 0x0F, usize::from(got[at + 1] & 0x7F));
                let (hdr, len) = match len {
                    126 if at + 4 <= got.len() => (4, usize::from(u16::from_be_bytes([got[at + 2], got[at + 3]]))),
                    127 if at + 10 <= got.len() => {
                        (10, u64::from_be_bytes(got[at + 2..at + 10].try_into().unwrap()) as usize)
                    }
                    126 | 127 => break,
                    n => (2, n),
                };
                if at + hdr + len > got.len() {
                    break;
                }
                if op == 8 {
                    let p = &got[at + hdr..at + hdr + len];
                    return Some((p.len() >= 2).then(|| u16::from_be_bytes([p[0], p[1]])));
                }
                at += hdr + len;
            }
        }
    };
    match tokio::time::timeout(limit, read).await {
        Ok(Some(code)) => Some(code),
        Ok(None) => Some(None),
        Err(_) => None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_websocket_frames_get_a_clean_close_and_the_others_go_on() {
    let _serial = SERIAL.lock().await;
    let Some(srv) = server("frames", |_| {}) else { return };
    let addr = srv.addr;
    let mut good = connect(addr).await;
    send(&mut good, json!({"type": "quality", "width": 64, "height": 48})).await;
    until(&mut good, |e| matches!(e, Event::Image(..))).await;
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("an unmasked client frame", frame(0x81, br#"{"type":"mode","mode":"mip"}"#, false)),
        ("reserved bits set", frame(0xC1, b"{}", true)),
        ("an unknown opcode", frame(0x83, b"{}", true)),
        ("a continuation without a start", frame(0x80, b"{}", true)),
        ("a ping of 200 bytes (control frames are at most 125)", {
            let mut f = vec![0x89, 0x80 | 126];
            f.extend(200u16.to_be_bytes());
            f.extend([0, 0, 0, 0]);
            f.extend([0u8; 200]);
            f
        }),
        ("a fragmented ping", frame(0x09, b"x", true)),
        ("text that is not UTF-8", frame(0x81, &[0xFF, 0xFE, 0xFD], true)),
        ("a frame claiming 2^62 bytes", {
            let mut f = vec![0x82, 0x80 | 127];
            f.extend((1u64 << 62).to_be_bytes());
            f.extend([0, 0, 0, 0, 1, 2, 3]);
            f
        }),
        ("a header cut off, then silence and EOF", vec![0x81]),
    ];
    for (what, bytes) in cases {
        let before = srv.sessions();
        let mut s = raw_upgrade(addr).await;
        s.write_all(&bytes).await.unwrap();
        if bytes.len() == 1 {
            s.shutdown().await.unwrap();
        }
        let closed = closed_within(&mut s, Duration::from_secs(5)).await;
        assert!(closed.is_some(), "{what}: the server neither closed nor answered in 5 s");
        if let Some(Some(code)) = closed {
            assert!([1002, 1007, 1008, 1009].contains(&code), "{what}: close code {code}");
        }
        drop(s);
        let t = Instant::now();
        while srv.sessions() > before && t.elapsed() < Duration::from_secs(3) {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        assert!(srv.sessions() <= before, "{what}: its session is still there");
        println!("{what}: closed ({closed:?})");
    }
    // The good session still answers a numbered input.
    send(&mut good, json!({"type": "camera", "azimuth": 33, "elevation": 3, "seq": 7})).await;
    until(&mut good, |e| matches!(e, Event::Image(s, _) if s["input_seq"] == 7)).await;
    assert_eq!(srv.sessions(), 1);
    srv.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_thousand_connects_half_reset_mid_frame_leave_nothing_behind() {
    let _serial = SERIAL.lock().await;
    let Some(srv) = server("cycles", |_| {}) else { return };
    let addr = srv.addr;
    let n: usize = std::env::var("MOBIVIS_REMOTE_CYCLES").ok().and_then(|s| s.parse().ok()).unwrap_or(1000);
    let cycle = move |i: usize| async move {
        let mut ws = connect(addr).await;
        if i.is_multiple_of(2) {
            // Polite: a close right after the hello.
            let _ = next(&mut ws).await;
            let _ = ws.close(None).await;
            return;
        }
        // Mid-frame: the frame's status has come, its JPEG has not been
        // read; then a TCP reset (SO_LINGER 0).
        ws.send(text(json!({"type": "quality", "width": 64, "height": 48}))).await.unwrap();
        loop {
            match ws.next().await {
                Some(Ok(Message::Text(t))) if t.as_str().contains("\"type\":\"frame\"") => break,
                Some(Ok(_)) => {}
                other => panic!("cycle {i}: {other:?}"),
            }
        }
        if let tokio_tungstenite::MaybeTlsStream::Plain(tcp) = ws.get_ref() {
            tcp.set_zero_linger().unwrap();
        }
        drop(ws);
    };
    // A warm-up, so the allocator and the caches have their size.
    for i in 0..20 {
        cycle(i).await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let rss_before = rss_bytes();
    let start = Instant::now();
    let mut tasks = tokio::task::JoinSet::new();
    for i in 0..n {
        while tasks.len() >= 8 {
            tasks.join_next().await.unwrap().expect("a cycle failed");
        }
        tasks.spawn(cycle(i));
    }
    while let Some(r) = tasks.join_next().await {
        r.expect("a cycle failed");
    }
    let took = start.elapsed().as_secs_f64();
    let t = Instant::now();
    while srv.sessions() > 0 && t.elapsed() < Duration::from_secs(10) {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    let rss_after = rss_bytes();
    let m = srv.metrics();
    println!(
        "{n} cycles (half reset mid-frame) in {took:.1} s: RSS {:.0} → {:.0} MB, sessions left {}",
        rss_before as f64 / 1e6,
        rss_after as f64 / 1e6,
        srv.sessions()
    );
    assert_eq!(srv.sessions(), 0, "every session is gone");
    assert_eq!(metric(&m, "mobivis_sessions "), Some(0.0), "{m}");
    assert_eq!(metric(&m, "mobivis_sessions_total "), Some((n + 20) as f64), "{m}");
    assert_eq!(metric(&m, "mobivis_queued_bytes "), Some(0.0), "{m}");
    // 9 MB measured (the allocator's pools).
    assert!(rss_after < rss_before + (32 << 20), "RSS grew {:.0} MB", (rss_after - rss_before) as f64 / 1e6);
    // And the server still serves.
    let mut ws = connect(addr).await;
    until(&mut ws, |e| matches!(e, Event::Image(..))).await;
    srv.shutdown();
}

/// An HTTP GET from the loopback address `from` (127.0.0.x): (status, the
/// `Retry-After` header).
async fn get_from(from: [u8; 4], addr: SocketAddr, path: &str) -> (u16, Option<u64>) {
    let s = TcpSocket::new_v4().unwrap();
    s.bind(SocketAddr::from((from, 0))).unwrap();
    let mut tcp = s.connect(addr).await.unwrap();
    let req = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    tcp.write_all(req.as_bytes()).await.unwrap();
    let mut text = String::new();
    tcp.read_to_string(&mut text).await.unwrap();
    let code = text.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let retry = text
        .lines()
        .find_map(|l| l.to_ascii_lowercase().strip_prefix("retry-after:").map(|v| v.trim().to_string()))
        .and_then(|v| v.parse().ok());
    (code, retry)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wrong_tokens_from_one_address_are_rate_limited_and_others_are_not() {
    let _serial = SERIAL.lock().await;
    let Some(srv) = server("guess", |_| {}) else { return };
    let addr = srv.addr;
    let (guesser, user) = ([127, 0, 0, 2], [127, 0, 0, 1]);
    let limit = mobivis_remote::limits::AUTH_FAILURES;
    for i in 0..limit {
        let (code, _) = get_from(guesser, addr, &format!("/api/datasets?token=guess-{i:020}")).await;
        assert_eq!(code, 401, "guess {i} is refused as a wrong token");
    }
    let (code, retry) = get_from(guesser, addr, "/api/datasets?token=one-more-guess-0000000").await;
    assert_eq!(code, 429, "over the limit");
    let retry = retry.expect("a Retry-After header");
    assert!((1..=60).contains(&retry), "Retry-After {retry}");
    // Even the right token waits, from that address (else a guess's answer
    // would still say whether it was right).
    assert_eq!(get_from(guesser, addr, &format!("/api/datasets?token={TOKEN}")).await.0, 429);
    // Another address is not affected: HTTP and a session.
    assert_eq!(get_from(user, addr, &format!("/api/datasets?token={TOKEN}")).await.0, 200);
    let mut ws = connect(addr).await;
    until(&mut ws, |e| matches!(e, Event::Image(..))).await;
    let m = srv.metrics();
    assert_eq!(metric(&m, "mobivis_errors_total{code=\"unauthorized\"}"), Some(f64::from(limit)), "{m}");
    assert_eq!(metric(&m, "mobivis_errors_total{code=\"auth-rate-limited\"}"), Some(2.0), "{m}");
    srv.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_gpu_out_of_memory_ends_that_session_and_the_others_go_on() {
    let _serial = SERIAL.lock().await;
    // 1 MiB of GPU memory: the 48³ phantom fits, a 128³ volume does not.
    let Some(srv) = server("oom", |c| {
        c.gpu_memory = Some(1 << 20);
        c.default_dataset = Some("phantom".into());
        let big = mobivis_data::synthetic::shepp_logan(128);
        mobivis_io::write_nrrd_f32(&c.data.join("big.nrrd"), &big).unwrap();
    }) else {
        return;
    };
    let addr = srv.addr;
    let mut a = connect(addr).await;
    send(&mut a, json!({"type": "quality", "width": 64, "height": 48})).await;
    until(&mut a, |e| matches!(e, Event::Image(..))).await;
    let mut b = connect(addr).await;
    until(&mut b, |e| matches!(e, Event::Image(..))).await;
    send(&mut b, json!({"type": "dataset", "name": "big"})).await;
    let e = until(&mut b, |e| matches!(e, Event::Json(v) if v["type"] == "error")).await;
    let Event::Json(err) = e else { unreachable!() };
    println!("the session that asked for too much: {err}");
    assert_eq!(err["code"], "gpu", "{err}");
    let msg = err["message"].as_str().unwrap();
    assert!(msg.contains("out of memory") && msg.contains("--gpu-memory") && msg.contains("'big'"), "{msg}");
    let closed = loop {
        match next(&mut b).await {
            Event::Closed(c) => break c,
            Event::Image(s, _) => send(&mut b, json!({"type": "ack", "frame": s["frame"]})).await,
            Event::Json(_) => {}
        }
    };
    assert_eq!(closed, Some(1011), "a close that says the server failed");
    // The other session goes on.
    send(&mut a, json!({"type": "camera", "azimuth": 12, "elevation": 4, "seq": 3})).await;
    until(&mut a, |e| matches!(e, Event::Image(s, _) if s["input_seq"] == 3)).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(srv.sessions(), 1);
    assert!(metric(&srv.metrics(), "mobivis_errors_total{code=\"gpu\"}") == Some(1.0));
    srv.shutdown();
}
