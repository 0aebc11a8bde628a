//! # mobivis-gpu — wgpu plumbing
//!
//! Owns the headless [`Gpu`] context: backend choice (`MOBIVIS_BACKEND`),
//! capability [`Tier`] (`MOBIVIS_TIER`), the [`Capabilities`] report,
//! offscreen targets and readback ([`target`]), GPU timestamps per pass
//! ([`timer`]) and error scopes that turn validation and out-of-memory
//! errors into `Result`s ([`Gpu::scoped`]).
//!
//! Contract: renderers ask the [`Tier`] what they may use, never the adapter
//! directly. Nothing here knows about volumes or scenes. Depends on `wgpu`
//! only (plus `pollster` to block on its futures natively). Errors are
//! [`GpuError`]; uncaptured wgpu errors are recorded (not panicked on) and
//! surface through [`Gpu::check`].
//!
//! Embedding: [`Gpu::from_parts`] wraps a host program's own device and
//! queue, and passes draw into any [`TargetView`] (the host's texture of its
//! own format). In a page ([`Gpu::open`], wasm32) nothing blocks: error
//! scopes give way to the uncaptured-error log, and readbacks are awaited
//! ([`OffscreenTarget::read_async`], [`GpuTimer::read_async`]).

mod context;
mod error;
pub mod target;
mod tier;
pub mod timer;

#[cfg(not(target_arch = "wasm32"))]
pub use context::test_gpu;
pub use context::{BackendChoice, Capabilities, Gpu, GpuOptions};
pub use error::GpuError;
pub use target::{OffscreenTarget, PendingRead, TargetView, read_texture_region, read_texture_rgba8};
pub use tier::Tier;
pub use timer::{FrameEncoder, GpuTimer, PassTime};
pub use wgpu;
