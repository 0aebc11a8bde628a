//! Reading back the KTX2 files [`crate::write_ktx2_cubemap`],
//! [`crate::write_ktx2_cubemap_with`] and [`crate::write_ktx2_2d`] write
//! (RGBA16F, B10G11R11, E5B9G9R9 and, through a [`BlockCodec`], BC6H cubes;
//! RG16F tables), through the `ktx2` crate, which validates every section
//! bound.

use std::path::Path;

use mobivis_data::{Cubemap, Face};

use crate::{BlockCodec, IoError, source};
use mobivis_data::texel::{unpack_rg11b10, unpack_rgb9e5};

/// Largest KTX2 file read (these are baked assets, not user volumes).
const MAX_BYTES: u64 = 1 << 30;

fn open(path: &Path) -> Result<Vec<u8>, IoError> {
    source::read_whole(path, MAX_BYTES / 4)
}

fn decode_rgb(path: &Path, format: ktx2::Format, bytes: &[u8]) -> Result<Vec<[f32; 3]>, IoError> {
    let words = |n: usize| bytes.chunks_exact(n);
    Ok(match format {
        ktx2::Format::R16G16B16A16_SFLOAT => words(8)
            .map(|c| {
                let h = |i: usize| half::f16::from_le_bytes([c[2 * i], c[2 * i + 1]]).to_f32();
                [h(0), h(1), h(2)]
            })
            .collect(),
        ktx2::Format::B10G11R11_UFLOAT_PACK32 => {
            words(4).map(|c| unpack_rg11b10(u32::from_le_bytes([c[0], c[1], c[2], c[3]]))).collect()
        }
        ktx2::Format::E5B9G9R9_UFLOAT_PACK32 => {
            words(4).map(|c| unpack_rgb9e5(u32::from_le_bytes([c[0], c[1], c[2], c[3]]))).collect()
        }
        other => return Err(IoError::unsupported(path, format!("KTX2 format {other:?} is not one mobivis writes"))),
    })
}

/// The largest cube face side read (a 16384² RGBA16F face is 2 GiB).
pub(crate) const MAX_CUBE_SIDE: u32 = 16384;

fn texel_bytes(format: ktx2::Format) -> usize {
    if format == ktx2::Format::R16G16B16A16_SFLOAT { 8 } else { 4 }
}

/// Reads a cubemap with all its mip levels (uncompressed formats; a block
/// format needs [`read_ktx2_cubemap_with`]).
pub fn read_ktx2_cubemap(path: &Path) -> Result<Cubemap, IoError> {
    read_ktx2_cubemap_with(path, None)
}

/// Reads an `R16G16B16A16_SFLOAT` cubemap with its alpha (as
/// [`crate::write_ktx2_cubemap_rgba`] writes it): the colour, and the alpha
/// in every channel of a second cubemap.
pub fn read_ktx2_cubemap_rgba(path: &Path) -> Result<(Cubemap, Cubemap), IoError> {
    let (rgb, alpha) = read_cube(path, None, true)?;
    Ok((rgb, alpha.expect("read_cube reads the alpha when asked")))
}

/// `ktx2::Reader::new` on `bytes`, after refusing what it would panic on:
/// a Data Format Descriptor shorter than its own length field (a slice out
/// of range) and a basic descriptor block with a texel block dimension of
/// 256 (`dim + 1` overflows: a panic, and in a page the whole module aborts).
pub(crate) fn parse<'a>(path: &Path, bytes: &'a [u8]) -> Result<ktx2::Reader<&'a [u8]>, IoError> {
    check_dfd(bytes).map_err(|m| IoError::malformed(path, format!("not a valid KTX2 file: {m}")))?;
    ktx2::Reader::new(bytes).map_err(|e| IoError::malformed(path, format!("not a valid KTX2 file: {e:?}")))
}

fn check_dfd(b: &[u8]) -> Result<(), String> {
    let u32_at = |at: usize| b.get(at..at + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]));
    let (Some(offset), Some(length)) = (u32_at(48), u32_at(52)) else { return Ok(()) };
    let start = offset as usize;
    let Some(end) = start.checked_add(length as usize).filter(|&e| e <= b.len()) else {
        return Ok(()); // the reader refuses it
    };
    if length < 4 {
        return Err(format!("its data format descriptor is {length} bytes, less than its own length field"));
    }
    let mut at = start + 4;
    while at.checked_add(8).is_some_and(|e| e <= end) {
        let head = u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]]);
        let size = usize::from(u16::from_le_bytes([b[at + 6], b[at + 7]]));
        // Vendor 0 (Khronos), descriptor type 0: a basic block.
        if head == 0 && b.get(at + 12..at + 16).is_some_and(|d| d.contains(&255)) {
            return Err("a texel block dimension of 256 in its data format descriptor".into());
        }
        if size == 0 {
            break;
        }
        at += size;
    }
    Ok(())
}

/// Reads a cubemap with all its mip levels; blocks in the format of `codec`
/// are decoded with it.
pub fn read_ktx2_cubemap_with(path: &Path, codec: Option<&dyn BlockCodec>) -> Result<Cubemap, IoError> {
    Ok(read_cube(path, codec, false)?.0)
}

/// The cubemap, and with `alpha` (RGBA16F only) its alpha as a second one.
fn read_cube(path: &Path, codec: Option<&dyn BlockCodec>, alpha: bool) -> Result<(Cubemap, Option<Cubemap>), IoError> {
    let bytes = open(path)?;
    let reader = parse(path, &bytes)?;
    let h = reader.header();
    let format = h.format.ok_or_else(|| IoError::unsupported(path, "KTX2 without a format (supercompressed)"))?;
    if h.face_count != 6 || h.pixel_width != h.pixel_height || h.pixel_depth != 0 || h.layer_count > 1 {
        return Err(IoError::unsupported(path, "not a square cubemap (6 faces, no layers, 2D)"));
    }
    if h.supercompression_scheme.is_some() {
        return Err(IoError::unsupported(path, "supercompressed KTX2"));
    }
    let size = h.pixel_width;
    if size == 0 || size > MAX_CUBE_SIDE {
        return Err(IoError::unsupported(path, format!("cube faces of {size} texels (1 to {MAX_CUBE_SIDE})")));
    }
    if alpha && format != ktx2::Format::R16G16B16A16_SFLOAT {
        return Err(IoError::unsupported(path, "an RGBA cubemap must be R16G16B16A16_SFLOAT"));
    }
    let codec = match codec {
        Some(c) if c.format().vk_format() == format.value() => Some(c),
        _ if format == ktx2::Format::BC6H_UFLOAT_BLOCK => {
            return Err(IoError::unsupported(path, "a BC6H cubemap needs a BC6H decoder (read_ktx2_cubemap_with)"));
        }
        _ => None,
    };
    let mut levels = Vec::new();
    let mut alpha_levels = Vec::new();
    for (m, level) in reader.levels().enumerate() {
        // A level index past 31 shifts the side to nothing (the fuzzer
        // found the overflow): 1 texel, as every level past the last.
        let s = u32::try_from(m).ok().and_then(|m| size.checked_shr(m)).unwrap_or(0).max(1) as usize;
        // ≤ 16384² × 8 bytes: fits in a u64 everywhere, and in a usize once
        // the data is known to hold it.
        let per_face = match codec {
            Some(c) => c.format().image_bytes(s as u32, s as u32) as u64,
            None => s as u64 * s as u64 * texel_bytes(format) as u64,
        };
        if (level.data.len() as u64) < 6 * per_face {
            return Err(IoError::truncated(
                path,
                format!("mip {m} holds {} bytes, needs {}", level.data.len(), 6 * per_face),
            ));
        }
        let per_face = per_face as usize;
        let mut faces: [Vec<[f32; 3]>; 6] = Default::default();
        let mut alpha_faces: [Vec<[f32; 3]>; 6] = Default::default();
        for face in Face::ALL {
            let i = face.index();
            let bytes = &level.data[i * per_face..(i + 1) * per_face];
            if alpha {
                alpha_faces[i] =
                    bytes.chunks_exact(8).map(|t| [half::f16::from_le_bytes([t[6], t[7]]).to_f32(); 3]).collect();
            }
            faces[i] = match codec {
                Some(c) => c
                    .decode(bytes, s as u32, s as u32)
                    .map_err(|e| IoError::malformed(path, format!("mip {m}: {e}")))?,
                None => decode_rgb(path, format, bytes)?,
            };
        }
        levels.push(faces);
        alpha_levels.push(alpha_faces);
    }
    let cube = |levels| Cubemap::from_levels(size, levels).map_err(|e| IoError::malformed(path, e.to_string()));
    Ok((cube(levels)?, if alpha { Some(cube(alpha_levels)?) } else { None }))
}

/// Reads a one-level RG16F 2D table (the DFG LUT): `(width, height, texels)`.
pub fn read_ktx2_rg16f(path: &Path) -> Result<(u32, u32, Vec<[f32; 2]>), IoError> {
    let bytes = open(path)?;
    let reader = parse(path, &bytes)?;
    let h = reader.header();
    if h.format != Some(ktx2::Format::R16G16_SFLOAT) || h.face_count != 1 || h.pixel_depth != 0 {
        return Err(IoError::unsupported(path, "expected a 2D R16G16_SFLOAT table"));
    }
    let (w, hgt) = (h.pixel_width, h.pixel_height.max(1));
    let level = reader.levels().next().ok_or_else(|| IoError::truncated(path, "no mip level"))?;
    let need = u128::from(w) * u128::from(hgt) * 4;
    if (level.data.len() as u128) < need {
        return Err(IoError::truncated(path, format!("level 0 holds {} bytes, needs {need}", level.data.len())));
    }
    let need = need as usize;
    let texels = level.data[..need]
        .chunks_exact(4)
        .map(|c| [half::f16::from_le_bytes([c[0], c[1]]).to_f32(), half::f16::from_le_bytes([c[2], c[3]]).to_f32()])
        .collect();
    Ok((w, hgt, texels))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Ktx2Format, Texels2d, write_ktx2_2d, write_ktx2_cubemap};

    fn tmp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("mobivis-ktx2-read-{}-{name}", std::process::id()))
    }

    #[test]
    fn cubemaps_round_trip_in_every_format() {
        let base = Cubemap::from_fn(8, |d| [d.x.abs() * 3.0, d.y.abs() + 0.25, (d.z + 1.0) * 0.5]);
        let mut levels = base.levels().to_vec();
        levels.push(Face::ALL.map(|_| vec![[0.5, 1.0, 2.0]; 16]));
        let cube = Cubemap::from_levels(8, levels).unwrap();
        // Relative precision: f16 ≈ 2⁻¹¹, 6-bit mantissas of B10G11R11 ≈ 2⁻⁶, RGB9E5 ≈ 2⁻⁹ of the largest channel.
        for (fmt, tol) in
            [(Ktx2Format::Rgba16Float, 1e-3), (Ktx2Format::Rg11b10Ufloat, 4e-2), (Ktx2Format::Rgb9e5Ufloat, 1e-2)]
        {
            let p = tmp(&format!("{fmt:?}.ktx2"));
            write_ktx2_cubemap(&p, &cube, fmt).unwrap();
            let back = read_ktx2_cubemap(&p).unwrap();
            assert_eq!((back.size(), back.mip_count()), (8, 2));
            for m in 0..2 {
                for face in Face::ALL {
                    for (a, b) in cube.face(m, face).iter().zip(back.face(m, face)) {
                        let max = a.iter().cloned().fold(0.0f32, f32::max);
                        for k in 0..3 {
                            assert!((a[k] - b[k]).abs() <= tol * max.max(1e-3), "{fmt:?} {a:?} vs {b:?}");
                        }
                    }
                }
            }
            let _ = std::fs::remove_file(&p);
        }
    }

    #[test]
    fn rg16f_tables_round_trip_and_garbage_is_an_error() {
        let t: Vec<[f32; 2]> = (0..12).map(|i| [i as f32 / 12.0, 1.0 - i as f32 / 12.0]).collect();
        let p = tmp("dfg.ktx2");
        write_ktx2_2d(&p, 4, 3, Texels2d::Rg(&t), Ktx2Format::Rg16Float).unwrap();
        let (w, h, back) = read_ktx2_rg16f(&p).unwrap();
        assert_eq!((w, h), (4, 3));
        for (a, b) in t.iter().zip(&back) {
            assert!((a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3);
        }
        std::fs::write(&p, b"KTX not really").unwrap();
        let e = read_ktx2_cubemap(&p).unwrap_err().to_string();
        assert!(e.contains("dfg.ktx2") && !e.contains('\n'), "{e}");
        let _ = std::fs::remove_file(&p);
    }
}
