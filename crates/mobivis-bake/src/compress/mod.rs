//! GPU block compression of baked textures.
//!
//! - [`bc6h`]: BC6H (`VK_FORMAT_BC6H_UFLOAT_BLOCK`, unsigned half float) for
//!   HDR environment cubemaps — an encoder on top of Intel's ISPC texture
//!   compressor and an independent CPU decoder written from the format
//!   specification, used by tests to measure what the GPU will sample.

//! - [`volume`]: BC4, BC1, ETC2, EAC R11 and ASTC for volume slices
//!   (etcpak and astcenc behind [`mobivis_data::gpu_volume::SliceCodec`]).

pub mod bc6h;
pub mod volume;

pub use bc6h::{Bc6hQuality, bc6h_size, decode_bc6h, encode_bc6h};
pub use volume::slice_codec;
