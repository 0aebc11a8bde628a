//! # mobivis-remote — the render server's foundations
//!
//! What a render server (`mobivis serve`) and its clients agree on, free of
//! any network stack so each piece is tested on its own:
//!
//! - [`protocol`]: the typed JSON messages a client sends (camera, mode,
//!   transfer function, clip planes, dataset choice, quality hints, frame
//!   acks) and the server answers with (hello, frame status, errors), each
//!   parsed with size and range limits into a clear error — the protocol is
//!   documented in `docs/remote-protocol.md`;
//! - [`catalog`]: the datasets under the server's data folder, listed and
//!   chosen **by name** — clients never send paths, and a path-like name is
//!   refused;
//! - [`auth`]: the session token (random, or given), compared in constant
//!   time, read from `?token=` or an `Authorization: Bearer` header;
//! - [`encode`]: RGBA frames to JPEG at a chosen quality;
//! - [`session`]: one client's session without the network — the view its
//!   inputs build, flow control (at most two frames unacknowledged), the
//!   message rate limit, input-to-frame latency and the JPEG quality from the
//!   measured bandwidth.
//!
//! Contract: no GPU, no sockets, no file reads beyond listing the data
//! folder. Depends on `mobivis-data`, `serde`, `jpeg-encoder`, `getrandom`.

pub mod auth;
pub mod catalog;
pub mod encode;
pub mod metrics;
pub mod protocol;
pub mod render;
pub mod server;
pub mod session;
