//! # mobivis-remote — the render server
//!
//! `mobivis serve`: volumes rendered on the server's GPU and streamed as
//! JPEG frames to a phone's browser over a WebSocket, with touch
//! interaction, transfer-function editing and adaptive quality.
//!
//! - [`server`]: HTTP + WebSocket (axum) on a tokio runtime; one render
//!   thread owns the GPU and serves the sessions round-robin; the token on
//!   every request, session cap, idle timeouts, `/metrics`;
//! - [`web`]: the browser client of `web/` compiled in, the local
//!   renderer's wasm package (from `--web`) and the datasets' files the
//!   page downloads to render on the device;
//! - [`render`]: the GPU side — datasets loaded once and shared, each
//!   session's view turned into ray-cast settings, the interaction quality
//!   controller and progressive refinement, MPR slices;
//! - [`session`]: one client's session without the network — its view,
//!   flow control (at most two frames unacknowledged), rate limit,
//!   input-to-frame latency, JPEG quality from the measured bandwidth;
//! - [`protocol`]: the typed JSON messages and their checks
//!   (`docs/remote-protocol.md` is the user's copy);
//! - [`catalog`]: the datasets under `--data`, chosen **by name** — clients
//!   never send paths;
//! - [`auth`]: the token, compared in constant time; [`limits`]: the
//!   wrong-token limit per address and the cap on what a session may have
//!   queued unsent;
//! - [`encode`]: RGBA frames to JPEG; [`metrics`]: Prometheus text;
//! - [`bench`]: the WebSocket clients of `mobivis bench remote`;
//!   [`client`]: a blocking client for scripts and tests, which restores
//!   its view after a reconnect.
//!
//! Contract: nothing outside `--data` (and the `--web` build) is read or
//! sent; a client sees dataset names and, for local rendering, file names
//! relative to a dataset — never a server path; only the render thread
//! touches the GPU.

pub mod auth;
pub mod bench;
pub mod catalog;
pub mod client;
pub mod encode;
pub mod limits;
pub mod metrics;
pub mod protocol;
pub mod render;
pub mod server;
pub mod session;
pub mod web;
