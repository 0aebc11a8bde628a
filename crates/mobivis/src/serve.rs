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
    /// name (clients never send paths; nothing outside it is read). Default: $MOBIVIS_DATA, else the current folder.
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
        let data = self
            .data
            .clone()
            .or_else(|| std::env::var_os("MOBIVIS_DATA").map(PathBuf::from))
            .unwrap_or_else(|| PathBuf::from("."));
        if !data.is_dir() {
            return Err(bad(format!("{}: --data must be a folder", data.display())));
        }
        Ok(ServerConfig {
            data,
            bind,
            token,
            max_sessions: self.max_sessions,
            idle_timeout: Duration::from_secs(self.idle_timeout),
            max_volume_bytes: self.max_memory_mb.saturating_mul(1 << 20),
            default_dataset: self.dataset.clone(),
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
    if server.addr.ip().is_loopback() {
        println!("loopback only: to open it on a phone, restart with --bind LAN_ADDRESS:PORT (see the README)");
    }
    println!("open {}", server.url());
    server.wait()?;
    Ok(())
}
