//! # mobivis-render — real-time passes
//!
//! Passes are plain structs that own their pipelines and record into a
//! command encoder inside a function scope: the volume ray caster on 3D
//! textures ([`volume::VolumeRaycaster`]) and the GPU twin of a volume
//! ([`volume::VolumeTexture`]); the environment prefilter ([`env`]); the
//! mesh renderer ([`scene`]); screen-space ambient occlusion ([`ao`]).
//! [`frame`] tells the story of a frame.
//!
//! Contract: every pass asks the [`mobivis_gpu::Tier`] what it may use,
//! never the adapter; each has a fragment-shader path that fits
//! `wgpu::Limits::downlevel_webgl2_defaults()`. Each kernel has a CPU twin in
//! `mobivis-bake` that tests compare against. Shaders are `.wgsl` files
//! beside the module that binds them; every one is validated with naga in a
//! unit test. Errors are [`mobivis_gpu::GpuError`]; GPU objects carry labels.

pub mod ao;
pub mod env;
pub mod frame;
mod fullscreen;
pub mod scene;
pub mod volume;

pub use frame::{FrameStats, VolumeInputs, count_samples, render_volume_frame, submit_frame};
pub use volume::{VolumeRaycaster, VolumeTexture};

/// Parses and validates a WGSL module with naga (every flag, no optional
/// capabilities), panicking with the error in context: the shader unit tests.
#[cfg(test)]
pub(crate) fn validate_wgsl(src: &str, what: &str) {
    let module = naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{what}: {}", e.emit_to_string(src)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{what}: {e:?}"));
}
