//! Writers: atomic file writes, PNG frames and float NRRD volumes.

use std::io::Write;
use std::path::{Path, PathBuf};

use image::ImageEncoder;

use crate::error::IoError;

/// `<path>.tmp`, beside `path`.
fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(".tmp");
    PathBuf::from(name)
}

/// Writes `bytes` to `path` atomically: first to `<path>.tmp` (flushed to
/// disk), then renamed over `path`. On failure the temporary file is
/// removed and `path` is untouched.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let tmp = tmp_path(path);
    let result = (|| {
        {
            // Closed before the rename.
            let mut f = std::fs::File::create(&tmp).map_err(|e| IoError::os(&tmp, "create", e))?;
            f.write_all(bytes).map_err(|e| IoError::os(&tmp, "write", e))?;
            f.sync_all().map_err(|e| IoError::os(&tmp, "write", e))?;
        }
        std::fs::rename(&tmp, path).map_err(|e| IoError::os(path, "rename", e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Encodes an RGBA8 image (`width × height × 4` bytes, rows top to bottom)
/// as PNG and writes it with [`atomic_write`].
pub fn write_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<(), IoError> {
    let expected = u64::from(width) * u64::from(height) * 4;
    if width == 0 || height == 0 || rgba.len() as u64 != expected {
        return Err(IoError::invalid_argument(
            path,
            format!("a {width}×{height} RGBA image needs {expected} bytes, got {}", rgba.len()),
        ));
    }
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(rgba, width, height, image::ExtendedColorType::Rgba8)
        .map_err(|e| IoError::Encode { path: path.to_path_buf(), detail: crate::error::one_line(&e.to_string()) })?;
    atomic_write(path, &png)
}

/// Writes `vol` as an attached NRRD of 32-bit floats (raw, little-endian,
/// its spacing), with [`atomic_write`]: the fixture format of tests and of
/// benches that generate their input.
pub fn write_nrrd_f32(path: &Path, vol: &mobivis_data::Volume) -> Result<(), IoError> {
    let [x, y, z] = vol.dims();
    let s = vol.spacing();
    let mut bytes = format!(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: {x} {y} {z}\nspacings: {} {} {}\nencoding: raw\nendian: little\n\n",
        s.x, s.y, s.z
    )
    .into_bytes();
    let d = vol.data();
    bytes.reserve(d.len() * 4);
    for i in 0..d.len() {
        bytes.extend_from_slice(&d.get(i).to_le_bytes());
    }
    atomic_write(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_and_no_tmp_left() {
        let dir = std::env::temp_dir().join(format!("mobivis-io-png-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("frame.png");
        let rgba: Vec<u8> = (0..2 * 3 * 4).map(|i| (i * 10) as u8).collect();
        write_png(&p, 2, 3, &rgba).unwrap();
        assert!(!tmp_path(&p).exists());
        let img = image::open(&p).unwrap().to_rgba8();
        assert_eq!((img.width(), img.height()), (2, 3));
        assert_eq!(img.as_raw(), &rgba);
        let e = write_png(&p, 2, 2, &rgba).unwrap_err();
        assert!(e.is_bad_input() && e.to_string().starts_with(&p.display().to_string()));
        // Writing into a missing folder fails without leaving a temp file.
        let q = dir.join("missing").join("x.png");
        assert!(write_png(&q, 2, 3, &rgba).is_err());
        assert!(!tmp_path(&q).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
