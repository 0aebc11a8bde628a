//! # mobivis-bake — offline precompute and CPU references
//!
//! Owns the CPU twins of the GPU kernels, which define correctness: tests
//! compare GPU images against them with numeric thresholds, benchmarks
//! report quality against them. Today:
//!
//! - the reference volume ray caster ([`raycast::render`]), which implements
//!   exactly the math documented in `mobivis_data::raycast`;
//! - image-based lighting precompute ([`env`](mod@env)): equirect ↔ cubemap, mip
//!   chains, SH9 irradiance (Ramamoorthi–Hanrahan, with a σ⁴-sinc ringing
//!   window), brute-force Lambert and normalized-Phong convolutions, the GGX
//!   split-sum prefilter (importance sampling with filtered importance
//!   sampling, plus a no-FIS reference mode) and the DFG lookup table —
//!   every formula written out in its docs;
//! - the CPU twin of the deferred renderer's G-buffer packing and its
//!   stated error bounds ([`gbuffer`]);
//! - image [`metrics`] (PSNR, RMS);
//! - texture block [`compress`]ion: BC6H_UFLOAT for HDR cubemaps (ISPC
//!   encoder, independent CPU decoder written from the specification);
//! - a triangle [`bvh`] for the CPU ray tracers, HDR [`lightmap`]s (sky
//!   light with occlusion and lights with shadow rays per UV1 texel), and
//!   ambient occlusion ([`ao`]): the SSAO sampling kernels (Poisson disc,
//!   Malley cosine hemisphere, random, fixed; rotation tiles) and the
//!   ray-traced reference.
//!
//! Contract: CPU only (rayon), deterministic (the same input gives the same
//! bits whatever the thread count: parallel work is reduced in a fixed
//! order), no GPU and no file formats. Depends on `mobivis-data`. Functions
//! take validated data types and do not fail.

pub mod ao;
pub mod ao_bake;
pub mod ar;
pub mod bvh;
pub mod capture;
pub mod compress;
pub mod env;
pub mod gbuffer;
pub mod lightmap;
pub mod local_cubemap;
pub mod metrics;
pub mod preview;
pub mod raycast;
pub mod shadow;
