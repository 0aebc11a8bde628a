//! Capture manifests (the frames of a phone turning on the spot), their
//! 8-bit images, and the float OpenEXR writer of captured environments.
//!
//! The manifest is exactly
//! `{"frames": [{"image": "frame_000.png", "orientation": [w, x, y, z],
//! "fx": …, "fy": …, "cx": …, "cy": …, "exposure": …, "time": …}, …]}`:
//! `image` relative to the manifest (PNG or JPEG, 8-bit sRGB-encoded),
//! `orientation` a unit quaternion mapping camera-frame vectors to world,
//! pinhole intrinsics in pixels, `exposure` (relative linear scale) and
//! `time` (seconds) optional. Extra fields are allowed and ignored, except
//! `true_orientation` and `true_exposure`, the ground truth `mobivis capture
//! synth` writes, which are read for error measurements (never by the
//! capture itself). The conventions are those of [`mobivis_data::capture`].

use std::io::{Cursor, Read};
use std::path::{Component, Path, PathBuf};

use glam::Quat;
use mobivis_data::HdrImage;
use mobivis_data::capture::Pinhole;
use serde::{Deserialize, Serialize};

use crate::error::{IoError, one_line};
use crate::mesh::Budget;
use crate::source;

/// Most frames a manifest may list.
pub const MAX_FRAMES: usize = 10_000;
/// Largest manifest file read, bytes.
const MAX_MANIFEST_BYTES: u64 = 64 << 20;
/// How far from 1 a quaternion's norm may be.
const UNIT_TOLERANCE: f32 = 1e-3;

/// One frame of a manifest, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct ManifestFrame {
    /// The image path as written in the manifest (relative to it).
    pub image: String,
    /// Camera-to-world rotation (normalized).
    pub orientation: Quat,
    /// Intrinsics in pixels.
    pub pinhole: Pinhole,
    /// Relative linear exposure, when the phone reported it.
    pub exposure: Option<f32>,
    /// Capture time in seconds.
    pub time: Option<f64>,
    /// Ground-truth orientation (written by `capture synth`).
    pub true_orientation: Option<Quat>,
    /// Ground-truth exposure (written by `capture synth`).
    pub true_exposure: Option<f32>,
}

/// A capture manifest: its frames and the folder their images are in.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureManifest {
    /// The manifest file.
    pub path: PathBuf,
    /// The frames, in capture order.
    pub frames: Vec<ManifestFrame>,
}

/// An 8-bit RGB image (rows top to bottom).
#[derive(Debug, Clone, PartialEq)]
pub struct LdrImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height` RGB pixels.
    pub rgb: Vec<[u8; 3]>,
}

#[derive(Serialize, Deserialize)]
struct RawManifest {
    frames: Vec<RawFrame>,
}

#[derive(Serialize, Deserialize)]
struct RawFrame {
    image: serde_json::Value,
    orientation: serde_json::Value,
    fx: serde_json::Value,
    fy: serde_json::Value,
    cx: serde_json::Value,
    cy: serde_json::Value,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    exposure: Option<serde_json::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    time: Option<serde_json::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    true_orientation: Option<serde_json::Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    true_exposure: Option<serde_json::Value>,
}

/// `frame 3 (frame_003.png)` or `frame 3`.
fn frame_name(i: usize, image: Option<&str>) -> String {
    match image {
        Some(name) => format!("frame {i} ({})", one_line(name)),
        None => format!("frame {i}"),
    }
}

fn number(path: &Path, who: &str, field: &str, v: &serde_json::Value) -> Result<f64, IoError> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(IoError::malformed(path, format!("{who}: {field} must be a finite number, got {v}"))),
    }
}

fn quaternion(path: &Path, who: &str, field: &str, v: &serde_json::Value) -> Result<Quat, IoError> {
    let bad = || IoError::malformed(path, format!("{who}: {field} must be [w, x, y, z] (4 finite numbers), got {v}"));
    let a = v.as_array().ok_or_else(bad)?;
    if a.len() != 4 {
        return Err(bad());
    }
    let mut q = [0f32; 4];
    for (k, x) in a.iter().enumerate() {
        q[k] = x.as_f64().filter(|x| x.is_finite()).ok_or_else(bad)? as f32;
    }
    let [w, x, y, z] = q;
    let norm = (w * w + x * x + y * y + z * z).sqrt();
    if (norm - 1.0).abs() > UNIT_TOLERANCE {
        return Err(IoError::malformed(
            path,
            format!("{who}: {field} [{w}, {x}, {y}, {z}] is not a unit quaternion (norm {norm:.4})"),
        ));
    }
    Ok(Quat::from_xyzw(x, y, z, w).normalize())
}

/// The image path of a frame, checked: relative, inside the manifest's folder.
fn image_path(path: &Path, who: &str, v: &serde_json::Value) -> Result<String, IoError> {
    let name = v
        .as_str()
        .filter(|s| !s.is_empty())
        .ok_or_else(|| IoError::malformed(path, format!("{who}: image must be a file name, got {v}")))?;
    let p = Path::new(name);
    if !p.components().all(|c| matches!(c, Component::Normal(_) | Component::CurDir)) || name.contains("://") {
        return Err(IoError::malformed(
            path,
            format!("{who}: image {} must be a relative path inside the manifest's folder", one_line(name)),
        ));
    }
    Ok(name.to_string())
}

/// Reads and validates a capture manifest: every frame needs an image
/// name, a unit quaternion and positive, finite focal lengths; `exposure`
/// must be positive. Errors name the manifest and the frame.
pub fn read_capture_manifest(path: &Path) -> Result<CaptureManifest, IoError> {
    // Through `source`, so that a manifest and its images held in memory
    // (a page's, the fuzz targets') read as files do.
    if !source::is_file(path) {
        if source::exists(path) {
            return Err(IoError::malformed(path, "a folder, not a capture manifest"));
        }
        return Err(IoError::not_found(path, "no such capture manifest"));
    }
    let file = source::open(path)?;
    let len = source::file_len(path, &file)?;
    if len > MAX_MANIFEST_BYTES {
        return Err(IoError::malformed(path, format!("a manifest of {len} bytes is too large")));
    }
    let mut text = Vec::new();
    file.take(MAX_MANIFEST_BYTES).read_to_end(&mut text).map_err(|e| IoError::os(path, "read", e))?;
    let raw: RawManifest = serde_json::from_slice(&text)
        .map_err(|e| IoError::malformed(path, format!("not a capture manifest ({{\"frames\": [...]}}): {e}")))?;
    if raw.frames.is_empty() {
        return Err(IoError::malformed(path, "the manifest lists no frames"));
    }
    if raw.frames.len() > MAX_FRAMES {
        return Err(IoError::malformed(
            path,
            format!("{} frames is more than the {MAX_FRAMES} a manifest may list", raw.frames.len()),
        ));
    }
    let mut frames = Vec::with_capacity(raw.frames.len());
    for (i, f) in raw.frames.iter().enumerate() {
        let who0 = frame_name(i, None);
        let image = image_path(path, &who0, &f.image)?;
        let who = frame_name(i, Some(&image));
        let orientation = quaternion(path, &who, "orientation", &f.orientation)?;
        let mut intr = [0f32; 4];
        for (k, (name, v)) in [("fx", &f.fx), ("fy", &f.fy), ("cx", &f.cx), ("cy", &f.cy)].into_iter().enumerate() {
            intr[k] = number(path, &who, name, v)? as f32;
        }
        for (name, v) in [("fx", intr[0]), ("fy", intr[1])] {
            if v <= 0.0 {
                return Err(IoError::malformed(
                    path,
                    format!("{who}: focal length {name} must be > 0 pixels, got {v}"),
                ));
            }
        }
        let exposure = match &f.exposure {
            None | Some(serde_json::Value::Null) => None,
            Some(v) => {
                let e = number(path, &who, "exposure", v)?;
                if e <= 0.0 {
                    return Err(IoError::malformed(path, format!("{who}: exposure must be > 0, got {e}")));
                }
                Some(e as f32)
            }
        };
        let time = match &f.time {
            None | Some(serde_json::Value::Null) => None,
            Some(v) => Some(number(path, &who, "time", v)?),
        };
        let true_orientation =
            f.true_orientation.as_ref().map(|v| quaternion(path, &who, "true_orientation", v)).transpose()?;
        let true_exposure =
            f.true_exposure.as_ref().map(|v| number(path, &who, "true_exposure", v).map(|x| x as f32)).transpose()?;
        frames.push(ManifestFrame {
            image,
            orientation,
            pinhole: Pinhole { fx: intr[0], fy: intr[1], cx: intr[2], cy: intr[3] },
            exposure,
            time,
            true_orientation,
            true_exposure,
        });
    }
    Ok(CaptureManifest { path: path.to_path_buf(), frames })
}

fn quat_json(q: Quat) -> serde_json::Value {
    serde_json::json!([q.w, q.x, q.y, q.z])
}

/// Writes a manifest (atomically) in the format [`read_capture_manifest`]
/// reads.
pub fn write_capture_manifest(path: &Path, frames: &[ManifestFrame]) -> Result<(), IoError> {
    let raw = RawManifest {
        frames: frames
            .iter()
            .map(|f| RawFrame {
                image: f.image.clone().into(),
                orientation: quat_json(f.orientation),
                fx: f.pinhole.fx.into(),
                fy: f.pinhole.fy.into(),
                cx: f.pinhole.cx.into(),
                cy: f.pinhole.cy.into(),
                exposure: f.exposure.map(Into::into),
                time: f.time.map(Into::into),
                true_orientation: f.true_orientation.map(quat_json),
                true_exposure: f.true_exposure.map(Into::into),
            })
            .collect(),
    };
    let text = serde_json::to_string_pretty(&raw).map_err(|e| IoError::invalid_argument(path, e.to_string()))?;
    crate::atomic_write(path, text.as_bytes())
}

impl CaptureManifest {
    /// The file of frame `i`'s image.
    pub fn image_file(&self, i: usize) -> PathBuf {
        self.path.parent().unwrap_or(Path::new(".")).join(&self.frames[i].image)
    }

    /// Loads every frame's image (PNG or JPEG, converted to 8-bit RGB)
    /// within `max_bytes` of decoded pixels. All frames must have the same
    /// size, and each principal point must lie inside its image; errors are
    /// reported on the manifest and name the frame.
    pub fn load_images(&self, max_bytes: u64) -> Result<Vec<LdrImage>, IoError> {
        let mut budget = Budget::new(max_bytes);
        let mut out: Vec<LdrImage> = Vec::with_capacity(self.frames.len());
        for (i, f) in self.frames.iter().enumerate() {
            let who = frame_name(i, Some(&f.image));
            let file = self.image_file(i);
            if !source::is_file(&file) {
                return Err(IoError::not_found(&self.path, format!("{who}: image {} not found", file.display())));
            }
            // The encoded file within the decoded budget's bound (a
            // compressed image is smaller than its pixels).
            let bytes = source::read_whole(&file, max_bytes)?;
            let tex = crate::mesh::decode_texture(&self.path, &who, &bytes, true, &mut budget)?;
            if let Some(first) = out.first()
                && (first.width, first.height) != (tex.width, tex.height)
            {
                return Err(IoError::malformed(
                    &self.path,
                    format!(
                        "{who} is {}×{} but frame 0 is {}×{} (all frames must have one size)",
                        tex.width, tex.height, first.width, first.height
                    ),
                ));
            }
            let (w, h) = (tex.width as f32, tex.height as f32);
            if !(0.0..=w).contains(&f.pinhole.cx) || !(0.0..=h).contains(&f.pinhole.cy) {
                return Err(IoError::malformed(
                    &self.path,
                    format!(
                        "{who}: principal point ({}, {}) lies outside the {}×{} image",
                        f.pinhole.cx, f.pinhole.cy, tex.width, tex.height
                    ),
                ));
            }
            let rgb = tex.rgba8.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect();
            out.push(LdrImage { width: tex.width, height: tex.height, rgb });
        }
        Ok(out)
    }
}

/// Encodes an 8-bit RGB image as PNG (no file).
pub fn encode_png_rgb(path: &Path, img: &LdrImage) -> Result<Vec<u8>, IoError> {
    use image::ImageEncoder;
    let bytes: Vec<u8> = img.rgb.iter().flatten().copied().collect();
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&bytes, img.width, img.height, image::ExtendedColorType::Rgb8)
        .map_err(|e| IoError::Encode { path: path.to_path_buf(), detail: one_line(&e.to_string()) })?;
    Ok(png)
}

/// Writes an HDR image as a float RGB OpenEXR (ZIP-compressed, one layer),
/// atomically. Read back by [`crate::read_env_image`].
pub fn write_exr_rgb(path: &Path, img: &HdrImage) -> Result<(), IoError> {
    use exr::prelude::*;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let px = img.pixels();
    let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
        let c = px[p.y() * w + p.x()];
        (c[0], c[1], c[2])
    });
    let layer = Layer::new(
        (w, h),
        LayerAttributes::named("rgb"),
        Encoding { compression: Compression::ZIP16, ..Encoding::FAST_LOSSLESS },
        channels,
    );
    let image = Image::from_layer(layer);
    let mut buf = Cursor::new(Vec::new());
    image
        .write()
        .non_parallel()
        .to_buffered(&mut buf)
        .map_err(|e| IoError::Encode { path: path.to_path_buf(), detail: one_line(&e.to_string()) })?;
    crate::atomic_write(path, &buf.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mobivis-capture-io-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn frame(image: &str) -> serde_json::Value {
        serde_json::json!({"image": image, "orientation": [1, 0, 0, 0], "fx": 100, "fy": 100, "cx": 8, "cy": 6, "extra": "ignored"})
    }

    fn write(dir: &Path, frames: Vec<serde_json::Value>) -> PathBuf {
        let p = dir.join("capture.json");
        std::fs::write(&p, serde_json::json!({"frames": frames, "device": "test"}).to_string()).unwrap();
        p
    }

    fn png(dir: &Path, name: &str, w: u32, h: u32) {
        crate::write_png(&dir.join(name), w, h, &vec![128; (w * h * 4) as usize]).unwrap();
    }

    #[test]
    fn reads_a_manifest_and_its_images() {
        let d = tmp("ok");
        png(&d, "a.png", 16, 12);
        png(&d, "b.png", 16, 12);
        let mut f1 = frame("b.png");
        f1["exposure"] = 0.5.into();
        f1["time"] = 0.25.into();
        let m = read_capture_manifest(&write(&d, vec![frame("a.png"), f1])).unwrap();
        assert_eq!(m.frames.len(), 2);
        assert_eq!(m.frames[1].exposure, Some(0.5));
        assert_eq!(m.frames[0].exposure, None);
        let imgs = m.load_images(1 << 20).unwrap();
        assert_eq!((imgs[1].width, imgs[1].height), (16, 12));
        assert_eq!(imgs[0].rgb[5], [128, 128, 128]);
        // A written manifest reads back the same.
        let back = d.join("back.json");
        write_capture_manifest(&back, &m.frames).unwrap();
        assert_eq!(read_capture_manifest(&back).unwrap().frames, m.frames);
    }

    fn err_of(frames: Vec<serde_json::Value>, name: &str) -> String {
        let d = tmp(name);
        png(&d, "a.png", 16, 12);
        png(&d, "small.png", 8, 8);
        let p = write(&d, frames);
        let r = read_capture_manifest(&p).and_then(|m| m.load_images(1 << 20));
        let e = r.expect_err("must be refused");
        let s = e.to_string();
        assert!(e.is_bad_input(), "{s}");
        assert!(!s.contains('\n'));
        assert!(s.contains("capture.json"), "{s}");
        s
    }

    #[test]
    fn bad_manifests_name_the_frame() {
        let mut q = frame("a.png");
        q["orientation"] = serde_json::json!([1, 1, 0, 0]);
        let s = err_of(vec![frame("a.png"), q], "quat");
        assert!(s.contains("frame 1 (a.png)") && s.contains("not a unit quaternion"), "{s}");

        let mut f = frame("a.png");
        f["fx"] = 0.into();
        let s = err_of(vec![f], "fx");
        assert!(s.contains("frame 0 (a.png)") && s.contains("focal length fx"), "{s}");

        let s = err_of(vec![frame("a.png"), frame("a.png"), frame("missing.png")], "missing");
        assert!(s.contains("frame 2 (missing.png)") && s.contains("not found"), "{s}");

        let s = err_of(vec![frame("a.png"), frame("small.png")], "mixed");
        assert!(s.contains("frame 1 (small.png) is 8×8 but frame 0 is 16×12"), "{s}");

        let s = err_of(vec![frame("../a.png")], "escape");
        assert!(s.contains("relative path"), "{s}");

        let mut e = frame("a.png");
        e["exposure"] = (-1).into();
        assert!(err_of(vec![e], "exposure").contains("exposure must be > 0"));

        let mut c = frame("a.png");
        c["cx"] = 400.into();
        assert!(err_of(vec![c], "cx").contains("principal point"));

        assert!(err_of(vec![], "empty").contains("no frames"));
        let mut t = frame("a.png");
        t["orientation"] = serde_json::json!([1, 0, 0]);
        assert!(err_of(vec![t], "three").contains("[w, x, y, z]"));
    }

    #[test]
    fn exr_round_trips() {
        let d = tmp("exr");
        let px: Vec<[f32; 3]> = (0..32 * 16).map(|i| [i as f32 * 0.5, 1.0 / (i + 1) as f32, 3000.0]).collect();
        let img = HdrImage::new(32, 16, px.clone()).unwrap();
        let p = d.join("env.exr");
        write_exr_rgb(&p, &img).unwrap();
        let back = crate::read_env_image(&p, &crate::ReadOptions::default()).unwrap();
        assert_eq!((back.width(), back.height()), (32, 16));
        for (a, b) in back.pixels().iter().zip(&px) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() <= 1e-6 * b[k].abs().max(1.0), "{a:?} vs {b:?}");
            }
        }
        assert!(!d.join("env.exr.tmp").exists());
    }
}
