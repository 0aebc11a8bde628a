//! Scale-out: three `mobivis serve` processes behind nginx with the
//! deployed configuration (`deploy/nginx/mobivis.conf`, its ports
//! replaced), 12 clients spread across them by session, one process killed
//! (SIGKILL) mid-session: its clients reconnect through the proxy to the
//! others, send their view again, and must show a frame within 2 s and the
//! same converged image as before (≥ 35 dB). Each process's `/metrics` is
//! scraped before and after. Skipped without nginx or a GPU — under CI
//! (`MOBIVIS_REQUIRE_GPU`) nginx must be there.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use common::*;
use mobivis_remote::client::{Client, Event};
use serde_json::json;

const TOKEN: &str = "scale-out-token-0123456789";
const CLIENTS: usize = 12;

/// A child process killed when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// `mobivis serve` on an ephemeral loopback port; returns it and its port
/// (from the URL it prints).
fn serve(data: &Path) -> (Proc, u16) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mobivis"))
        .args(["serve", "--data", data.to_str().unwrap(), "--bind", "127.0.0.1:0", "--token", TOKEN])
        .args(["--trust-proxy", "--remote-only", "--dataset", "phantom"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("mobivis serve starts");
    let out = child.stdout.take().unwrap();
    let mut lines = BufReader::new(out).lines();
    let port = loop {
        let line = lines.next().expect("serve prints its URL").unwrap();
        if let Some(url) = line.strip_prefix("open http://127.0.0.1:") {
            break url.split('/').next().unwrap().parse::<u16>().unwrap();
        }
    };
    // Keep reading its output so that it never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    (Proc(child), port)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `GET path` with the token; (status, body).
fn get(port: u16, path: &str) -> (u16, String) {
    let Ok(mut s) = TcpStream::connect(("127.0.0.1", port)) else { return (0, String::new()) };
    let _ = write!(s, "GET {path} HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {TOKEN}\r\nConnection: close\r\n\r\n");
    let mut t = String::new();
    let _ = s.read_to_string(&mut t);
    let code = t.split(' ').nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    (code, t.split("\r\n\r\n").nth(1).unwrap_or_default().to_string())
}

/// `mobivis_sessions` of the process on `port`.
fn sessions(port: u16) -> u64 {
    let (code, body) = get(port, "/metrics");
    assert_eq!(code, 200, "/metrics of 127.0.0.1:{port}");
    body.lines().find_map(|l| l.strip_prefix("mobivis_sessions ")).and_then(|v| v.trim().parse().ok()).unwrap()
}

/// nginx with `deploy/nginx/mobivis.conf` on `listen`, its upstreams the
/// `backends`.
fn nginx(bin: &Path, work: &Path, listen: u16, backends: &[u16]) -> Proc {
    let deployed =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/nginx/mobivis.conf"))
            .expect("deploy/nginx/mobivis.conf");
    let mut conf = deployed.replace("listen 8080;", &format!("listen 127.0.0.1:{listen};"));
    for (i, p) in backends.iter().enumerate() {
        let placeholder = format!("127.0.0.1:{};", 8081 + i);
        let with_options = format!("server 127.0.0.1:{} ", 8081 + i);
        assert!(conf.contains(&with_options), "the deployed file lists {placeholder}");
        conf = conf.replace(&with_options, &format!("server 127.0.0.1:{p} "));
    }
    let w = work.display();
    std::fs::create_dir_all(work.join("tmp")).unwrap();
    std::fs::write(work.join("mobivis.conf"), conf).unwrap();
    let main = format!(
        "daemon off;\nworker_processes 1;\npid {w}/nginx.pid;\nerror_log {w}/nginx-error.log;\n\
         events {{ worker_connections 512; }}\nhttp {{\n  access_log off;\n  client_body_temp_path {w}/tmp; \
         proxy_temp_path {w}/tmp; fastcgi_temp_path {w}/tmp; uwsgi_temp_path {w}/tmp; scgi_temp_path {w}/tmp;\n  \
         include {w}/mobivis.conf;\n}}\n"
    );
    std::fs::write(work.join("nginx.conf"), main).unwrap();
    let child = Command::new(bin)
        .args(["-p", &w.to_string(), "-c", &format!("{w}/nginx.conf")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("nginx starts");
    let t = Instant::now();
    while TcpStream::connect(("127.0.0.1", listen)).is_err() {
        assert!(t.elapsed() < Duration::from_secs(10), "nginx does not listen: {}", log(work));
        std::thread::sleep(Duration::from_millis(50));
    }
    Proc(child)
}

/// nginx on the `PATH`, else Debian's (`/usr/sbin` is not on every user's `PATH`).
fn nginx_binary() -> Option<std::path::PathBuf> {
    ["nginx", "/usr/sbin/nginx"]
        .into_iter()
        .map(std::path::PathBuf::from)
        .find(|p| Command::new(p).arg("-v").output().is_ok_and(|o| o.status.success()))
}

fn log(work: &Path) -> String {
    std::fs::read_to_string(work.join("nginx-error.log")).unwrap_or_default()
}

fn psnr(a: &[u8], b: &[u8]) -> f64 {
    let mse = a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).powi(2)).sum::<f64>() / a.len() as f64;
    10.0 * (255.0f64 * 255.0 / mse.max(1e-12)).log10()
}

fn rgb(jpeg: &[u8]) -> Vec<u8> {
    image::load_from_memory(jpeg).expect("a JPEG").to_rgb8().into_raw()
}

/// What one client measured.
struct Outcome {
    moved: bool,
    back_after_s: f64,
    db: f64,
}

#[test]
fn three_servers_behind_nginx_survive_one_killed_mid_session() {
    if !has_gpu() {
        return;
    }
    let Some(nginx_bin) = nginx_binary() else {
        assert!(std::env::var_os("MOBIVIS_REQUIRE_GPU").is_none(), "CI installs nginx: it must be here");
        eprintln!("skipped: no nginx");
        return;
    };
    let work = scratch_in("scale-out", "three");
    let data = work.join("data");
    std::fs::create_dir_all(&data).unwrap();
    mobivis_io::write_nrrd_f32(&data.join("phantom.nrrd"), &mobivis_data::synthetic::shepp_logan(48)).unwrap();
    let mut servers: Vec<Option<(Proc, u16)>> = (0..3).map(|_| Some(serve(&data))).collect();
    let ports: Vec<u16> = servers.iter().map(|s| s.as_ref().unwrap().1).collect();
    let listen = free_port();
    let _proxy = nginx(&nginx_bin, &work, listen, &ports);
    let proxy = SocketAddr::from(([127, 0, 0, 1], listen)).to_string();

    // 12 clients, connected one by one (the metrics say where each went);
    // an id that would leave a process without sessions is redrawn.
    let mut clients = Vec::new();
    let mut placed = vec![0u64; 3];
    let mut attempt = 0;
    while clients.len() < CLIENTS {
        let i = clients.len();
        let c = Client::connect(&proxy, TOKEN, &format!("viewer-{i:02}-{attempt}")).expect("connects through nginx");
        let now: Vec<u64> = ports.iter().map(|&p| sessions(p)).collect();
        let on = (0..3).find(|&k| now[k] > placed[k]).expect("the session is on one of the processes");
        let empty = (0..3).filter(|&k| k != on && placed[k] == 0).count();
        if empty > CLIENTS - i - 1 {
            c.close();
            let t = Instant::now();
            while sessions(ports[on]) > placed[on] {
                assert!(t.elapsed() < Duration::from_secs(5), "a closed session stays");
                std::thread::sleep(Duration::from_millis(20));
            }
            attempt += 1;
            continue;
        }
        placed = now;
        clients.push(c);
    }
    // Each its own view; every one waits for its converged frame.
    let connected = Arc::new(Barrier::new(CLIENTS + 1));
    let killed = Arc::new(Barrier::new(CLIENTS + 1));
    let kill_time = Arc::new(std::sync::Mutex::new(None::<Instant>));
    let threads: Vec<_> = clients
        .into_iter()
        .enumerate()
        .map(|(i, mut c)| {
            let (connected, killed, kill_time) = (connected.clone(), killed.clone(), kill_time.clone());
            // The client comes back with its outcome: its session stays open
            // until the metrics have been read.
            std::thread::spawn(move || -> (Outcome, Client) {
                c.send_view(json!({"type": "quality", "width": 96, "height": 72})).unwrap();
                let seq = c
                    .send_view(json!({"type": "camera", "azimuth": 30 * i, "elevation": 15, "distance": 1.1}))
                    .unwrap();
                let (_, before) = c.converged(seq, Duration::from_secs(60)).expect("a converged frame");
                connected.wait();
                killed.wait();
                // Whoever was on the killed process sees its connection close.
                let moved = match c.next(Duration::from_millis(1500)) {
                    Ok(Event::Closed(_)) => true,
                    Err(mobivis_remote::client::ClientError::Timeout(_)) => false,
                    other => panic!("client {i}: {other:?}"),
                };
                if !moved {
                    return (Outcome { moved, back_after_s: 0.0, db: f64::INFINITY }, c);
                }
                let seq = loop {
                    match c.reconnect() {
                        Ok(seq) => break seq,
                        Err(_) => std::thread::sleep(Duration::from_millis(50)),
                    }
                };
                // The first frame after the reconnect: the client is back.
                let back = loop {
                    if let Event::Image(s, _) = c.next(Duration::from_secs(5)).expect("a frame after reconnecting") {
                        c.send(&json!({"type": "ack", "frame": s["frame"]})).unwrap();
                        break Instant::now();
                    }
                };
                let (_, after) = c.converged(seq, Duration::from_secs(60)).expect("converged again");
                let t0 = kill_time.lock().unwrap().expect("the kill time");
                (Outcome { moved, back_after_s: (back - t0).as_secs_f64(), db: psnr(&rgb(&before), &rgb(&after)) }, c)
            })
        })
        .collect();
    connected.wait();
    let before: Vec<u64> = ports.iter().map(|&p| sessions(p)).collect();
    println!("sessions per process before: {before:?}");
    assert_eq!(before.iter().sum::<u64>(), CLIENTS as u64, "every client has a session");
    assert!(before.iter().all(|&n| n > 0), "the proxy spreads the sessions: {before:?}");
    // Kill the busiest process.
    let victim = (0..3).max_by_key(|&i| before[i]).unwrap();
    *kill_time.lock().unwrap() = Some(Instant::now());
    drop(servers[victim].take());
    killed.wait();
    let (outcomes, clients): (Vec<Outcome>, Vec<Client>) =
        threads.into_iter().map(|t| t.join().expect("a client failed")).unzip();
    let moved: Vec<&Outcome> = outcomes.iter().filter(|o| o.moved).collect();
    let after: Vec<u64> = (0..3).filter(|&i| i != victim).map(|i| sessions(ports[i])).collect();
    let worst = moved.iter().map(|o| o.back_after_s).fold(0.0, f64::max);
    let low = moved.iter().map(|o| o.db).fold(f64::INFINITY, f64::min);
    println!(
        "killed the process with {} sessions: {} clients moved, back within {worst:.2} s (worst), their views \
         restored at ≥ {low:.1} dB; sessions on the others {after:?}",
        before[victim],
        moved.len()
    );
    assert_eq!(moved.len() as u64, before[victim], "exactly the killed process's clients moved");
    assert!(worst < 2.0, "back within 2 s: {worst:.2} s");
    assert!(low >= 35.0, "the view restored: {low:.1} dB");
    assert_eq!(after.iter().sum::<u64>(), CLIENTS as u64, "every client has a session again: {after:?}");
    clients.into_iter().for_each(Client::close);
    drop(servers);
}
