//! Mesh readers: glTF 2.0 (`.gltf`, `.glb`), OBJ + MTL, PLY, OFF and
//! Bézier-patch files (the Utah teapot), all producing a
//! [`mobivis_data::Scene`] in world space.
//!
//! Every reader goes through the same steps: the file is read whole (at
//! most [`MeshOptions::max_bytes`]; a gzip stream is inflated with that
//! limit), parsed into meshes with every declared count checked against
//! the bytes present and the cap *before* anything is allocated, then
//! finished here ([`finish`]): missing normals generated, broken normals
//! repaired, tangents generated where a normal map needs them, empty meshes
//! dropped, and the whole scene validated.

mod accessor;
mod bezier;
mod glb_write;
mod gltf;
mod obj;
mod off;
mod ply;
mod texture;

pub(crate) use texture::decode as decode_texture;

use std::io::Read;
use std::path::{Component, Path, PathBuf};

use mobivis_data::mesh::generate_normals;
use mobivis_data::{Aabb, Scene};

use crate::error::{IoError, group, quote};
use crate::source::{file_len, open, read_growing};

pub use bezier::{
    BezierPatch, bezier_subdivisions_for, evaluate_bezier_patch, read_bezier_patches, tessellate_bezier_patches,
};
pub use glb_write::write_glb;

/// How to read a mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshOptions {
    /// Memory cap in bytes: the file (inflated, for gzip), external glTF
    /// buffers and images, decoded textures and the output arrays together.
    /// A file that would need more is rejected with [`IoError::TooLarge`]
    /// before anything large is allocated. Default 4 GiB.
    pub max_bytes: u64,
    /// Quads per side of each Bézier patch (`teapot.bez`): a patch becomes
    /// `n × n` quads, two triangles each. Default 16 (the 28-patch teapot
    /// then has 14,336 triangles; [`bezier_subdivisions_for`] picks `n` for
    /// a target count, 17 for the seed's 15.7K).
    pub teapot_subdivisions: u32,
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions { max_bytes: 4 << 30, teapot_subdivisions: 16 }
    }
}

/// The mesh formats [`read_mesh`] knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum MeshFormat {
    /// glTF 2.0 JSON (`.gltf`) with external or embedded (`data:`) buffers.
    Gltf,
    /// Binary glTF 2.0 (`.glb`).
    Glb,
    /// Wavefront OBJ (`.obj`) with its MTL material libraries.
    Obj,
    /// Stanford PLY (`.ply`), ASCII or binary.
    Ply,
    /// Geomview / Princeton OFF (`.off`).
    Off,
    /// Geomview bicubic Bézier patches (`.bez`, `BBP` / `BEZ33`).
    Bezier,
}

impl MeshFormat {
    /// Guesses the format of `path` from its extension (a trailing `.gz`
    /// ignored), then from its first bytes (inflated when gzip). `None`
    /// when nothing matches or the file cannot be read.
    pub fn detect(path: &Path) -> Option<MeshFormat> {
        by_name(path).or_else(|| {
            let head = crate::source::read_prefix(path, 4096).ok()?;
            sniff(&peek_gz(&head))
        })
    }

    /// Human-readable name for messages.
    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::Gltf => "glTF",
            MeshFormat::Glb => "binary glTF",
            MeshFormat::Obj => "OBJ",
            MeshFormat::Ply => "PLY",
            MeshFormat::Off => "OFF",
            MeshFormat::Bezier => "Bézier patches",
        }
    }
}

/// What reading a mesh found besides the scene.
#[derive(Debug, Clone, PartialEq, Default)]
#[non_exhaustive]
pub struct MeshReport {
    /// The format read.
    pub format: Option<MeshFormat>,
    /// The file was gzip-compressed.
    pub gzipped: bool,
    /// Bounds of the whole scene.
    pub bounds: Aabb,
    /// Distinct source meshes (a glTF mesh instanced by several nodes counts once).
    pub source_meshes: usize,
    /// Triangles of the distinct source meshes, each counted once (the
    /// scene itself holds every instance).
    pub source_triangles: u64,
    /// Primitives or faces skipped because they are not triangles (glTF
    /// points and lines, OBJ points and lines, PLY / OFF faces with fewer
    /// than three vertices).
    pub skipped_primitives: usize,
    /// Meshes whose normals were generated because the file had none.
    pub generated_normals: usize,
    /// Vertices whose normal in the file was zero or not finite, replaced
    /// by the generated one.
    pub repaired_normals: usize,
    /// Meshes whose tangents were generated for a normal map.
    pub generated_tangents: usize,
    /// Other things worth knowing (skipped parts, missing MTL files, …),
    /// one line each.
    pub warnings: Vec<String>,
}

impl MeshReport {
    /// Records a warning (at most 100 are kept, then one summary line).
    pub(crate) fn warn(&mut self, w: impl Into<String>) {
        const MAX: usize = 100;
        if self.warnings.len() < MAX {
            self.warnings.push(w.into());
        } else if self.warnings.len() == MAX {
            self.warnings.push("… more warnings omitted".to_string());
        }
    }
}

/// Reads the mesh file at `path` ([`MeshFormat::detect`] picks the reader)
/// into a world-space scene with normals on every mesh.
pub fn read_mesh(path: &Path, opts: &MeshOptions) -> Result<Scene, IoError> {
    read_mesh_with_report(path, opts).map(|(s, _)| s)
}

/// [`read_mesh`] turned y-up, the frame mobivis renders meshes in: with
/// `z_up`, +Z becomes +Y (a rotation about +X); `None` takes the format's
/// convention — Bézier patch files are z-up, the others y-up.
pub fn read_mesh_y_up(path: &Path, opts: &MeshOptions, z_up: Option<bool>) -> Result<Scene, IoError> {
    let z_up = z_up.unwrap_or_else(|| MeshFormat::detect(path) == Some(MeshFormat::Bezier));
    let mut scene = read_mesh(path, opts)?;
    if z_up {
        let r = glam::Mat4::from_rotation_x(-std::f32::consts::FRAC_PI_2);
        for m in &mut scene.meshes {
            m.transform(r).map_err(|e| IoError::invalid_argument(path, e.to_string()))?;
        }
    }
    Ok(scene)
}

/// [`read_mesh`], also returning what the reader found and fixed.
pub fn read_mesh_with_report(path: &Path, opts: &MeshOptions) -> Result<(Scene, MeshReport), IoError> {
    if crate::source::is_dir(path) {
        return Err(IoError::invalid_argument(path, "is a folder, not a mesh file"));
    }
    let mut budget = Budget::new(opts.max_bytes);
    let mut report = MeshReport::default();
    let (bytes, gzipped) = load(path, &mut budget)?;
    report.gzipped = gzipped;
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(IoError::malformed(path, "empty file"));
    }
    let format = by_name(path).or_else(|| sniff(&bytes)).ok_or_else(|| {
        IoError::unsupported(path, "unknown mesh format (expected .gltf, .glb, .obj, .ply(.gz), .off or .bez)")
    })?;
    report.format = Some(format);
    let scene = match format {
        MeshFormat::Gltf => gltf::read(path, &bytes, false, &mut budget, &mut report)?,
        MeshFormat::Glb => gltf::read(path, &bytes, true, &mut budget, &mut report)?,
        MeshFormat::Obj => obj::read(path, &bytes, &mut budget, &mut report)?,
        MeshFormat::Ply => ply::read(path, &bytes, &mut budget, &mut report)?,
        MeshFormat::Off => off::read(path, &bytes, &mut budget, &mut report)?,
        MeshFormat::Bezier => bezier::read(path, &bytes, opts.teapot_subdivisions, &mut budget)?,
    };
    drop(bytes);
    let scene = finish(path, scene, &mut report)?;
    Ok((scene, report))
}

/// Format from a file name (a trailing `.gz` ignored).
fn by_name(path: &Path) -> Option<MeshFormat> {
    let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
    let name = name.strip_suffix(".gz").unwrap_or(&name);
    let ext = name.rsplit_once('.')?.1;
    Some(match ext {
        "gltf" => MeshFormat::Gltf,
        "glb" => MeshFormat::Glb,
        "obj" => MeshFormat::Obj,
        "ply" => MeshFormat::Ply,
        "off" => MeshFormat::Off,
        "bez" | "bbp" => MeshFormat::Bezier,
        _ => return None,
    })
}

/// Format from the first bytes of a file (already inflated).
fn sniff(head: &[u8]) -> Option<MeshFormat> {
    let text = String::from_utf8_lossy(&head[..head.len().min(4096)]);
    let first = text.split_whitespace().next().unwrap_or("");
    if head.starts_with(b"glTF") {
        Some(MeshFormat::Glb)
    } else if head.starts_with(b"ply\n") || head.starts_with(b"ply\r\n") {
        Some(MeshFormat::Ply)
    } else if off::is_header_keyword(first) {
        Some(MeshFormat::Off)
    } else if bezier::is_keyword(first) {
        Some(MeshFormat::Bezier)
    } else if text.trim_start().starts_with('{') && text.contains("\"asset\"") {
        Some(MeshFormat::Gltf)
    } else if text.lines().any(|l| {
        let l = l.trim_start();
        ["v ", "vt ", "vn ", "f ", "mtllib ", "usemtl ", "o ", "g "].iter().any(|k| l.starts_with(k))
    }) {
        Some(MeshFormat::Obj)
    } else {
        None
    }
}

/// The first bytes of a possibly gzipped prefix, inflated (best effort).
fn peek_gz(head: &[u8]) -> Vec<u8> {
    if !head.starts_with(&[0x1f, 0x8b]) {
        return head.to_vec();
    }
    let mut out = Vec::new();
    let _ = flate2::read::MultiGzDecoder::new(head).take(4096).read_to_end(&mut out);
    out
}

/// The memory cap and what has been spent of it.
pub(crate) struct Budget {
    cap: u64,
    used: u64,
}

impl Budget {
    pub(crate) fn new(cap: u64) -> Self {
        Budget { cap, used: 0 }
    }

    /// Bytes still available.
    pub(crate) fn left(&self) -> u64 {
        self.cap.saturating_sub(self.used)
    }

    /// Spends `bytes` on `what`, or fails with [`IoError::TooLarge`].
    pub(crate) fn take(&mut self, path: &Path, what: impl FnOnce() -> String, bytes: u128) -> Result<(), IoError> {
        let total = bytes.saturating_add(u128::from(self.used));
        if total > u128::from(self.cap) {
            return Err(IoError::too_large(path, what(), total, self.cap));
        }
        self.used = total as u64;
        Ok(())
    }
}

/// Reads the whole file (inflated when it is gzip), within the budget.
fn load(path: &Path, budget: &mut Budget) -> Result<(Vec<u8>, bool), IoError> {
    let bytes = read_file(path, path, budget)?;
    if !bytes.starts_with(&[0x1f, 0x8b]) {
        return Ok((bytes, false));
    }
    let limit = budget.left();
    let mut dec = flate2::read::MultiGzDecoder::new(&bytes[..]).take(limit.saturating_add(1));
    let out = read_growing(&mut dec, usize::try_from(limit.saturating_add(1)).unwrap_or(usize::MAX))
        .map_err(|e| IoError::malformed(path, format!("corrupt gzip data ({e})")))?;
    if out.len() as u64 > limit {
        return Err(IoError::too_large(
            path,
            "the inflated gzip data",
            u128::from(budget.used) + out.len() as u128,
            budget.cap,
        ));
    }
    budget.take(path, || "the inflated gzip data".into(), out.len() as u128)?;
    Ok((out, true))
}

/// Reads `file` whole within the budget; errors about the file's
/// absence are reported on `model` (the file that names it).
pub(crate) fn read_file(model: &Path, file: &Path, budget: &mut Budget) -> Result<Vec<u8>, IoError> {
    let f = if model == file { open(file)? } else { crate::source::open_data(model, file)? };
    let len = file_len(file, &f)?;
    let what = || {
        if model == file { "the file".to_string() } else { format!("{}", file.display()) }
    };
    budget.take(model, what, u128::from(len))?;
    let mut buf = Vec::with_capacity(len as usize);
    f.take(len).read_to_end(&mut buf).map_err(|e| IoError::os(file, "read", e))?;
    Ok(buf)
}

/// Resolves `name`, a file that `model` refers to (a glTF buffer or image
/// URI, an MTL library, a texture), to a path inside the model's folder.
/// Absolute paths, `..` components, URL schemes and symbolic links that
/// lead outside the folder are refused. `uri`: `name` is a URI
/// (percent-escapes decoded).
pub(crate) fn resolve_beside(model: &Path, name: &str, uri: bool) -> Result<PathBuf, IoError> {
    let decoded = if uri {
        percent_decode(name).ok_or_else(|| bad_name(model, name, "is not valid UTF-8"))?
    } else {
        name.to_string()
    };
    let name_q = quote(name);
    if decoded.trim().is_empty() {
        return Err(IoError::malformed(model, "empty file name"));
    }
    let scheme = decoded
        .split_once(':')
        .is_some_and(|(s, _)| s.len() > 1 && s.chars().all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c)));
    if scheme {
        return Err(IoError::unsupported(model, format!("{name_q}: only relative file paths and data: URIs are read")));
    }
    let p = Path::new(&decoded);
    let drive = decoded.as_bytes().get(1) == Some(&b':');
    if p.is_absolute() || decoded.starts_with('/') || decoded.starts_with('\\') || drive {
        return Err(bad_name(
            model,
            name,
            "is an absolute path; referenced files must be relative paths inside the model's folder",
        ));
    }
    let parts = decoded.split(['/', '\\']);
    if parts.clone().any(|c| c == "..") || p.components().any(|c| matches!(c, Component::ParentDir)) {
        return Err(bad_name(model, name, "leaves the model's folder ('..'); referenced files must stay inside it"));
    }
    let dir = model.parent().unwrap_or(Path::new(""));
    let mut out = dir.to_path_buf();
    for c in parts.filter(|c| !c.is_empty() && *c != ".") {
        out.push(c);
    }
    if let (Ok(real_dir), Ok(real)) = (
        std::fs::canonicalize(if dir.as_os_str().is_empty() { Path::new(".") } else { dir }),
        std::fs::canonicalize(&out),
    ) && !real.starts_with(&real_dir)
    {
        return Err(bad_name(model, name, "leads outside the model's folder (through a link)"));
    }
    Ok(out)
}

fn bad_name(model: &Path, name: &str, why: &str) -> IoError {
    IoError::malformed(model, format!("file name {} {why}", quote(name)))
}

/// Decodes `%XX` escapes; `None` when the result is not UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%'
            && let (Some(h), Some(l)) = (b.get(i + 1).copied().and_then(hex), b.get(i + 2).copied().and_then(hex))
        {
            out.push((h * 16 + l) as u8);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8(out).ok()
}

/// Normals, tangents, empty meshes, validation: the last step of every reader.
pub(crate) fn finish(path: &Path, mut scene: Scene, report: &mut MeshReport) -> Result<Scene, IoError> {
    let before = scene.meshes.len();
    scene.meshes.retain(|m| m.triangle_count() > 0);
    if scene.meshes.len() < before {
        report.warn(format!("{} meshes without triangles dropped", before - scene.meshes.len()));
    }
    if scene.meshes.is_empty() {
        let why = if report.skipped_primitives > 0 {
            format!(
                " ({} point / line primitives or degenerate faces skipped)",
                group(report.skipped_primitives as u128)
            )
        } else {
            String::new()
        };
        return Err(IoError::malformed(path, format!("no triangles{why}")));
    }
    for m in &mut scene.meshes {
        if m.normals.len() != m.positions.len() {
            if !m.normals.is_empty() {
                report.warn(format!(
                    "mesh '{}': {} normals for {} vertices, regenerated",
                    m.name,
                    m.normals.len(),
                    m.positions.len()
                ));
            }
            m.generate_normals();
            report.generated_normals += 1;
        } else {
            let bad = |n: &mut mobivis_data::Mesh| n.normals.iter().any(|v| v.try_normalize().is_none());
            if bad(m) {
                let g = generate_normals(&m.positions, &m.indices);
                for (n, g) in m.normals.iter_mut().zip(g) {
                    *n = match n.try_normalize() {
                        Some(v) => v,
                        None => {
                            report.repaired_normals += 1;
                            g
                        }
                    };
                }
            } else {
                for n in &mut m.normals {
                    *n = n.normalize();
                }
            }
        }
        let normal_map = m.material.and_then(|i| scene.materials.get(i)).and_then(|mat| mat.normal_texture);
        if let Some(t) = normal_map
            && m.tangents.is_none()
        {
            if m.uv(t.uv_set).is_some_and(|uv| uv.len() == m.positions.len()) {
                m.generate_tangents(t.uv_set).map_err(|e| IoError::malformed(path, e.to_string()))?;
                report.generated_tangents += 1;
            } else {
                report.warn(format!(
                    "mesh '{}': normal map on UV set {} which the mesh lacks; no tangents",
                    m.name, t.uv_set
                ));
            }
        }
    }
    scene.validate().map_err(|e| IoError::malformed(path, e.to_string()))?;
    report.bounds = scene.bounds();
    if report.source_meshes == 0 {
        report.source_meshes = scene.meshes.len();
        report.source_triangles = scene.triangle_count();
    }
    Ok(scene)
}

/// A quoted file name for messages about files a model names.
pub(crate) fn shown(p: &Path) -> String {
    quote(&p.display().to_string())
}
