//! Frames to the wire: RGBA8 images encoded as baseline JPEG (YCbCr 4:2:0
//! below quality 90, 4:4:4 from it, as a still frame deserves), the quality
//! chosen per frame by the server (lower while the user interacts).

use jpeg_encoder::{ColorType, Encoder, SamplingFactor};

/// Why a frame could not be encoded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The image is empty, too large for JPEG or of the wrong length.
    #[error("cannot encode a {width}×{height} frame from {len} bytes: {why}")]
    BadImage {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Bytes given.
        len: usize,
        /// What is wrong.
        why: &'static str,
    },
    /// The encoder failed.
    #[error("JPEG encoding failed: {0}")]
    Jpeg(String),
}

/// Encodes `rgba` (`width × height` RGBA8, rows top to bottom; alpha
/// ignored) as JPEG at `quality` (clamped to 1…100).
pub fn jpeg(rgba: &[u8], width: u32, height: u32, quality: u8) -> Result<Vec<u8>, EncodeError> {
    let bad = |why| EncodeError::BadImage { width, height, len: rgba.len(), why };
    if width == 0 || height == 0 {
        return Err(bad("empty"));
    }
    if width > u16::MAX as u32 || height > u16::MAX as u32 {
        return Err(bad("JPEG holds at most 65535 pixels per side"));
    }
    if rgba.len() != width as usize * height as usize * 4 {
        return Err(bad("not 4 bytes per pixel"));
    }
    let q = quality.clamp(1, 100);
    let mut out = Vec::with_capacity(rgba.len() / 10);
    let mut enc = Encoder::new(&mut out, q);
    enc.set_sampling_factor(if q >= 90 { SamplingFactor::R_4_4_4 } else { SamplingFactor::R_4_2_0 });
    enc.encode(rgba, width as u16, height as u16, ColorType::Rgba).map_err(|e| EncodeError::Jpeg(e.to_string()))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth test image: gradients and a disc.
    fn image(w: u32, h: u32) -> Vec<u8> {
        let mut v = Vec::with_capacity((w * h * 4) as usize);
        for y in 0..h {
            for x in 0..w {
                let (u, t) = (x as f32 / w as f32, y as f32 / h as f32);
                let disc = ((u - 0.5).powi(2) + (t - 0.5).powi(2)) < 0.09;
                v.extend([(u * 255.0) as u8, (t * 255.0) as u8, if disc { 220 } else { 40 }, 255]);
            }
        }
        v
    }

    fn psnr(a: &[u8], b: &[u8]) -> f64 {
        let (mut se, mut n) = (0.0f64, 0usize);
        for (p, q) in a.chunks(4).zip(b.chunks(4)) {
            for c in 0..3 {
                se += (p[c] as f64 - q[c] as f64).powi(2);
                n += 1;
            }
        }
        10.0 * (255.0f64.powi(2) / (se / n as f64).max(1e-12)).log10()
    }

    #[test]
    fn frames_decode_back_close_to_the_source_and_shrink_with_quality() {
        let (w, h) = (160, 96);
        let src = image(w, h);
        let mut sizes = vec![];
        for q in [30u8, 60, 95] {
            let bytes = jpeg(&src, w, h, q).unwrap();
            let back = image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg).unwrap().to_rgba8();
            assert_eq!((back.width(), back.height()), (w, h));
            let p = psnr(&src, back.as_raw());
            assert!(p > if q >= 90 { 38.0 } else { 28.0 }, "quality {q}: {p:.1} dB");
            sizes.push(bytes.len());
        }
        assert!(sizes[0] < sizes[1] && sizes[1] < sizes[2], "sizes {sizes:?}");
    }

    #[test]
    fn bad_frames_are_errors() {
        assert!(jpeg(&[], 0, 4, 80).is_err());
        assert!(jpeg(&[0; 12], 2, 2, 80).is_err());
        assert!(jpeg(&[0; 16], 70_000, 1, 80).is_err());
    }
}
