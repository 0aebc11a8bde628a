//! # mobivis-web — the viewer in the browser
//!
//! The browser glue only: the same render crates as the CLI and the server
//! (`mobivis-render` through [`mobivis_render::volume::VolumeShow`], the
//! readers of `mobivis-io` on bytes), compiled to WebAssembly and driven
//! from the page's JavaScript through one class, `Viewer`:
//!
//! - `Viewer.create(canvas, backend)` opens the page's GPU — `webgpu`,
//!   `webgl2` or `auto` (WebGPU where the browser has it, else WebGL2) —
//!   with a surface on the canvas;
//! - `load(names, bytes)` reads a volume from files the page fetched or the
//!   user dropped (a detached header's data file, a DICOM series, a baked
//!   `.mvol`'s `manifest.json` and `texels.ktx2`) and answers the protocol's
//!   `dataset` message;
//! - `input(json)` takes the protocol's client messages
//!   ([`mobivis_data::message`]) — the very ones the render server takes,
//!   so every control of the page works in both modes;
//! - `frame()` records the next planned frame (interactive at reduced
//!   resolution, or a refinement pass), blits it to the canvas and submits;
//!   `done()` resolves when the GPU finished it (the page's frame time,
//!   `onSubmittedWorkDone`), `report(ms)` tells the quality controller;
//! - `snapshot()` reads the frame back from the render target as a PNG.
//!
//! Nothing blocks: in a page GPU futures resolve only after yielding to the
//! event loop. Natively this crate holds nothing but its docs (the hybrid
//! policy it calls lives in [`mobivis_data::hybrid`]).

#[cfg(target_arch = "wasm32")]
mod viewer;
#[cfg(target_arch = "wasm32")]
pub use viewer::{Viewer, companion_files, presets};
