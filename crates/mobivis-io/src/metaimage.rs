//! MetaImage (ITK): `.mhd` header + data file, or `.mha` with
//! `ElementDataFile = LOCAL`. Reads `NDims` (2 or 3), `DimSize`,
//! `ElementSpacing` (or `ElementSize`), `ElementType` (MET_UCHAR, MET_CHAR,
//! MET_SHORT, MET_USHORT, MET_INT, MET_UINT, MET_LONG, MET_ULONG,
//! MET_LONG_LONG, MET_ULONG_LONG, MET_FLOAT, MET_DOUBLE),
//! `BinaryDataByteOrderMSB` / `ElementByteOrderMSB`, `CompressedData`
//! (zlib) with optional `CompressedDataSize`, `HeaderSize` (−1: data at the
//! end of the file), `Offset` (also `Position`, `Origin`) and
//! `TransformMatrix` (also `Rotation`, `Orientation`; axis direction
//! vectors one after the other, as ITK writes them). The world frame of ITK
//! is LPS already.
//!
//! Not supported (clear error): `ElementNumberOfChannels` > 1,
//! `ElementDataFile = LIST` and file patterns, `NDims` > 3.

use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use glam::DVec3;
use mobivis_data::Volume;

use crate::ReadOptions;
use crate::error::{IoError, group, quote};
use crate::samples::{Endian, Layout, SampleType, decode};
use crate::source::{
    Codec, affine, beside, file_len, finish, inflate, integers, numbers, open_data, owned, read_at, read_prefix,
};

/// Longest header we accept.
const MAX_HEADER: u64 = 1 << 20;

fn sample_type(s: &str) -> Option<SampleType> {
    Some(match s.trim().to_ascii_uppercase().as_str() {
        "MET_UCHAR" => SampleType::U8,
        "MET_CHAR" => SampleType::I8,
        "MET_SHORT" => SampleType::I16,
        "MET_USHORT" => SampleType::U16,
        "MET_INT" | "MET_LONG" => SampleType::I32,
        "MET_UINT" | "MET_ULONG" => SampleType::U32,
        "MET_LONG_LONG" => SampleType::I64,
        "MET_ULONG_LONG" => SampleType::U64,
        "MET_FLOAT" => SampleType::F32,
        "MET_DOUBLE" => SampleType::F64,
        _ => return None,
    })
}

/// `Key = Value` lines up to and including `ElementDataFile`; returns the
/// fields and the byte length of the header.
fn parse_header(path: &Path, bytes: &[u8]) -> Result<(Vec<(String, String)>, u64), IoError> {
    let mut fields = Vec::new();
    let mut pos = 0usize;
    while pos < bytes.len() {
        let end = bytes[pos..].iter().position(|&b| b == b'\n');
        let line_end = end.map_or(bytes.len(), |e| pos + e);
        let next = end.map_or(bytes.len(), |e| pos + e + 1);
        let line = String::from_utf8_lossy(&bytes[pos..line_end]).trim().to_string();
        pos = next;
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((k, v)) = line.split_once('=') else {
            if fields.is_empty() {
                return Err(IoError::malformed(path, "not a MetaImage file (the first line is not 'Key = Value')"));
            }
            return Err(IoError::malformed(
                path,
                format!("header line {} is not 'Key = Value' (the header must end with ElementDataFile)", quote(&line)),
            ));
        };
        let key = k.trim().to_ascii_lowercase();
        let done = key == "elementdatafile";
        fields.push((key, v.trim().to_string()));
        if done {
            return Ok((fields, pos as u64));
        }
    }
    Err(IoError::malformed(path, "no ElementDataFile line in the header"))
}

fn yes(v: Option<&str>) -> bool {
    v.is_some_and(|v| matches!(v.to_ascii_lowercase().as_str(), "true" | "1" | "yes"))
}

/// Reads a `.mhd` / `.mha` file.
/// The data file a header names in `ElementDataFile` (as written), from
/// the header's first bytes `head`; `None` for `LOCAL` (an `.mha`).
pub(crate) fn data_file(path: &Path, head: &[u8]) -> Result<Option<String>, IoError> {
    let (fields, _) = parse_header(path, &head[..head.len().min(MAX_HEADER as usize)])?;
    Ok(fields
        .iter()
        .rev()
        .find(|(f, _)| f == "elementdatafile")
        .map(|(_, v)| v.trim().to_string())
        .filter(|v| !v.eq_ignore_ascii_case("local")))
}

pub(crate) fn read(path: &Path, opts: &ReadOptions) -> Result<Volume, IoError> {
    let head = read_prefix(path, MAX_HEADER)?;
    let (fields, header_len) = parse_header(path, &head)?;
    let get = |k: &str| fields.iter().rev().find(|(f, _)| f == k).map(|(_, v)| v.as_str());
    let need = |k: &str, name: &str| get(k).ok_or_else(|| IoError::malformed(path, format!("missing {name}")));

    let nd = integers(path, "NDims", need("ndims", "NDims")?, 1)?[0];
    if !(2..=3).contains(&nd) {
        return Err(IoError::unsupported(path, format!("NDims = {nd} (only 2 and 3)")));
    }
    let nd = nd as usize;
    let ds = integers(path, "DimSize", need("dimsize", "DimSize")?, nd)?;
    let dims = [ds[0], ds[1], if nd == 3 { ds[2] } else { 1 }];
    let ty_s = need("elementtype", "ElementType")?;
    let ty = sample_type(ty_s).ok_or_else(|| IoError::unsupported(path, format!("ElementType {}", quote(ty_s))))?;
    if let Some(c) = get("elementnumberofchannels") {
        let c = integers(path, "ElementNumberOfChannels", c, 1)?[0];
        if c != 1 {
            return Err(IoError::unsupported(path, format!("ElementNumberOfChannels = {c} (only scalar images)")));
        }
    }
    let layout = Layout::new(path, dims, ty, opts.max_bytes)?;
    let msb = yes(get("binarydatabyteordermsb")) || yes(get("elementbyteordermsb"));
    let endian = if msb { Endian::Big } else { Endian::Little };

    let file_name = need("elementdatafile", "ElementDataFile")?;
    let (data_path, base): (PathBuf, u64) = if file_name.eq_ignore_ascii_case("local") {
        (path.to_path_buf(), header_len)
    } else if file_name.to_ascii_uppercase().starts_with("LIST")
        || file_name.contains('%')
        || file_name.split_whitespace().count() > 1
    {
        return Err(IoError::unsupported(
            path,
            format!("ElementDataFile {} (lists and file patterns)", quote(file_name)),
        ));
    } else {
        (beside(path, file_name), 0)
    };
    let header_size = match get("headersize") {
        Some(v) => integers(path, "HeaderSize", v, 1)?[0],
        None => 0,
    };
    if header_size < -1 || header_size > u32::MAX as i128 * 1024 {
        return Err(IoError::malformed(path, format!("HeaderSize = {header_size}")));
    }
    let compressed = yes(get("compresseddata"));
    let bytes = if compressed {
        if header_size == -1 {
            return Err(IoError::malformed(path, "HeaderSize = -1 with CompressedData"));
        }
        let mut f = open_data(path, &data_path)?;
        let start = base + header_size as u64;
        f.seek(SeekFrom::Start(start)).map_err(|e| IoError::os(&data_path, "read", e))?;
        let limit = match get("compresseddatasize") {
            Some(v) => {
                let n = integers(path, "CompressedDataSize", v, 1)?[0];
                let len = file_len(&data_path, &f)?;
                if n < 0 || start as i128 + n > len as i128 {
                    return Err(IoError::truncated(
                        path,
                        format!(
                            "CompressedDataSize = {n} but the data file has {} bytes after offset {start}",
                            group(len.saturating_sub(start).into())
                        ),
                    ));
                }
                n as u64
            }
            None => u64::MAX,
        };
        inflate(path, BufReader::new(f).take(limit), Codec::Zlib, 0, &layout, "compressed data")?
    } else {
        let offset = if header_size == -1 {
            let len = file_len(&data_path, &open_data(path, &data_path)?)?;
            len.checked_sub(layout.nbytes as u64).filter(|&o| o >= base).ok_or_else(|| {
                IoError::truncated(
                    path,
                    format!("data file is {} bytes but the header needs {}", group(len.into()), layout.needs()),
                )
            })?
        } else {
            base + header_size as u64
        };
        read_at(path, &data_path, offset, &layout, false)?
    };
    let data = decode(owned(bytes), &layout, endian, &[]);

    // Geometry.
    let spacing_v = match get("elementspacing").or(get("elementsize")) {
        Some(v) => numbers(path, "ElementSpacing", v, nd)?,
        None => vec![1.0; nd],
    };
    let spacing = [spacing_v[0].abs(), spacing_v[1].abs(), if nd == 3 { spacing_v[2].abs() } else { 1.0 }];
    let origin = match get("offset").or(get("position")).or(get("origin")) {
        Some(v) => numbers(path, "Offset", v, nd)?,
        None => vec![0.0; nd],
    };
    let origin = DVec3::new(origin[0], origin[1], if nd == 3 { origin[2] } else { 0.0 });
    let mut dirs = [DVec3::X, DVec3::Y, DVec3::Z];
    if let Some(v) = get("transformmatrix").or(get("rotation")).or(get("orientation")) {
        let m = numbers(path, "TransformMatrix", v, nd * nd)?;
        for (i, d) in dirs.iter_mut().enumerate().take(nd) {
            let c: Vec<f64> = (0..nd).map(|j| m[i * nd + j]).collect();
            *d = DVec3::new(c[0], c[1], if nd == 3 { c[2] } else { 0.0 });
        }
        if nd == 2 {
            dirs[2] = dirs[0].cross(dirs[1]).normalize_or(DVec3::Z);
        }
    }
    let world = affine([dirs[0] * spacing[0], dirs[1] * spacing[1], dirs[2] * spacing[2]], origin);
    finish(path, &layout, data, spacing, Some(world))
}
