//! NRRD (<https://teem.sourceforge.net/nrrd/format.html>): attached
//! (`.nrrd`) and detached (`.nhdr` + `data file:`) headers; encodings raw,
//! gzip and ascii; every scalar type with all its spellings; `endian`,
//! `spacings`, `space directions` (with `none`), `space origin`, `space`
//! (converted to LPS), `byte skip` (−1 for raw), `line skip`. Dimension 3,
//! 2 (one slice), or more when the extra axes have size 1 and no direction.
//!
//! Not supported (clear error): `data file: LIST` and numbered file
//! patterns, `hex` and `bzip2` encodings, `block` type.

use std::io::{BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use glam::DVec3;
use mobivis_data::Volume;

use crate::ReadOptions;
use crate::error::{IoError, group, quote};
use crate::samples::{Endian, Layout, SampleType, decode, parse_text};
use crate::source::{
    Codec, affine, beside, file_len, finish, inflate, integers, open_data, owned, ras_to_lps, read_at, read_prefix,
};

/// Longest header we accept.
const MAX_HEADER: u64 = 1 << 20;

/// The NRRD spelling of a type.
fn sample_type(s: &str) -> Option<SampleType> {
    let s = s.trim().to_ascii_lowercase();
    let t = match s.split_whitespace().collect::<Vec<_>>().join(" ").as_str() {
        "signed char" | "int8" | "int8_t" => SampleType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => SampleType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => SampleType::I16,
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => SampleType::U16,
        "int" | "signed int" | "int32" | "int32_t" => SampleType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => SampleType::U32,
        "longlong"
        | "long long"
        | "long long int"
        | "signed long long"
        | "signed long long int"
        | "int64"
        | "int64_t" => SampleType::I64,
        "ulonglong" | "unsigned long long" | "unsigned long long int" | "uint64" | "uint64_t" => SampleType::U64,
        "float" => SampleType::F32,
        "double" => SampleType::F64,
        _ => return None,
    };
    Some(t)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Raw,
    Gzip,
    Text,
}

/// One axis: size, world direction (one voxel step) if spatial, spacing.
#[derive(Debug, Clone, Copy)]
struct Axis {
    size: i128,
    dir: Option<DVec3>,
    spacing: Option<f64>,
}

/// Parses `(x,y,z) none (x,y,z)` into one entry per axis.
fn vectors(path: &Path, key: &str, value: &str) -> Result<Vec<Option<DVec3>>, IoError> {
    let bad = || IoError::malformed(path, format!("{key}: cannot parse {}", quote(value)));
    let mut out = Vec::new();
    let mut rest = value.trim();
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix("none") {
            out.push(None);
            rest = r.trim_start();
        } else if let Some(r) = rest.strip_prefix('(') {
            let end = r.find(')').ok_or_else(bad)?;
            let v: Vec<f64> =
                r[..end].split(',').map(|s| s.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?;
            if !(2..=3).contains(&v.len()) || v.iter().any(|x| !x.is_finite()) {
                return Err(bad());
            }
            out.push(Some(DVec3::new(v[0], v[1], v.get(2).copied().unwrap_or(0.0))));
            rest = r[end + 1..].trim_start();
        } else {
            return Err(bad());
        }
    }
    Ok(out)
}

/// Header fields we use, in file order resolved.
#[derive(Default)]
struct Header {
    fields: Vec<(String, String)>,
    /// Bytes of the header including the blank line (attached data start).
    len: Option<u64>,
}

impl Header {
    fn get(&self, key: &str) -> Option<&str> {
        self.fields.iter().rev().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header, IoError> {
    if !bytes.starts_with(b"NRRD000") {
        return Err(IoError::malformed(path, "not a NRRD file (no NRRD000x magic)"));
    }
    let mut h = Header::default();
    let mut pos = 0usize;
    let mut first = true;
    while pos < bytes.len() {
        let end = bytes[pos..].iter().position(|&b| b == b'\n');
        let line_end = end.map_or(bytes.len(), |e| pos + e);
        let next = end.map_or(bytes.len(), |e| pos + e + 1);
        let line = String::from_utf8_lossy(&bytes[pos..line_end]);
        let line = line.trim_end_matches('\r');
        pos = next;
        if first {
            first = false;
            continue;
        }
        if line.trim().is_empty() {
            h.len = Some(pos as u64);
            break;
        }
        if line.starts_with('#') || line.contains(":=") {
            continue;
        }
        let Some((k, v)) = line.split_once(':') else {
            return Err(IoError::malformed(path, format!("header line {} is not 'field: value'", quote(line))));
        };
        h.fields.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
        if k.trim().eq_ignore_ascii_case("data file") || k.trim().eq_ignore_ascii_case("datafile") {
            let v = v.trim();
            if v.starts_with("LIST") || v.split_whitespace().count() > 1 {
                return Err(IoError::unsupported(
                    path,
                    format!("data file {} (lists and numbered file patterns)", quote(v)),
                ));
            }
        }
    }
    Ok(h)
}

/// Builds the three axes from `dimension`, `sizes`, `space directions`,
/// `spacings`.
fn axes(path: &Path, h: &Header) -> Result<Vec<Axis>, IoError> {
    let dim_s = h.get("dimension").ok_or_else(|| IoError::malformed(path, "missing 'dimension' field"))?;
    let n = integers(path, "dimension", dim_s, 1)?[0];
    if !(1..=16).contains(&n) {
        return Err(IoError::malformed(path, format!("dimension {n} out of range")));
    }
    let n = n as usize;
    let sizes =
        integers(path, "sizes", h.get("sizes").ok_or_else(|| IoError::malformed(path, "missing 'sizes' field"))?, n)?;
    let dirs = match h.get("space directions") {
        Some(v) => {
            let d = vectors(path, "space directions", v)?;
            if d.len() != n {
                return Err(IoError::malformed(
                    path,
                    format!("space directions has {} entries for dimension {n}", d.len()),
                ));
            }
            d
        }
        None => vec![None; n],
    };
    let spacings: Vec<Option<f64>> = match h.get("spacings") {
        Some(v) => {
            let t: Vec<&str> = v.split_whitespace().collect();
            if t.len() != n {
                return Err(IoError::malformed(path, format!("spacings has {} entries for dimension {n}", t.len())));
            }
            t.iter().map(|s| s.parse::<f64>().ok().filter(|x| x.is_finite() && *x != 0.0).map(f64::abs)).collect()
        }
        None => vec![None; n],
    };
    let mut axes: Vec<Axis> = (0..n).map(|i| Axis { size: sizes[i], dir: dirs[i], spacing: spacings[i] }).collect();
    while axes.len() > 3 {
        let Some(i) = axes.iter().position(|a| a.size == 1 && a.dir.is_none()) else {
            return Err(IoError::unsupported(path, format!("{n}-D data (only 3-D volumes and 2-D slices are read)")));
        };
        axes.remove(i);
    }
    while axes.len() < 3 {
        axes.push(Axis { size: 1, dir: None, spacing: None });
    }
    Ok(axes)
}

/// Reads a NRRD file (attached or detached header).
/// The data file a detached header names (as written in it), from the
/// header's first bytes `head`; `None` for an attached header.
pub(crate) fn data_file(path: &Path, head: &[u8]) -> Result<Option<String>, IoError> {
    let h = parse_header(path, &head[..head.len().min(MAX_HEADER as usize)])?;
    Ok(h.get("data file").or(h.get("datafile")).map(|s| s.trim().to_string()))
}

pub(crate) fn read(path: &Path, opts: &ReadOptions) -> Result<Volume, IoError> {
    let head = read_prefix(path, MAX_HEADER)?;
    let h = parse_header(path, &head)?;
    let ty_s = h.get("type").ok_or_else(|| IoError::malformed(path, "missing 'type' field"))?;
    let ty = sample_type(ty_s).ok_or_else(|| IoError::unsupported(path, format!("type {}", quote(ty_s))))?;
    let enc = match h.get("encoding").map(|s| s.to_ascii_lowercase()).as_deref() {
        Some("raw") => Encoding::Raw,
        Some("gz" | "gzip") => Encoding::Gzip,
        Some("txt" | "text" | "ascii") => Encoding::Text,
        Some(other) => return Err(IoError::unsupported(path, format!("encoding {}", quote(other)))),
        None => return Err(IoError::malformed(path, "missing 'encoding' field")),
    };
    let endian = match h.get("endian").map(|s| s.to_ascii_lowercase()).as_deref() {
        Some("little") => Endian::Little,
        Some("big") => Endian::Big,
        Some(other) => return Err(IoError::malformed(path, format!("endian {}", quote(other)))),
        None if ty.size() > 1 && enc != Encoding::Text => {
            return Err(IoError::malformed(path, "missing 'endian' field"));
        }
        None => Endian::Little,
    };
    let axes = axes(path, &h)?;
    let layout = Layout::new(path, [axes[0].size, axes[1].size, axes[2].size], ty, opts.max_bytes)?;

    // Where the data is.
    let (data_path, base): (PathBuf, u64) = match h.get("data file").or(h.get("datafile")) {
        Some(name) => (beside(path, name), 0),
        None => match h.len {
            Some(len) => (path.to_path_buf(), len),
            None => return Err(IoError::truncated(path, "header has no blank line and no data file: no data")),
        },
    };
    let line_skip = match h.get("line skip").or(h.get("lineskip")) {
        Some(v) => integers(path, "line skip", v, 1)?[0],
        None => 0,
    };
    let byte_skip = match h.get("byte skip").or(h.get("byteskip")) {
        Some(v) => integers(path, "byte skip", v, 1)?[0],
        None => 0,
    };
    if line_skip < 0 || byte_skip < -1 || (byte_skip == -1 && enc != Encoding::Raw) {
        return Err(IoError::malformed(
            path,
            format!("line skip {line_skip} / byte skip {byte_skip} not allowed here"),
        ));
    }
    let start = skip_lines(path, &data_path, base, line_skip as u64)?;
    let bytes = match enc {
        Encoding::Raw => {
            let offset = if byte_skip == -1 {
                let len = file_len(&data_path, &open_data(path, &data_path)?)?;
                len.checked_sub(layout.nbytes as u64).filter(|&o| o >= start).ok_or_else(|| {
                    IoError::truncated(
                        path,
                        format!("data file is {} bytes but the header needs {}", group(len.into()), layout.needs()),
                    )
                })?
            } else {
                start.saturating_add(byte_skip as u64)
            };
            read_at(path, &data_path, offset, &layout, false)?
        }
        Encoding::Gzip => {
            let mut f = open_data(path, &data_path)?;
            f.seek(SeekFrom::Start(start)).map_err(|e| IoError::os(&data_path, "read", e))?;
            inflate(path, BufReader::new(f), Codec::Gzip, byte_skip as u64, &layout, "data")?
        }
        Encoding::Text => {
            let mut f = open_data(path, &data_path)?;
            f.seek(SeekFrom::Start(start.saturating_add(byte_skip.max(0) as u64)))
                .map_err(|e| IoError::os(&data_path, "read", e))?;
            let limit = opts.max_bytes.saturating_mul(4).saturating_add(1 << 20);
            let mut text = Vec::new();
            f.take(limit).read_to_end(&mut text).map_err(|e| IoError::os(&data_path, "read", e))?;
            parse_text(path, &text, &layout, "ascii data")?
        }
    };
    let endian = if enc == Encoding::Text { Endian::Little } else { endian };
    let data = decode(owned(bytes), &layout, endian, &[]);

    // Geometry.
    let space = h.get("space").map(|s| s.to_ascii_lowercase());
    let origin = match h.get("space origin") {
        Some(v) => vectors(path, "space origin", v)?.first().copied().flatten(),
        None => None,
    };
    let spacing: Vec<f64> =
        axes.iter().map(|a| a.dir.map(|d| d.length()).filter(|&l| l > 0.0).or(a.spacing).unwrap_or(1.0)).collect();
    let all_spatial = axes.iter().all(|a| a.dir.is_some() || a.size == 1);
    let world = if axes.iter().any(|a| a.dir.is_some()) && all_spatial {
        let d: Vec<DVec3> = axes.iter().map(|a| a.dir.unwrap_or(DVec3::ZERO)).collect();
        let mut d = [d[0], d[1], d[2]];
        // A missing direction (a slice of size 1): the normal of the others.
        for i in 0..3 {
            if d[i] == DVec3::ZERO {
                let n = d[(i + 1) % 3].cross(d[(i + 2) % 3]).normalize_or_zero();
                d[i] = n * spacing[i];
            }
        }
        let m = affine(d, origin.unwrap_or(DVec3::ZERO));
        Some(match space.as_deref() {
            Some("right-anterior-superior" | "ras" | "right-anterior-superior-time" | "rast") => ras_to_lps(m),
            Some("left-anterior-superior" | "las" | "left-anterior-superior-time" | "last") => {
                glam::DMat4::from_diagonal(glam::DVec4::new(1.0, -1.0, 1.0, 1.0)) * m
            }
            _ => m,
        })
    } else {
        origin.map(|o| affine([DVec3::X * spacing[0], DVec3::Y * spacing[1], DVec3::Z * spacing[2]], o))
    };
    finish(path, &layout, data, [spacing[0], spacing[1], spacing[2]], world)
}

/// Offset after `lines` newlines from `base` in `data`.
fn skip_lines(header: &Path, data: &Path, base: u64, lines: u64) -> Result<u64, IoError> {
    if lines == 0 {
        return Ok(base);
    }
    let mut f = open_data(header, data)?;
    f.seek(SeekFrom::Start(base)).map_err(|e| IoError::os(data, "read", e))?;
    let mut r = BufReader::new(f);
    let mut pos = base;
    let mut line = Vec::new();
    for done in 0..lines {
        line.clear();
        let n = (&mut r).take(MAX_HEADER).read_until(b'\n', &mut line).map_err(|e| IoError::os(data, "read", e))?;
        if n == 0 || line.last() != Some(&b'\n') {
            return Err(IoError::truncated(
                header,
                format!("data file ends after {done} of {lines} lines of line skip"),
            ));
        }
        pos += n as u64;
    }
    Ok(pos)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_spellings() {
        for (s, t) in [
            ("short", SampleType::I16),
            ("signed short int", SampleType::I16),
            ("unsigned  char", SampleType::U8),
            ("uchar", SampleType::U8),
            ("signed char", SampleType::I8),
            ("unsigned long long int", SampleType::U64),
            ("double", SampleType::F64),
            ("uint32_t", SampleType::U32),
        ] {
            assert_eq!(sample_type(s), Some(t), "{s}");
        }
        assert_eq!(sample_type("block"), None);
        assert_eq!(sample_type("char"), None);
    }

    #[test]
    fn direction_vectors() {
        let p = Path::new("x.nhdr");
        let v = vectors(p, "sd", "(1,0,0) none ( 0 , 2 ,0.5)").unwrap();
        assert_eq!(v, vec![Some(DVec3::X), None, Some(DVec3::new(0.0, 2.0, 0.5))]);
        assert!(vectors(p, "sd", "(1,0").is_err());
        assert!(vectors(p, "sd", "(1,nan,0)").is_err());
        assert!(vectors(p, "sd", "[1,0,0]").is_err());
    }
}
