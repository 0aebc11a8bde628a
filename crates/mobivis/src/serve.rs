//! `mobivis serve`: the render server for phone browsers (the work is in
//! `mobivis_remote::server`).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use mobivis_remote::auth::Token;
use mobivis_remote::server::{ServerConfig, ServerError};

use crate::errors::bad;

/// Options of `mobivis serve`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct ServeArgs {
    /// The data folder: its volumes, DICOM folders, baked .mvol volumes, meshes and baked environments are listed by
    /// name (clients never send paths; nothing outside it is read). Default: the datasets ($MOBIVIS_DATA, else the nearest shared/data above the current folder), else the current folder.
    #[arg(long, value_name = "DIR")]
    pub(crate) data: Option<PathBuf>,
    /// Address to listen on. The default is loopback: only this machine can connect. To open it on a phone on the
    /// same network, bind this machine's LAN address (e.g. 192.168.1.20:8080) or 0.0.0.0:8080.
    #[arg(long, default_value = "127.0.0.1:8080", value_name = "ADDR:PORT")]
    pub(crate) bind: String,
    /// The access token every request must carry (16 to 256 of A-Z a-z 0-9 - _ . ~); default: a random one,
    /// printed in the URL to open.
    #[arg(long, value_name = "TOKEN")]
    pub(crate) token: Option<String>,
    /// Sessions at once; more are refused with 503.
    #[arg(long, default_value_t = 16, value_name = "N")]
    pub(crate) max_sessions: usize,
    /// Close a session silent for this many seconds.
    #[arg(long, default_value_t = 900, value_name = "SECONDS")]
    pub(crate) idle_timeout: u64,
    /// The dataset sessions show first (a name the catalog lists; default: its first volume).
    #[arg(long, value_name = "NAME")]
    pub(crate) dataset: Option<String>,
    /// Refuse datasets whose voxels need more than this many MiB.
    #[arg(long, default_value_t = 4096, value_name = "MB")]
    pub(crate) max_memory_mb: u64,
    /// The static viewer `bash web/build.sh` wrote (index.html, its JS, pkg/ with the .wasm): the page then renders
    /// on the device's own GPU (WebGPU or WebGL2) where it can, on this server where it cannot. Default: target/web
    /// when it exists; without one the page renders remotely only.
    #[arg(long, value_name = "DIR")]
    pub(crate) web: Option<PathBuf>,
    /// Never send a dataset's files to the page (no local rendering): the voxels stay on this server.
    #[arg(long)]
    pub(crate) remote_only: bool,
    /// GPU memory the datasets shown at once may take, in MiB (volume textures and mesh buffers): a dataset that
    /// would pass it is a GPU out-of-memory error, which ends that session with a message (the others go on).
    /// Default: no limit but the device's.
    #[arg(long, value_name = "MB")]
    pub(crate) gpu_memory: Option<u64>,
    /// Close a session (code 1008) whose unsent frames and messages pass this many MiB: a client that stopped
    /// reading.
    #[arg(long, default_value_t = 32, value_name = "MB")]
    pub(crate) max_queued_mb: usize,
    /// Behind a reverse proxy (nginx, deploy/): take each client's address from the proxy's X-Real-IP header, so
    /// that the wrong-token limit (20 a minute per address, then 429) counts clients, not the proxy.
    #[arg(long)]
    pub(crate) trust_proxy: bool,
}

impl ServeArgs {
    /// The server configuration these options make (checked before anything starts).
    pub(crate) fn config(&self) -> Result<ServerConfig> {
        let bind: SocketAddr = self
            .bind
            .parse()
            .map_err(|_| bad(format!("--bind '{}': expected ADDR:PORT, e.g. 127.0.0.1:8080", self.bind)))?;
        let token = match &self.token {
            Some(t) => Some(Token::new(t).map_err(|e| bad(e.to_string()))?),
            None => None,
        };
        if !(1..=1024).contains(&self.max_sessions) {
            return Err(bad(format!("--max-sessions {}: use 1 to 1024", self.max_sessions)));
        }
        if self.idle_timeout == 0 {
            return Err(bad("--idle-timeout must be at least 1 second"));
        }
        if self.gpu_memory == Some(0) {
            return Err(bad("--gpu-memory must be at least 1 MB"));
        }
        if self.max_queued_mb == 0 {
            return Err(bad("--max-queued-mb must be at least 1 MB"));
        }
        let data = match &self.data {
            Some(d) => d.clone(),
            None => crate::errors::datasets()?.map_or_else(|| PathBuf::from("."), |r| r.path),
        };
        if !data.is_dir() {
            return Err(bad(format!("{}: --data must be a folder", data.display())));
        }
        let web = match &self.web {
            Some(w) if !w.join("pkg").join("mobivis_web_bg.wasm").is_file() => {
                return Err(bad(format!(
                    "{}: --web must be a folder `bash web/build.sh` wrote (no pkg/mobivis_web_bg.wasm in it)",
                    w.display()
                )));
            }
            Some(w) => Some(w.clone()),
            None => Some(PathBuf::from("target/web")).filter(|w| w.join("pkg").join("mobivis_web_bg.wasm").is_file()),
        };
        Ok(ServerConfig {
            data,
            bind,
            token,
            max_sessions: self.max_sessions,
            idle_timeout: Duration::from_secs(self.idle_timeout),
            max_volume_bytes: self.max_memory_mb.saturating_mul(1 << 20),
            default_dataset: self.dataset.clone(),
            web: if self.remote_only { None } else { web },
            share_data: !self.remote_only,
            gpu_memory: self.gpu_memory.map(|mb| mb.saturating_mul(1 << 20)),
            max_queued_bytes: self.max_queued_mb.saturating_mul(1 << 20),
            trust_proxy: self.trust_proxy,
        })
    }
}

/// Starts the server and serves until the process is stopped.
pub(crate) fn run(a: &ServeArgs) -> Result<()> {
    let config = a.config()?;
    let data = config.data.clone();
    let server = mobivis_remote::server::start(config).map_err(|e| match e {
        ServerError::Data(..) | ServerError::Bind(..) | ServerError::Token(_) | ServerError::Dataset(_) => {
            bad(e.to_string())
        }
        e => anyhow::Error::new(e),
    })?;
    println!("serving {} on {}", data.display(), server.addr);
    match (&a.web, server.web_folder()) {
        _ if a.remote_only => println!("remote rendering only (--remote-only): the data stays on this server"),
        (_, Some(w)) => println!(
            "local rendering: the page renders on the device's GPU (WebGPU or WebGL2) where it can, from {}",
            w.display()
        ),
        (_, None) => println!(
            "local rendering unavailable: no web build (run `bash web/build.sh`, or pass --web DIR); the page renders \
             on this server"
        ),
    }
    if server.addr.ip().is_loopback() {
        println!("loopback only: to open it on a phone, restart with --bind LAN_ADDRESS:PORT (see the README)");
    }
    println!("open {}", server.url());
    server.wait()?;
    Ok(())
}

/// Options of `mobivis bench remote`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct BenchRemoteArgs {
    /// Data folder (default: the datasets, as for `serve`; without them, a 128³ Shepp–Logan phantom).
    #[arg(long, value_name = "DIR")]
    pub(crate) data: Option<PathBuf>,
    /// The dataset to stream (default: cranium_ct where the folder has it, else its first volume).
    #[arg(long, value_name = "NAME")]
    pub(crate) dataset: Option<String>,
    /// Frame size WxH.
    #[arg(long, default_value = "1280x720", value_name = "WxH")]
    pub(crate) size: String,
    /// Seconds of the one-session drag.
    #[arg(long, default_value_t = 5.0, value_name = "S")]
    pub(crate) drag_s: f64,
    /// Seconds each session count is probed for the ≥ 10 fps limit.
    #[arg(long, default_value_t = 3.0, value_name = "S")]
    pub(crate) probe_s: f64,
    /// The most sessions probed.
    #[arg(long, default_value_t = 16, value_name = "N")]
    pub(crate) max_sessions: usize,
    /// Write the results as JSON.
    #[arg(long, value_name = "OUT.json")]
    pub(crate) json: Option<PathBuf>,
    /// Scale-out: after the one-server run, probe the sessions held at ≥ 10 fps with 1, 2 … N `mobivis serve`
    /// processes on this machine, the sessions spread over them (as nginx would; deploy/).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub(crate) servers: usize,
}

/// `k` `mobivis serve` processes of this binary on loopback ports, one
/// token; killed when dropped.
struct Processes(Vec<(std::process::Child, SocketAddr)>);

impl Drop for Processes {
    fn drop(&mut self) {
        for (c, _) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn spawn_servers(
    k: usize,
    data: &std::path::Path,
    dataset: Option<&str>,
    token: &Token,
    max: usize,
) -> Result<Processes> {
    use std::io::BufRead;
    let exe = std::env::current_exe()?;
    let mut procs = Processes(Vec::new());
    for _ in 0..k {
        let mut cmd = std::process::Command::new(&exe);
        cmd.args(["serve", "--bind", "127.0.0.1:0", "--remote-only", "--token", token.as_str()])
            .arg("--data")
            .arg(data)
            .args(["--max-sessions", &(max + 1).to_string()])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null());
        if let Some(d) = dataset {
            cmd.args(["--dataset", d]);
        }
        let mut child = cmd.spawn()?;
        let out = child.stdout.take().ok_or_else(|| anyhow::anyhow!("mobivis serve: no output"))?;
        let mut lines = std::io::BufReader::new(out).lines();
        let addr = loop {
            let Some(line) = lines.next() else {
                let _ = child.kill();
                anyhow::bail!("mobivis serve stopped before it listened");
            };
            if let Some(rest) = line?.strip_prefix("open http://") {
                break rest.split('/').next().unwrap_or_default().parse::<SocketAddr>()?;
            }
        };
        std::thread::spawn(move || for _ in lines {});
        procs.0.push((child, addr));
    }
    Ok(procs)
}

/// Runs `mobivis bench remote`: a server on loopback, clients over WebSocket.
pub(crate) fn run_bench(a: &BenchRemoteArgs) -> Result<()> {
    let (width, height) = crate::view::parse_size(&a.size)?;
    if !(16..=4096).contains(&width) || !(16..=4096).contains(&height) {
        return Err(bad(format!("--size {}: frames are 16 to 4096 pixels a side", a.size)));
    }
    for (flag, v) in [("--drag-s", a.drag_s), ("--probe-s", a.probe_s)] {
        if !(v.is_finite() && (0.5..=600.0).contains(&v)) {
            return Err(bad(format!("{flag} {v}: use 0.5 to 600 seconds")));
        }
    }
    if !(1..=256).contains(&a.max_sessions) {
        return Err(bad(format!("--max-sessions {}: use 1 to 256", a.max_sessions)));
    }
    if !(1..=16).contains(&a.servers) {
        return Err(bad(format!("--servers {}: use 1 to 16", a.servers)));
    }
    let folder = match &a.data {
        Some(d) => Some(d.clone()),
        None => crate::errors::datasets()?.map(|r| r.path),
    };
    let (data, phantom) = match folder {
        Some(d) => (d, None),
        None => {
            let dir = std::env::temp_dir().join(format!("mobivis-bench-remote-{}", std::process::id()));
            std::fs::create_dir_all(&dir)?;
            mobivis_io::write_nrrd_f32(&dir.join("phantom.nrrd"), &mobivis_data::synthetic::shepp_logan(128))?;
            (dir.clone(), Some(dir))
        }
    };
    let catalog = mobivis_remote::catalog::Catalog::scan(&data).map_err(|e| bad(format!("{}: {e}", data.display())))?;
    let dataset = match &a.dataset {
        Some(n) => Some(n.clone()),
        None if catalog.get("cranium_ct").is_ok() => Some("cranium_ct".into()),
        None => None,
    };
    let config = ServerConfig {
        data: data.clone(),
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        max_sessions: a.max_sessions + 1,
        default_dataset: dataset,
        ..Default::default()
    };
    let server = mobivis_remote::server::start(config).map_err(|e| match e {
        ServerError::Dataset(_) => bad(e.to_string()),
        e => anyhow::Error::new(e),
    })?;
    let name = a.dataset.clone().or_else(|| catalog.get("cranium_ct").ok().map(|d| d.name.clone()));
    let name = name.or_else(|| catalog.default_volume().map(|d| d.name.clone())).unwrap_or_default();
    let caps = server.capabilities.clone();
    println!("{} ({}, tier {}), {name} at {width}×{height} on {}", caps.adapter, caps.backend, caps.tier, server.addr);
    let c = mobivis_remote::bench::BenchConfig {
        width,
        height,
        drag_s: a.drag_s,
        probe_s: a.probe_s,
        max_sessions: a.max_sessions,
    };
    let r = mobivis_remote::bench::run(&server, &c).map_err(|e| anyhow::anyhow!("bench remote: {e}"));
    server.shutdown();
    // Scale-out: 1 … N processes, the same probe.
    let mut scale = Vec::new();
    if r.is_ok() && a.servers > 1 {
        let token = Token::random().map_err(|e| anyhow::anyhow!("{e}"))?;
        for k in 1..=a.servers {
            let procs = spawn_servers(k, &data, Some(name.as_str()).filter(|n| !n.is_empty()), &token, a.max_sessions)?;
            let addrs: Vec<SocketAddr> = procs.0.iter().map(|(_, a)| *a).collect();
            let probed = mobivis_remote::bench::probe(&addrs, token.as_str(), &c)
                .map_err(|e| anyhow::anyhow!("bench remote --servers {k}: {e}"))?;
            drop(procs);
            scale.push((k, probed));
        }
    }
    if let Some(dir) = phantom {
        let _ = std::fs::remove_dir_all(dir);
    }
    let r = r?;
    report(&r, &caps, &name, width, height, a, &scale)
}

/// Per process count: the probes and the sessions held at ≥ 10 fps.
type Scale = [(usize, (Vec<(usize, f64)>, usize))];

fn report(
    r: &mobivis_remote::bench::BenchResult,
    caps: &mobivis_gpu::Capabilities,
    name: &str,
    width: u32,
    height: u32,
    a: &BenchRemoteArgs,
    scale: &Scale,
) -> Result<()> {
    use mobivis_remote::bench::percentile as p;
    let kb = |v: &[usize]| v.iter().sum::<usize>() as f64 / v.len().max(1) as f64 / 1024.0;
    let mpx = |v: &[u64]| v.iter().sum::<u64>() as f64 / v.len().max(1) as f64 / 1e6;
    let (i, s) = (&r.interactive, &r.still);
    let fps = i.ms.len() as f64 / i.seconds.max(1e-9);
    println!(
        "\n{:<22} {:>9} {:>9} {:>9} {:>11} {:>11} {:>8} {:>8}",
        "run", "ms p50", "ms p95", "KB/frame", "lat p50 ms", "lat p95 ms", "frames", "Mpx/fr"
    );
    for (label, ph) in [("mobivis/interactive", i), ("mobivis/still", s)] {
        println!(
            "{label:<22} {:>9.2} {:>9.2} {:>9.1} {:>11.1} {:>11.1} {:>8} {:>8.3}",
            p(&ph.ms, 0.5),
            p(&ph.ms, 0.95),
            kb(&ph.bytes),
            p(&ph.latency_ms, 0.5),
            p(&ph.latency_ms, 0.95),
            ph.ms.len(),
            mpx(&ph.pixels)
        );
    }
    println!(
        "one session: {fps:.1} interactive frames per second while dragging; converged {:.0} ms after the release; \
         server-measured latency p50 {:.1} ms, p95 {:.1} ms",
        r.converge_ms,
        p(&i.server_latency_ms, 0.5),
        p(&i.server_latency_ms, 0.95)
    );
    let probes: Vec<String> = r.probes.iter().map(|(n, f)| format!("{n}: {f:.1} fps")).collect();
    println!(
        "sessions at ≥ 10 fps each: {} (slowest session per count — {})",
        r.max_sessions_at_10fps,
        probes.join(", ")
    );
    if !scale.is_empty() {
        println!("\n{:<10} {:>22}  slowest session per count", "processes", "sessions at ≥ 10 fps");
        for (k, (probes, held)) in scale {
            let p: Vec<String> = probes.iter().map(|(n, f)| format!("{n}: {f:.1} fps")).collect();
            println!("{k:<10} {held:>22}  {}", p.join(", "));
        }
        println!(
            "(the processes share this machine's {} CPU cores and its GPU, {}: more processes add render threads, \
             not GPU time or cores)",
            std::thread::available_parallelism().map_or(1, |n| n.get()),
            caps.adapter
        );
    }
    println!(
        "ms: server render + read-back + JPEG encode per frame; latency: client-measured, input sent → frame received"
    );
    let mut runs = vec![
        serde_json::json!({
            "name": "mobivis/interactive",
            "ms_p50": p(&i.ms, 0.5),
            "ms_p95": p(&i.ms, 0.95),
            "kb_per_frame": kb(&i.bytes),
            "latency_ms_p50": p(&i.latency_ms, 0.5),
            "latency_ms_p95": p(&i.latency_ms, 0.95),
            "server_latency_ms_p50": p(&i.server_latency_ms, 0.5),
            "server_latency_ms_p95": p(&i.server_latency_ms, 0.95),
            "max_sessions_at_10fps": r.max_sessions_at_10fps,
            "fps": fps,
            "frames": i.ms.len(),
            "mpx_per_frame": mpx(&i.pixels),
            "sessions_probed": r.probes.iter().map(|(n, f)| serde_json::json!({"sessions": n, "min_fps": f})).collect::<Vec<_>>(),
            "width": width,
            "height": height,
        }),
        serde_json::json!({
            "name": "mobivis/still",
            "ms_p50": p(&s.ms, 0.5),
            "ms_p95": p(&s.ms, 0.95),
            "kb_per_frame": kb(&s.bytes),
            "latency_ms_p50": p(&s.latency_ms, 0.5),
            "latency_ms_p95": p(&s.latency_ms, 0.95),
            "converge_ms": r.converge_ms,
            "frames": s.ms.len(),
            "width": width,
            "height": height,
        }),
    ];
    for (k, (probes, held)) in scale {
        runs.push(serde_json::json!({
            "name": format!("mobivis/servers-{k}"),
            "processes": k,
            "max_sessions_at_10fps": held,
            "sessions_probed": probes.iter().map(|(n, f)| serde_json::json!({"sessions": n, "min_fps": f})).collect::<Vec<_>>(),
            "width": width,
            "height": height,
        }));
    }
    match &a.json {
        Some(path) => crate::bench::write_bench_json(path, "remote", caps, name, runs),
        None => Ok(()),
    }
}
