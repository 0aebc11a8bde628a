//! The render server end to end on loopback, with a Rust WebSocket client
//! (tokio-tungstenite): auth, the first frame, what it shows against the
//! CPU reference, bad input, the session cap, idle timeouts, and 16
//! sessions at once for 30 s (`MOBIVIS_REMOTE_SOAK_S` to change). Slow,
//! abusive and vanishing clients are in `abuse.rs`.

mod common;

use std::collections::HashMap;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

use common::*;
use futures_util::{SinkExt, StreamExt};
use mobivis_remote::session::View;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

#[test]
fn a_wrong_or_missing_token_gets_401_on_http_and_on_the_websocket() {
    let Some(srv) = server("auth", |_| {}) else { return };
    let a = srv.addr;
    for path in ["/", "/app.js", "/metrics", "/api/datasets", "/nothing-here"] {
        assert_eq!(http_status(a, path, None).0, 401, "{path} without a token");
        assert_eq!(http_status(a, &format!("{path}?token=wrong-token-0000000000"), None).0, 401, "{path}");
        assert_eq!(http_status(a, path, Some("wrong-token-0000000000")).0, 401, "{path} with a wrong header");
    }
    let (code, page) = http_status(a, &format!("/?token={TOKEN}"), None);
    assert_eq!(code, 200);
    assert!(page.contains(&format!("app.js?token={TOKEN}")), "the page hands the token on");
    assert!(page.to_ascii_lowercase().contains("referrer-policy: no-referrer"));
    let (code, metrics) = http_status(a, "/metrics", Some(TOKEN));
    assert_eq!(code, 200);
    assert!(metrics.contains("mobivis_sessions 0"));
    let (code, list) = http_status(a, "/api/datasets", Some(TOKEN));
    assert!(code == 200 && list.contains(r#"{"name":"phantom","kind":"volume"}"#), "{list}");
    assert!(!list.contains(std::env::temp_dir().to_string_lossy().as_ref()), "paths never leave the server");
    // The WebSocket upgrade: token in the URL or the header, else 401.
    assert_eq!(ws_refusal(a, "/ws", None), 401);
    assert_eq!(ws_refusal(a, "/ws?token=wrong-token-0000000000", None), 401);
    assert_eq!(ws_refusal(a, "/ws", Some("Bearer wrong-token-0000000000")), 401);
    assert_eq!(ws_refusal(a, "/ws", Some(&format!("Bearer {TOKEN}"))), 101);
    assert_eq!(ws_refusal(a, &format!("/ws?token={TOKEN}"), None), 101);
    srv.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_sends_nothing_gets_a_first_frame_of_the_default_dataset() {
    let Some(srv) = server("first", |_| {}) else { return };
    let mut ws = connect(srv.addr).await;
    let Event::Json(hello) = next(&mut ws).await else { panic!("hello first") };
    assert_eq!((hello["type"].as_str(), hello["protocol"].as_u64()), (Some("hello"), Some(1)));
    assert_eq!(hello["dataset"], "phantom");
    let Event::Json(d) = next(&mut ws).await else { panic!("then the dataset") };
    assert_eq!((d["type"].as_str(), d["name"].as_str()), (Some("dataset"), Some("phantom")));
    assert_eq!(d["dims"], json!([48, 48, 48]));
    assert_eq!(d["histogram"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).sum::<u64>(), 48 * 48 * 48);
    let Event::Image(f, jpeg) = next(&mut ws).await else { panic!("then a frame") };
    assert_eq!(f["frame"], 1);
    assert_eq!(f["bytes"].as_u64().unwrap() as usize, jpeg.len());
    let img = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg).expect("a JPEG").to_rgb8();
    assert_eq!(
        (img.width() as u64, img.height() as u64),
        (f["width"].as_u64().unwrap(), f["height"].as_u64().unwrap())
    );
    // The first frame is interactive (reduced); the default view is 1280×720.
    assert!(f["interactive"].as_bool().unwrap() && img.width() < 1280 && img.width() * 9 == img.height() * 16);
    srv.shutdown();
}

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let mse = a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).powi(2)).sum::<f64>() / a.len() as f64;
    10.0 * (255.0f64 * 255.0 / mse.max(1e-12)).log10()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_converged_frame_matches_the_cpu_reference() {
    let Some(srv) = server("reference", |_| {}) else { return };
    let mut ws = connect(srv.addr).await;
    send(&mut ws, json!({"type": "quality", "width": 96, "height": 72, "seq": 1})).await;
    send(&mut ws, json!({"type": "camera", "azimuth": 40, "elevation": 20, "distance": 0.9, "seq": 2})).await;
    let mut last_seq = None;
    let e = until(&mut ws, |e| match e {
        Event::Image(s, _) if s["type"] == "frame" => {
            if !s["input_seq"].is_null() {
                last_seq = s["input_seq"].as_u64();
            }
            last_seq == Some(2) && s["converged"] == true && s["width"] == 96
        }
        _ => false,
    })
    .await;
    let Event::Image(status, jpeg) = e else { unreachable!() };
    assert!(status["quality"].as_u64().unwrap() >= 90, "the still frame is high quality: {status}");
    let got = image::load_from_memory(&jpeg).unwrap().to_rgb8().into_raw();
    // The reference: the CPU ray caster at the lattice the four passes
    // sample together (step / 4).
    let vol = phantom();
    let view = View {
        size: (96, 72),
        orbit: Some(mobivis_data::Orbit { azimuth_deg: 40.0, elevation_deg: 20.0, distance: 0.9 }),
        ..View::default()
    };
    let facts = mobivis_data::view::VolumeFacts::of(&vol);
    let mut s = view.settings(&facts, &mobivis_data::view::Geometry::of(&vol)).unwrap();
    s.step /= 4.0;
    s.step_voxels /= 4.0;
    let reference: Vec<u8> =
        mobivis_bake::raycast::render(&vol, &s).chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    let db = psnr(&got, &reference);
    println!("converged server frame vs CPU reference: {db:.1} dB");
    // 45.2 dB on every backend and tier (JPEG at q92, the GPU's
    // filtering); a camera 10° off gives 31 dB.
    assert!(db > 38.0, "{db:.1} dB");
    srv.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_messages_get_an_error_and_the_session_survives() {
    let Some(srv) = server("garbage", |_| {}) else { return };
    let mut ws = connect(srv.addr).await;
    send(&mut ws, json!({"type": "quality", "width": 64, "height": 48})).await;
    let cases: Vec<(Message, &str)> = vec![
        (Message::Text("{".into()), "bad-json"),
        (Message::Text("\"hello\"".into()), "bad-message"),
        (Message::Text(r#"{"type":"camera","azimuth":"left","elevation":0}"#.into()), "bad-message"),
        (Message::Text(r#"{"type":"teleport"}"#.into()), "bad-message"),
        (Message::Text(r#"{"type":"camera","azimuth":0,"elevation":200}"#.into()), "out-of-range"),
        (Message::Text(r#"{"type":"quality","width":99999,"height":10}"#.into()), "out-of-range"),
        (Message::Binary(vec![1u8, 2, 3].into()), "binary"),
        (Message::Text(format!(r#"{{"type":"mode","mode":"{}"}}"#, "x".repeat(300_000)).into()), "too-large"),
        (Message::Text(r#"{"type":"dataset","name":"../../etc/passwd"}"#.into()), "out-of-range"),
        (Message::Text(r#"{"type":"dataset","name":"/etc/passwd"}"#.into()), "out-of-range"),
        (Message::Text(r#"{"type":"dataset","name":"no-such-thing"}"#.into()), "dataset"),
        (Message::Text(r#"{"type":"ack","frame":12345}"#.into()), "unknown-ack"),
    ];
    for (m, code) in cases {
        let shown = format!("{m:?}").chars().take(80).collect::<String>();
        ws.send(m).await.unwrap();
        let e = until(&mut ws, |e| matches!(e, Event::Json(v) if v["type"] == "error")).await;
        let Event::Json(v) = e else { unreachable!() };
        assert_eq!(v["code"], code, "{shown}: {v}");
        assert!(!v["message"].as_str().unwrap().is_empty());
        if code == "out-of-range" && shown.contains("passwd") {
            assert!(v["message"].as_str().unwrap().contains("no paths"), "{v}");
        }
    }
    // A flood of 1000 bad messages: the first ones (the burst of 240) get
    // their error, then one `rate-limited`, then nothing is queued for them.
    for _ in 0..1000 {
        ws.send(Message::Text("{".into())).await.unwrap();
    }
    let (mut errors, mut limited) = (0, 0);
    let quiet = Instant::now() + Duration::from_millis(1500);
    while let Ok(e) = tokio::time::timeout(quiet.saturating_duration_since(Instant::now()), next(&mut ws)).await {
        match e {
            Event::Json(v) if v["code"] == "rate-limited" => limited += 1,
            Event::Json(v) if v["code"] == "bad-json" => errors += 1,
            Event::Image(s, _) => send(&mut ws, json!({"type": "ack", "frame": s["frame"]})).await,
            Event::Closed(c) => panic!("closed by the flood ({c:?})"),
            _ => {}
        }
    }
    println!("flood of 1000: {errors} bad-json answers, {limited} rate-limited");
    // The burst (240, shared with the messages before) and the refill at
    // 120/s while the flood is sent are answered, the rest is not: one
    // `rate-limited` a second.
    assert!((100..800).contains(&errors) && (1..=10).contains(&limited), "{errors} errors, {limited} rate-limited");
    tokio::time::sleep(Duration::from_millis(500)).await;
    // Still alive: a numbered input is answered by a frame.
    send(&mut ws, json!({"type": "camera", "azimuth": 10, "elevation": 5, "seq": 99})).await;
    until(&mut ws, |e| matches!(e, Event::Image(s, _) if s["input_seq"] == 99)).await;
    // Over 1 MiB the server closes the connection with 1009 (documented).
    // The server may close while the client is still writing: a reset.
    let _ = ws.send(Message::Text("x".repeat(2 << 20).into())).await;
    let closed = loop {
        if let Event::Closed(c) = next(&mut ws).await {
            break c;
        }
    };
    assert!(matches!(closed, Some(1009) | None), "{closed:?}");
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(srv.sessions(), 0, "the session is gone");
    let metrics = srv.metrics();
    let bad_json = format!("mobivis_errors_total{{code=\"bad-json\"}} {}", errors + 1);
    assert!(metrics.contains(&bad_json), "{bad_json}: {metrics}");
    assert!(metrics.contains("mobivis_errors_total{code=\"rate-limited\"}"), "{metrics}");
    srv.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_over_the_cap_get_503_and_silent_ones_are_closed() {
    let Some(srv) = server("cap", |c| {
        c.max_sessions = 2;
        c.idle_timeout = Duration::from_secs(2);
    }) else {
        return;
    };
    let mut a = connect(srv.addr).await;
    let _b = connect(srv.addr).await;
    let addr = srv.addr;
    let code =
        tokio::task::spawn_blocking(move || ws_refusal(addr, &format!("/ws?token={TOKEN}"), None)).await.unwrap();
    assert_eq!(code, 503);
    // `a` stays silent (no acks either): closed after the idle timeout.
    let t = Instant::now();
    let closed = loop {
        match next(&mut a).await {
            Event::Closed(c) => break c,
            _ => continue,
        }
    };
    assert_eq!(closed, Some(1000));
    assert!(t.elapsed() < Duration::from_secs(10));
    srv.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_mpr_slice_comes_back_as_a_grey_jpeg() {
    let Some(srv) = server("slice", |_| {}) else { return };
    let mut ws = connect(srv.addr).await;
    send(&mut ws, json!({"type": "slice", "axis": "z", "position": 0.5, "size": 96})).await;
    let e = until(&mut ws, |e| matches!(e, Event::Image(s, _) if s["type"] == "slice")).await;
    let Event::Image(s, jpeg) = e else { unreachable!() };
    assert_eq!((s["index"].as_u64(), s["count"].as_u64()), (Some(24), Some(48)));
    let got = image::load_from_memory(&jpeg).unwrap().to_luma8();
    assert_eq!((got.width(), got.height()), (96, 96));
    // Against the slice computed here from the same voxels.
    let vol = phantom();
    let req = mobivis_remote::session::SliceRequest { axis: 2, position: 0.5, window: None, size: 96 };
    let want = mobivis_data::slices::axis_slice(&vol, &req, vol.range());
    let want: Vec<u8> = want.rgba.chunks(4).map(|p| p[0]).collect();
    let db = psnr(got.as_raw(), &want);
    assert!(db > 35.0, "{db:.1} dB");
    srv.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mesh_streams_like_the_scene_renderer_draws_it() {
    let Some(srv) = server("mesh", |_| {}) else { return };
    let mut ws = connect(srv.addr).await;
    send(&mut ws, json!({"type": "quality", "width": 96, "height": 72})).await;
    send(&mut ws, json!({"type": "camera", "azimuth": 35, "elevation": 25, "seq": 1})).await;
    send(&mut ws, json!({"type": "dataset", "name": "cube", "seq": 2})).await;
    let e = until(&mut ws, |e| matches!(e, Event::Json(v) if v["type"] == "dataset" && v["name"] == "cube")).await;
    let Event::Json(d) = e else { unreachable!() };
    assert_eq!((d["kind"].as_str(), d["triangles"].as_u64()), (Some("mesh"), Some(12)), "{d}");
    let mut answered = false;
    let e = until(&mut ws, |e| match e {
        Event::Image(s, _) if s["type"] == "frame" => {
            answered |= s["input_seq"] == 2;
            answered && s["converged"] == true && s["width"] == 96
        }
        _ => false,
    })
    .await;
    let Event::Image(_, jpeg) = e else { unreachable!() };
    let got = image::load_from_memory(&jpeg).unwrap().to_rgb8().into_raw();
    // The same view drawn here by the library, on a GPU of our own.
    let gpu = mobivis_gpu::test_gpu().unwrap();
    let d = mobivis_remote::catalog::Dataset {
        name: "cube".into(),
        kind: mobivis_remote::catalog::Kind::Mesh,
        path: srv.data().join("cube.obj"),
    };
    let env = mobivis_remote::render::sky_environment();
    let mesh = mobivis_remote::render::LoadedMesh::load(&gpu, &d, &env, 1 << 30).unwrap();
    let view = View {
        size: (96, 72),
        orbit: Some(mobivis_data::Orbit { azimuth_deg: 35.0, elevation_deg: 25.0, distance: 1.0 }),
        ..View::default()
    };
    let mut sr = mobivis_remote::render::SessionRender::default();
    sr.apply_mesh(&gpu, std::sync::Arc::new(mesh), &view).unwrap();
    // Interactive first (reduced), then the full-resolution still frame.
    let mut last = None;
    while let Some(f) = sr.render(&gpu, &mobivis_render::VolumeRaycaster::new(&gpu).unwrap()).unwrap() {
        let done = f.converged;
        last = Some(f);
        if done {
            break;
        }
    }
    let want: Vec<u8> = last.unwrap().rgba.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    let lit = want.iter().filter(|&&v| v > 40).count() as f64 / want.len() as f64;
    assert!(lit > 0.05, "the cube fills part of the view ({lit})");
    let db = psnr(&got, &want);
    println!("streamed mesh frame vs the scene renderer: {db:.1} dB");
    assert!(db > 35.0, "{db:.1} dB");
    srv.shutdown();
}

/// One client of the soak: camera moves every 50 ms, acks every frame;
/// returns its client-measured latencies, inputs sent and frames received.
async fn soak_client(addr: SocketAddr, secs: f64, index: usize) -> (Vec<f64>, u64, u64) {
    let (mut sink, mut stream) = connect(addr).await.split();
    let out = |v: Value| Message::Text(v.to_string().into());
    sink.send(out(json!({"type": "quality", "width": 160, "height": 120, "target_ms": 50}))).await.unwrap();
    let mut sent: HashMap<u64, Instant> = HashMap::new();
    let (mut seq, mut answered, mut frames) = (0u64, 0u64, 0u64);
    let mut latencies = Vec::new();
    let start = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    loop {
        tokio::select! {
            _ = tick.tick() => {
                let moving = start.elapsed().as_secs_f64() < secs;
                if moving {
                    seq += 1;
                    sent.insert(seq, Instant::now());
                    let az = (index * 45) as f64 + seq as f64 * 3.0;
                    sink.send(out(json!({"type": "camera", "azimuth": az, "elevation": 10, "seq": seq}))).await.unwrap();
                } else if answered == seq {
                    break;
                }
                assert!(start.elapsed().as_secs_f64() < secs + 30.0, "session {index}: input {seq} unanswered ({answered})");
            }
            m = stream.next() => match m {
                Some(Ok(Message::Text(t))) => {
                    let v: Value = serde_json::from_str(t.as_str()).unwrap();
                    match v["type"].as_str() {
                        Some("frame") => {
                            frames += 1;
                            sink.send(out(json!({"type": "ack", "frame": v["frame"]}))).await.unwrap();
                            if let Some(q) = v["input_seq"].as_u64() {
                                assert!(q >= answered, "session {index}: answers go forward");
                                answered = q;
                                if let Some(t) = sent.remove(&q) {
                                    latencies.push(t.elapsed().as_secs_f64() * 1e3);
                                }
                                sent.retain(|&k, _| k > q);
                            }
                        }
                        Some("error") => panic!("session {index}: {v}"),
                        _ => {}
                    }
                }
                Some(Ok(Message::Binary(_) | Message::Ping(_) | Message::Pong(_))) => {}
                other => panic!("session {index} dropped: {other:?}"),
            }
        }
    }
    sink.send(Message::Close(None)).await.ok();
    (latencies, seq, frames)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sixteen_sessions_for_thirty_seconds_drop_none_and_answer_every_input() {
    let Some(srv) = server("soak", |_| {}) else { return };
    let secs: f64 = std::env::var("MOBIVIS_REMOTE_SOAK_S").ok().and_then(|s| s.parse().ok()).unwrap_or(30.0);
    let rss_start = rss_bytes();
    let tasks: Vec<_> = (0..16).map(|i| tokio::spawn(soak_client(srv.addr, secs, i))).collect();
    let mut all = Vec::new();
    let (mut inputs, mut frames) = (0, 0);
    for t in tasks {
        let (l, n, f) = t.await.expect("no session failed");
        assert!(!l.is_empty());
        all.extend(l);
        inputs += n;
        frames += f;
    }
    let rss_end = rss_bytes();
    all.sort_by(f64::total_cmp);
    let p = |q: f64| all[((all.len() - 1) as f64 * q).round() as usize];
    println!(
        "16 sessions × {secs} s at 160×120: {inputs} inputs, {frames} frames, input-to-frame latency p50 {:.1} ms, \
         p95 {:.1} ms (client-measured); RSS {:.0} MB at the start, {:.0} MB at the end",
        p(0.5),
        p(0.95),
        rss_start as f64 / 1e6,
        rss_end as f64 / 1e6
    );
    assert!(srv.metrics().contains("mobivis_sessions_total 16"));
    srv.shutdown();
}
