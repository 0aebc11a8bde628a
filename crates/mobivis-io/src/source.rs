//! Shared plumbing of the readers: bounded file reads, bounded
//! decompression, small text-header helpers and the final `Volume` build.
//!
//! Every file a reader opens goes through here, so the same readers read
//! files a page holds in memory (fetched or dropped: a browser has no file
//! system): inside [`with_memory_files`] paths name those files only and
//! the disk is never touched.

use std::borrow::Cow;
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{DMat4, DVec3, DVec4, Vec3};
use mobivis_data::{Volume, VoxelData};

use crate::error::{IoError, group, quote};
use crate::samples::Layout;

/// Files held in memory, by normalized path ([`with_memory_files`]).
type MemoryFiles = BTreeMap<PathBuf, Arc<[u8]>>;

thread_local! {
    static MEMORY: RefCell<Option<MemoryFiles>> = const { RefCell::new(None) };
}

/// Runs `f` with `files` (path, bytes) as the only files there are: every
/// reader called inside reads them (a header's data file beside it, a
/// DICOM folder's files under the folder's path) and never the disk.
pub fn with_memory_files<T>(files: impl IntoIterator<Item = (PathBuf, Vec<u8>)>, f: impl FnOnce() -> T) -> T {
    let map: MemoryFiles = files.into_iter().map(|(p, b)| (normalize(&p), Arc::from(b))).collect();
    let previous = MEMORY.with(|m| m.replace(Some(map)));
    let out = f();
    MEMORY.with(|m| *m.borrow_mut() = previous);
    out
}

/// `path` without `.` components and with `..` applied (memory paths only).
fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// What `f` finds of the memory files, or `None` outside [`with_memory_files`].
fn in_memory<T>(f: impl FnOnce(&MemoryFiles) -> T) -> Option<T> {
    MEMORY.with(|m| m.borrow().as_ref().map(f))
}

/// An open file: on disk, or in memory.
#[derive(Debug)]
pub(crate) enum Handle {
    /// A file on disk.
    Disk(File),
    /// One of the memory files.
    Memory(Cursor<Arc<[u8]>>),
}

impl Read for Handle {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Handle::Disk(f) => f.read(buf),
            Handle::Memory(c) => c.read(buf),
        }
    }
}

impl Seek for Handle {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        match self {
            Handle::Disk(f) => f.seek(pos),
            Handle::Memory(c) => c.seek(pos),
        }
    }
}

fn open_handle(path: &Path) -> std::io::Result<Handle> {
    match in_memory(|m| m.get(&normalize(path)).cloned()) {
        Some(Some(bytes)) => Ok(Handle::Memory(Cursor::new(bytes))),
        Some(None) => Err(std::io::ErrorKind::NotFound.into()),
        None => File::open(path).map(Handle::Disk),
    }
}

/// Whether `path` is a folder (in memory: whether files lie under it).
pub(crate) fn is_dir(path: &Path) -> bool {
    let p = normalize(path);
    in_memory(|m| m.keys().any(|k| k.starts_with(&p) && *k != p)).unwrap_or_else(|| path.is_dir())
}

/// Whether `path` is a file or a folder.
pub(crate) fn exists(path: &Path) -> bool {
    let p = normalize(path);
    in_memory(|m| m.keys().any(|k| k.starts_with(&p))).unwrap_or_else(|| path.exists())
}

/// Whether `path` is a file.
pub(crate) fn is_file(path: &Path) -> bool {
    in_memory(|m| m.contains_key(&normalize(path))).unwrap_or_else(|| path.is_file())
}

/// The files directly in folder `dir` (not sub-folders), sorted.
pub(crate) fn list_files(dir: &Path) -> Result<Vec<PathBuf>, IoError> {
    let d = normalize(dir);
    if let Some(files) =
        in_memory(|m| m.keys().filter(|k| k.parent() == Some(d.as_path())).cloned().collect::<Vec<_>>())
    {
        return Ok(files);
    }
    let mut files = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| IoError::os(dir, "read folder", e))? {
        let e = e.map_err(|e| IoError::os(dir, "read folder", e))?;
        if e.path().is_file() {
            files.push(e.path());
        }
    }
    files.sort();
    Ok(files)
}

/// Opens `path` for reading (a missing file is [`IoError::NotFound`]).
pub(crate) fn open(path: &Path) -> Result<Handle, IoError> {
    open_handle(path).map_err(|e| IoError::os(path, "open", e))
}

/// Opens the data file a header names; errors that are the header's fault
/// (missing file, impossible name) are reported on the header.
pub(crate) fn open_data(header: &Path, data: &Path) -> Result<Handle, IoError> {
    if is_dir(data) {
        return Err(IoError::malformed(header, format!("data file {} is a folder", data.display())));
    }
    open_handle(data).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => IoError::not_found(header, format!("data file {} not found", data.display())),
        std::io::ErrorKind::InvalidInput | std::io::ErrorKind::InvalidFilename => IoError::malformed(
            header,
            format!("data file name {} is not a valid file name", quote(&data.display().to_string())),
        ),
        _ => IoError::os(data, "open", e),
    })
}

/// Length of the file at `path`.
pub(crate) fn file_len(path: &Path, file: &Handle) -> Result<u64, IoError> {
    match file {
        Handle::Disk(f) => Ok(f.metadata().map_err(|e| IoError::os(path, "read", e))?.len()),
        Handle::Memory(c) => Ok(c.get_ref().len() as u64),
    }
}

/// Up to `max` bytes from the start of `path` (headers).
pub(crate) fn read_prefix(path: &Path, max: u64) -> Result<Vec<u8>, IoError> {
    let mut buf = Vec::new();
    open(path)?.take(max).read_to_end(&mut buf).map_err(|e| IoError::os(path, "read", e))?;
    Ok(buf)
}

/// The whole file, for text formats whose data is in the text. Refuses
/// files larger than four times the memory cap (plus 1 MiB for headers).
pub(crate) fn read_whole(path: &Path, cap: u64) -> Result<Vec<u8>, IoError> {
    let file = open(path)?;
    let len = file_len(path, &file)?;
    let limit = cap.saturating_mul(4).saturating_add(1 << 20);
    if len > limit {
        return Err(IoError::too_large(path, "reading the whole file", len.into(), limit));
    }
    let mut buf = Vec::with_capacity(len as usize);
    file.take(limit).read_to_end(&mut buf).map_err(|e| IoError::os(path, "read", e))?;
    Ok(buf)
}

/// Resolves a data file named in a header relative to the header's folder.
pub(crate) fn beside(header: &Path, name: &str) -> PathBuf {
    let p = Path::new(name);
    if p.is_absolute() { p.to_path_buf() } else { header.parent().unwrap_or(Path::new("")).join(p) }
}

/// What the size check of a data file reports about it.
pub(crate) fn data_label(header: &Path, data: &Path) -> String {
    if header == data { "file".to_string() } else { format!("data file {}", data.display()) }
}

/// Reads `layout.nbytes` bytes at `offset` of `data` (which may be the
/// header file itself). `exact`: the file must end right after the data.
/// Errors name `header`.
pub(crate) fn read_at(
    header: &Path,
    data: &Path,
    offset: u64,
    layout: &Layout,
    exact: bool,
) -> Result<Vec<u8>, IoError> {
    let mut file = open_data(header, data)?;
    let len = file_len(data, &file)?;
    let need = offset as u128 + layout.nbytes as u128;
    if (len as u128) < need || (exact && len as u128 != need) {
        let by = if exact { "raw layout" } else { "header" };
        let needs = if offset > 0 {
            format!("{}: {} bytes before the data + {}", group(need), group(offset.into()), layout.needs())
        } else {
            layout.needs()
        };
        return Err(IoError::truncated(
            header,
            format!(
                "{} is {} bytes but the {by} needs {needs}{}",
                data_label(header, data),
                group(len.into()),
                if exact { " exactly" } else { "" }
            ),
        ));
    }
    file.seek(SeekFrom::Start(offset)).map_err(|e| IoError::os(data, "read", e))?;
    let mut buf = vec![0u8; layout.nbytes];
    file.read_exact(&mut buf).map_err(|e| IoError::os(data, "read", e))?;
    Ok(buf)
}

/// Compression of a stream of samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Codec {
    Gzip,
    Zlib,
}

/// Decompresses `input`, discards `skip` bytes, then reads exactly
/// `layout.nbytes` bytes; never reads (or allocates) more. `what` names the
/// stream in messages.
pub(crate) fn inflate(
    header: &Path,
    input: impl Read,
    codec: Codec,
    skip: u64,
    layout: &Layout,
    what: &str,
) -> Result<Vec<u8>, IoError> {
    let mut dec: Box<dyn Read> = match codec {
        Codec::Gzip => Box::new(flate2::read::MultiGzDecoder::new(input)),
        Codec::Zlib => Box::new(flate2::read::ZlibDecoder::new(input)),
    };
    let name = match codec {
        Codec::Gzip => "gzip",
        Codec::Zlib => "zlib",
    };
    let corrupt = |e: std::io::Error| IoError::malformed(header, format!("{what}: corrupt {name} data ({e})"));
    if skip > 0 {
        let got = std::io::copy(&mut (&mut dec).take(skip), &mut std::io::sink()).map_err(corrupt)?;
        if got < skip {
            return Err(IoError::truncated(
                header,
                format!(
                    "{what}: {name} data ends after {} bytes, before the {}-byte skip",
                    group(got.into()),
                    group(skip.into())
                ),
            ));
        }
    }
    let buf = read_growing(&mut dec, layout.nbytes).map_err(corrupt)?;
    if buf.len() < layout.nbytes {
        return Err(IoError::truncated(
            header,
            format!(
                "{what}: {name} data decompresses to {} bytes but the header needs {}",
                group(buf.len() as u128),
                layout.needs()
            ),
        ));
    }
    Ok(buf)
}

/// Reads up to `n` bytes, growing the buffer as data arrives (doubling,
/// clamped to `n`): a tiny stream that claims a huge volume never gets the
/// whole claim allocated, and no allocation ever exceeds `n`.
pub(crate) fn read_growing(r: &mut impl Read, n: usize) -> std::io::Result<Vec<u8>> {
    let mut buf = Vec::new();
    let mut filled = 0;
    while filled < n {
        if filled == buf.len() {
            grow(&mut buf, filled + 1, n);
            buf.resize(buf.capacity().min(n), 0);
        }
        match r.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(k) => filled += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    buf.truncate(filled);
    Ok(buf)
}

/// Makes room for `need` bytes in `buf`, doubling (from 64 KiB) but never
/// beyond `total`.
pub(crate) fn grow(buf: &mut Vec<u8>, need: usize, total: usize) {
    if buf.capacity() < need {
        let target = need.max(buf.capacity().saturating_mul(2)).max(1 << 16).min(total.max(need));
        buf.reserve_exact(target - buf.len());
    }
}

/// Parses `n` numbers separated by whitespace and/or commas.
pub(crate) fn numbers(path: &Path, key: &str, value: &str, n: usize) -> Result<Vec<f64>, IoError> {
    let v: Vec<&str> = value.split(|c: char| c.is_whitespace() || c == ',').filter(|s| !s.is_empty()).collect();
    let bad = || IoError::malformed(path, format!("{key}: expected {n} numbers, got {}", quote(value)));
    if v.len() < n {
        return Err(bad());
    }
    v[..n].iter().map(|s| s.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(bad)).collect()
}

/// Parses `n` integers (dimensions, sizes, extents).
pub(crate) fn integers(path: &Path, key: &str, value: &str, n: usize) -> Result<Vec<i128>, IoError> {
    let v: Vec<&str> = value.split_whitespace().collect();
    let bad = || IoError::malformed(path, format!("{key}: expected {n} integers, got {}", quote(value)));
    if v.len() < n {
        return Err(bad());
    }
    v[..n].iter().map(|s| s.parse::<i128>().map_err(|_| bad())).collect()
}

/// Voxel index → world from the world vectors of the three axes (one
/// voxel step each) and the position of voxel 0.
pub(crate) fn affine(axes: [DVec3; 3], origin: DVec3) -> DMat4 {
    DMat4::from_cols(axes[0].extend(0.0), axes[1].extend(0.0), axes[2].extend(0.0), origin.extend(1.0))
}

/// RAS → LPS: negates the x and y rows.
pub(crate) fn ras_to_lps(m: DMat4) -> DMat4 {
    DMat4::from_diagonal(DVec4::new(-1.0, -1.0, 1.0, 1.0)) * m
}

/// Builds the volume: spacing must be positive and finite; `world`
/// (voxel → LPS mm), when given, replaces the spacing-only transform
/// (a singular one is ignored, as [`Volume::set_world`] does).
pub(crate) fn finish(
    path: &Path,
    layout: &Layout,
    data: VoxelData,
    spacing: [f64; 3],
    world: Option<DMat4>,
) -> Result<Volume, IoError> {
    if spacing.iter().any(|s| !(s.is_finite() && *s > 0.0 && *s < 1e30)) {
        return Err(IoError::malformed(path, format!("voxel spacing {spacing:?} must be positive and finite")));
    }
    let sp = Vec3::new(spacing[0] as f32, spacing[1] as f32, spacing[2] as f32);
    let mut v = Volume::new(layout.dims, sp, data).map_err(|e| IoError::malformed(path, e.to_string()))?;
    if let Some(w) = world {
        v.set_world(w.as_mat4());
    }
    Ok(v)
}

/// Shorthand: decode a whole buffer owned by the reader.
pub(crate) fn owned(b: Vec<u8>) -> Cow<'static, [u8]> {
    Cow::Owned(b)
}
