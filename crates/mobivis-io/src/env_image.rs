//! Environment images in, linear-RGB [`HdrImage`] out: the front door of
//! the Radiance RGBE (`rgbe`) and OpenEXR (`exr_read`) readers, and the
//! one clamp every HDR pixel goes through.
//!
//! # Pixel clamp
//!
//! Renderers and bakes assume finite, non-negative radiance, so every
//! channel of every pixel is cleaned on read:
//!
//! | value | becomes |
//! |---|---|
//! | NaN | 0 |
//! | +∞ | 65504 (the largest `f16`) |
//! | negative (−∞ included) | 0 |
//!
//! Finite values above 65504 are kept (they only occur in EXR `float`
//! files; the KTX2 writer clamps them when it packs). The number of pixels
//! with at least one changed channel is [`EnvReadReport::clamped`], so that
//! a CLI can say "clamped N non-finite pixels".

use std::path::Path;

use mobivis_data::HdrImage;

use crate::ReadOptions;
use crate::error::{IoError, group};
use crate::source::read_prefix;

/// The largest finite `f16`: what +∞ becomes.
pub const F16_MAX: f32 = 65504.0;

/// What reading an environment image found besides the pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub struct EnvReadReport {
    /// Pixels with at least one NaN, infinite or negative channel, changed
    /// by the documented clamp (see [`read_env_image`]).
    pub clamped: u64,
    /// Of those, pixels with a NaN or infinite channel.
    pub non_finite: u64,
    /// Of those, pixels with a finite negative channel (lossy codecs such
    /// as DWAA/DWAB ring slightly below zero near bright spots).
    pub negative: u64,
    /// The largest channel value after the clamp (0 for a black image).
    pub peak: f32,
    /// The product of the `EXPOSURE=` lines of a Radiance header, when it
    /// has any. It is reported, **not applied**: pixels are returned as
    /// stored, as stb_image, the `image` crate and most renderers do.
    pub exposure: Option<f64>,
}

impl EnvReadReport {
    /// Adds the counts of another image (the faces of a cubemap).
    pub(crate) fn merge(&mut self, other: EnvReadReport) {
        self.clamped += other.clamped;
        self.non_finite += other.non_finite;
        self.negative += other.negative;
        self.peak = self.peak.max(other.peak);
        self.exposure = self.exposure.or(other.exposure);
    }
}

/// The environment image formats [`read_env_image`] knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EnvFormat {
    /// Radiance RGBE, `.hdr` (also `.pic`, `.rgbe`).
    Rgbe,
    /// OpenEXR, `.exr`.
    Exr,
}

impl EnvFormat {
    /// The format of `path` from its first bytes (`#?` for Radiance, the
    /// OpenEXR magic number), else from its extension. `None` when neither
    /// tells (or the file cannot be read).
    pub fn detect(path: &Path) -> Option<EnvFormat> {
        if let Ok(head) = read_prefix(path, 4) {
            if head.starts_with(b"#?") {
                return Some(EnvFormat::Rgbe);
            }
            if head.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
                return Some(EnvFormat::Exr);
            }
        }
        let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
        if [".hdr", ".pic", ".rgbe"].iter().any(|e| name.ends_with(e)) {
            Some(EnvFormat::Rgbe)
        } else if name.ends_with(".exr") {
            Some(EnvFormat::Exr)
        } else {
            None
        }
    }
}

/// Reads a Radiance `.hdr` or OpenEXR `.exr` image as linear RGB, rows top
/// to bottom; see [`read_env_image_with_report`] for what else it finds.
///
/// - **Radiance RGBE**: `#?RADIANCE` / `#?RGBE` (any `#?` program line),
///   `FORMAT=32-bit_rle_rgbe` or no `FORMAT` (XYZE and other formats are
///   refused with an error saying so), new-style (adaptive) RLE, flat and
///   old-style RLE scanlines, all eight orientations of the resolution line
///   (`-Y H +X W` is the usual one; others are flipped / transposed to rows
///   top to bottom). Texels decode as `m · 2^(e−136)` (the stb_image /
///   `image` crate convention, no half-step offset). `EXPOSURE` is not
///   applied (reported in [`EnvReadReport::exposure`]).
/// - **OpenEXR** (through the `exr` crate: every compression, DWAA/DWAB
///   included, scanline or tiled, half / float / uint samples): the first
///   layer with `R`, `G`, `B` channels (alpha and others ignored), else the
///   first with a luminance `Y` channel, read as grey. The largest
///   resolution level of mip-mapped files. Deep data and chroma (`RY`,
///   `BY`) files are refused.
///
/// The memory cap ([`ReadOptions::max_bytes`]) counts 12 bytes (RGB `f32`)
/// per pixel of the declared size, checked before any pixel is decoded.
/// NaN, infinite and negative channels are clamped: NaN → 0, +∞ → 65504,
/// negative → 0 (see the module table in the crate docs).
pub fn read_env_image(path: &Path, opts: &ReadOptions) -> Result<HdrImage, IoError> {
    read_env_image_with_report(path, opts).map(|(img, _)| img)
}

/// [`read_env_image`], also returning the clamp count, the peak value and
/// the Radiance exposure.
pub fn read_env_image_with_report(path: &Path, opts: &ReadOptions) -> Result<(HdrImage, EnvReadReport), IoError> {
    if crate::source::is_dir(path) {
        return Err(IoError::invalid_argument(
            path,
            "is a folder; a folder of six cube faces is read with the Faces environment layout",
        ));
    }
    if !crate::source::exists(path) {
        return Err(IoError::not_found(path, "file not found"));
    }
    let (mut img, exposure) = match EnvFormat::detect(path) {
        Some(EnvFormat::Rgbe) => crate::rgbe::read(path, opts)?,
        Some(EnvFormat::Exr) => (crate::exr_read::read(path, opts)?, None),
        None => {
            let head = read_prefix(path, 8)?;
            let what = if head.starts_with(b"\x89PNG") {
                "a PNG image is not HDR; environment maps are read from Radiance .hdr or OpenEXR .exr"
            } else if head.starts_with(&[0xff, 0xd8, 0xff]) {
                "a JPEG image is not HDR; environment maps are read from Radiance .hdr or OpenEXR .exr"
            } else {
                "unknown environment image format (expected Radiance .hdr or OpenEXR .exr)"
            };
            return Err(IoError::unsupported(path, what));
        }
    };
    let report = EnvReadReport { exposure, ..clamp_pixels(img.pixels_mut()) };
    Ok((img, report))
}

/// Applies the documented clamp; returns the counts and the peak.
pub(crate) fn clamp_pixels(px: &mut [[f32; 3]]) -> EnvReadReport {
    let mut r = EnvReadReport::default();
    for p in px {
        let (mut non_finite, mut negative) = (false, false);
        for c in p.iter_mut() {
            let v = *c;
            if !v.is_finite() {
                *c = if v == f32::INFINITY { F16_MAX } else { 0.0 };
                non_finite = true;
            } else if v < 0.0 {
                *c = 0.0;
                negative = true;
            }
            r.peak = r.peak.max(*c);
        }
        r.clamped += u64::from(non_finite || negative);
        r.non_finite += u64::from(non_finite);
        r.negative += u64::from(negative);
    }
    r
}

/// Checks `width × height` RGB `f32` pixels (times `copies`) against the
/// cap; `what` describes the image in the message.
pub(crate) fn check_cap(path: &Path, opts: &ReadOptions, width: u64, height: u64, copies: u64) -> Result<(), IoError> {
    let needed = u128::from(width) * u128::from(height) * 12 * u128::from(copies);
    if needed > u128::from(opts.max_bytes) {
        let what = format!("{}×{} RGB float pixels", group(width.into()), group(height.into()));
        return Err(IoError::too_large(path, what, needed, opts.max_bytes));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_follows_the_table() {
        let mut px =
            vec![[1.0, 2.0, 3.0], [f32::NAN, 1.0, 1.0], [f32::INFINITY, -1.0, f32::NEG_INFINITY], [-0.0, 0.5, 70000.0]];
        let r = clamp_pixels(&mut px);
        assert_eq!((r.clamped, r.non_finite, r.negative), (2, 2, 1), "-0.0 is not negative");
        assert_eq!(px[1], [0.0, 1.0, 1.0]);
        assert_eq!(px[2], [F16_MAX, 0.0, 0.0]);
        assert_eq!(px[3][2], 70000.0, "finite values above f16 max are kept");
        assert_eq!(r.peak, 70000.0);
    }

    #[test]
    fn cap_check_names_the_size() {
        let opts = ReadOptions { max_bytes: 1 << 20, raw: None };
        let e = check_cap(Path::new("x.hdr"), &opts, 100_000, 100_000, 1).unwrap_err().to_string();
        assert!(e.starts_with("x.hdr: 100,000×100,000 RGB float pixels needs"), "{e}");
        assert!(check_cap(Path::new("x.hdr"), &opts, 256, 256, 1).is_ok());
    }
}
