//! Stanford PLY: ASCII, binary little- and big-endian (gzip is inflated
//! before). Reads the `vertex` element (`x y z`, optional `nx ny nz`,
//! texture coordinates `u v` / `s t` / `texture_u texture_v`, colours
//! `red green blue [alpha]`) and the `face` element's `vertex_indices` (or
//! `vertex_index`) list, polygons triangulated as fans; every other element
//! and property is read past. Counts in the header are checked against the
//! bytes that follow it before anything is allocated.

use std::path::Path;

use glam::{Vec2, Vec3, Vec4};
use mobivis_data::{Mesh, Scene};

use super::{Budget, MeshReport};
use crate::error::{IoError, group, quote};

/// Headers longer than this are refused.
const MAX_HEADER: usize = 1 << 16;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Le,
    Be,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Debug, Clone)]
enum Property {
    Scalar(Scalar, String),
    /// Count type, item type, name.
    List(Scalar, Scalar, String),
}

impl Property {
    fn name(&self) -> &str {
        match self {
            Property::Scalar(_, n) | Property::List(_, _, n) => n,
        }
    }

    /// Fewest bytes a row spends on this property (binary).
    fn min_bytes(&self) -> u128 {
        match self {
            Property::Scalar(t, _) => t.size() as u128,
            Property::List(c, _, _) => c.size() as u128,
        }
    }
}

#[derive(Debug)]
struct Element {
    name: String,
    count: u64,
    props: Vec<Property>,
}

/// Values of a row come from here, text or binary.
struct Cursor<'a> {
    data: &'a [u8],
    at: usize,
    enc: Encoding,
}

impl Cursor<'_> {
    /// The next value as `f64`, `None` at the end of the data (or on a bad
    /// ASCII token, reported as `Err`).
    fn next(&mut self, t: Scalar) -> Result<Option<f64>, String> {
        if self.enc == Encoding::Ascii {
            let d = self.data;
            while self.at < d.len() && d[self.at].is_ascii_whitespace() {
                self.at += 1;
            }
            let start = self.at;
            while self.at < d.len() && !d[self.at].is_ascii_whitespace() {
                self.at += 1;
            }
            if start == self.at {
                return Ok(None);
            }
            let tok = std::str::from_utf8(&d[start..self.at]).unwrap_or("?");
            return tok.parse::<f64>().map(Some).map_err(|_| format!("bad number {}", quote(tok)));
        }
        let n = t.size();
        let Some(b) = self.data.get(self.at..self.at + n) else { return Ok(None) };
        self.at += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if self.enc == Encoding::Be {
            a[..n].reverse();
        }
        Ok(Some(match t {
            Scalar::I8 => f64::from(a[0] as i8),
            Scalar::U8 => f64::from(a[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([a[0], a[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([a[0], a[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::U32 => f64::from(u32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::F32 => f64::from(f32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::F64 => f64::from_le_bytes(a),
        }))
    }

    fn left(&self) -> usize {
        self.data.len().saturating_sub(self.at)
    }
}

/// Parses the header; returns the encoding, the elements and where the body starts.
fn header(path: &Path, b: &[u8]) -> Result<(Encoding, Vec<Element>, usize), IoError> {
    let limit = b.len().min(MAX_HEADER);
    let end =
        (0..limit).find(|&i| b[i..].starts_with(b"end_header") && (i == 0 || b[i - 1] == b'\n')).ok_or_else(|| {
            if b.len() > MAX_HEADER {
                IoError::malformed(path, "PLY header longer than 64 KiB (no end_header)")
            } else {
                IoError::truncated(path, "PLY header has no end_header line")
            }
        })?;
    let mut body = end + "end_header".len();
    while body < b.len() && (b[body] == b' ' || b[body] == b'\t' || b[body] == b'\r') {
        body += 1;
    }
    if body < b.len() && b[body] == b'\n' {
        body += 1;
    }
    let text = String::from_utf8_lossy(&b[..end]);
    let mut lines = text.lines().map(str::trim);
    if lines.next() != Some("ply") {
        return Err(IoError::malformed(path, "not a PLY file (first line is not 'ply')"));
    }
    let mut enc = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let w: Vec<&str> = line.split_whitespace().collect();
        let bad = || IoError::malformed(path, format!("bad PLY header line {}", quote(line)));
        match w.first().copied() {
            None | Some("comment" | "obj_info") => {}
            Some("format") => {
                enc = Some(match w.get(1).copied() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::Le,
                    Some("binary_big_endian") => Encoding::Be,
                    _ => return Err(IoError::unsupported(path, format!("PLY format {}", quote(line)))),
                });
            }
            Some("element") => {
                let (Some(name), Some(count)) = (w.get(1), w.get(2).and_then(|c| c.parse::<u64>().ok())) else {
                    return Err(bad());
                };
                elements.push(Element { name: name.to_string(), count, props: Vec::new() });
            }
            Some("property") => {
                let el = elements.last_mut().ok_or_else(bad)?;
                let p = if w.get(1) == Some(&"list") {
                    match (w.get(2).and_then(|t| Scalar::parse(t)), w.get(3).and_then(|t| Scalar::parse(t)), w.get(4)) {
                        (Some(c), Some(t), Some(n)) if !matches!(c, Scalar::F32 | Scalar::F64) => {
                            Property::List(c, t, n.to_string())
                        }
                        _ => return Err(bad()),
                    }
                } else {
                    match (w.get(1).and_then(|t| Scalar::parse(t)), w.get(2)) {
                        (Some(t), Some(n)) => Property::Scalar(t, n.to_string()),
                        _ => return Err(bad()),
                    }
                };
                el.props.push(p);
            }
            Some(_) => return Err(bad()),
        }
    }
    let enc = enc.ok_or_else(|| IoError::malformed(path, "PLY header has no format line"))?;
    Ok((enc, elements, body))
}

/// Where the vertex attributes are among the vertex properties.
#[derive(Default)]
struct VertexSlots {
    xyz: [Option<usize>; 3],
    normal: [Option<usize>; 3],
    uv: [Option<usize>; 2],
    color: [Option<usize>; 4],
    /// Colours stored as integers (÷ 255).
    color_u8: bool,
}

fn slots(props: &[Property]) -> VertexSlots {
    let find =
        |names: &[&str]| props.iter().position(|p| matches!(p, Property::Scalar(..)) && names.contains(&p.name()));
    let mut s = VertexSlots {
        xyz: [find(&["x"]), find(&["y"]), find(&["z"])],
        normal: [find(&["nx"]), find(&["ny"]), find(&["nz"])],
        uv: [find(&["u", "s", "texture_u", "texture_s"]), find(&["v", "t", "texture_v", "texture_t"])],
        color: [
            find(&["red", "r", "diffuse_red"]),
            find(&["green", "g", "diffuse_green"]),
            find(&["blue", "b", "diffuse_blue"]),
            find(&["alpha", "a"]),
        ],
        color_u8: false,
    };
    if let Some(Property::Scalar(t, _)) = s.color[0].map(|i| &props[i]) {
        s.color_u8 = !matches!(t, Scalar::F32 | Scalar::F64);
    }
    s
}

/// Reads a PLY file held in `bytes`.
pub(super) fn read(path: &Path, bytes: &[u8], budget: &mut Budget, report: &mut MeshReport) -> Result<Scene, IoError> {
    let (enc, elements, body) = header(path, bytes)?;
    let data = &bytes[body..];
    // Every row of every element must fit in the bytes present.
    let mut need: u128 = 0;
    for e in &elements {
        let per_row = match enc {
            Encoding::Ascii => 2 * e.props.len() as u128,
            _ => e.props.iter().map(Property::min_bytes).sum(),
        };
        need = need.saturating_add(u128::from(e.count) * per_row);
    }
    if need > data.len() as u128 + 1 {
        let what =
            elements.iter().map(|e| format!("{} {}", group(e.count.into()), e.name)).collect::<Vec<_>>().join(", ");
        return Err(IoError::truncated(
            path,
            format!(
                "the PLY header declares {what}, which need at least {} bytes, but {} follow the header",
                group(need),
                group(data.len() as u128)
            ),
        ));
    }
    let Some(vi) = elements.iter().position(|e| e.name == "vertex") else {
        return Err(IoError::malformed(path, "PLY file has no vertex element"));
    };
    let s = slots(&elements[vi].props);
    if s.xyz.iter().any(Option::is_none) {
        return Err(IoError::malformed(path, "PLY vertex element lacks x, y or z"));
    }
    let nv = elements[vi].count as usize;
    let has_n = s.normal.iter().all(Option::is_some);
    let has_uv = s.uv.iter().all(Option::is_some);
    let has_c = s.color[..3].iter().all(Option::is_some);
    let nf: u128 = elements.iter().filter(|e| e.name == "face").map(|e| u128::from(e.count)).sum();
    let vbytes = 24 + if has_uv { 8 } else { 0 } + if has_c { 16 } else { 0 };
    budget.take(
        path,
        || format!("{} vertices and {} faces", group(nv as u128), group(nf)),
        nv as u128 * vbytes + nf * 12,
    )?;
    if nv as u64 > u64::from(u32::MAX) {
        return Err(IoError::unsupported(path, format!("{} vertices exceed 32-bit indices", group(nv as u128))));
    }
    let mut cur = Cursor { data, at: 0, enc };
    let mut mesh = Mesh::new(
        path.file_stem().map(|s| s.to_string_lossy().trim_end_matches(".ply").to_string()).unwrap_or_default(),
        Vec::with_capacity(nv),
        Vec::with_capacity(nf as usize * 3),
    );
    let mut normals = Vec::with_capacity(if has_n { nv } else { 0 });
    let mut uvs = Vec::with_capacity(if has_uv { nv } else { 0 });
    let mut colors = Vec::with_capacity(if has_c { nv } else { 0 });
    // Triangles beyond one per declared face (polygons) are paid as they come.
    let mut row = Vec::new();
    let mut list = Vec::new();
    for (ei, e) in elements.iter().enumerate() {
        if e.props.is_empty() {
            continue;
        }
        let is_face = e.name == "face";
        let face_list = is_face
            .then(|| {
                e.props.iter().position(|p| {
                    matches!(p, Property::List(..)) && matches!(p.name(), "vertex_indices" | "vertex_index")
                })
            })
            .flatten();
        if is_face && face_list.is_none() {
            return Err(IoError::malformed(path, "PLY face element has no vertex_indices list"));
        }
        if !is_face && ei != vi && e.name != "vertex" {
            report.warn(format!("PLY element {} ({} rows) read past", quote(&e.name), group(e.count.into())));
        }
        for r in 0..e.count {
            let at = |what: &str| format!("{} {r}: {what}", e.name);
            row.clear();
            for (pi, p) in e.props.iter().enumerate() {
                match p {
                    Property::Scalar(t, _) => {
                        let v = cur
                            .next(*t)
                            .map_err(|m| IoError::malformed(path, at(&m)))?
                            .ok_or_else(|| ended(path, &e.name, r, e.count))?;
                        row.push(v);
                    }
                    Property::List(ct, it, _) => {
                        let k = cur
                            .next(*ct)
                            .map_err(|m| IoError::malformed(path, at(&m)))?
                            .ok_or_else(|| ended(path, &e.name, r, e.count))?;
                        if !(k >= 0.0 && k.fract() == 0.0) {
                            return Err(IoError::malformed(path, at(&format!("bad list length {k}"))));
                        }
                        let per = if enc == Encoding::Ascii { 2 } else { it.size() } as f64;
                        if k * per > cur.left() as f64 + 1.0 {
                            return Err(IoError::truncated(
                                path,
                                at(&format!("a list of {k} items runs past the end of the file")),
                            ));
                        }
                        // A list has no value of its own: a placeholder keeps
                        // `row` indexed by property (a vertex element with a
                        // list before its coordinates, found by the fuzzer).
                        row.push(f64::NAN);
                        let keep = Some(pi) == face_list;
                        if keep {
                            list.clear();
                        }
                        for _ in 0..k as usize {
                            let v = cur
                                .next(*it)
                                .map_err(|m| IoError::malformed(path, at(&m)))?
                                .ok_or_else(|| ended(path, &e.name, r, e.count))?;
                            if keep {
                                list.push(v);
                            }
                        }
                    }
                }
            }
            if ei == vi {
                let g = |i: Option<usize>| i.map_or(0.0, |i| row[i]);
                mesh.positions.push(Vec3::new(g(s.xyz[0]) as f32, g(s.xyz[1]) as f32, g(s.xyz[2]) as f32));
                if has_n {
                    normals.push(Vec3::new(g(s.normal[0]) as f32, g(s.normal[1]) as f32, g(s.normal[2]) as f32));
                }
                if has_uv {
                    uvs.push(Vec2::new(g(s.uv[0]) as f32, 1.0 - g(s.uv[1]) as f32));
                }
                if has_c {
                    let sc = if s.color_u8 { 1.0 / 255.0 } else { 1.0 };
                    let a = s.color[3].map_or(1.0, |i| row[i] * sc);
                    colors.push(Vec4::new(
                        (g(s.color[0]) * sc) as f32,
                        (g(s.color[1]) * sc) as f32,
                        (g(s.color[2]) * sc) as f32,
                        a as f32,
                    ));
                }
            } else if is_face {
                if list.len() < 3 {
                    report.skipped_primitives += 1;
                    continue;
                }
                let mut idx = Vec::with_capacity(list.len());
                for &v in &list {
                    if !(v >= 0.0 && v.fract() == 0.0 && v < nv as f64) {
                        return Err(IoError::malformed(
                            path,
                            format!("face {r}: vertex index {v} is out of range ({} vertices)", group(nv as u128)),
                        ));
                    }
                    idx.push(v as u32);
                }
                let tris = idx.len() as u128 - 2;
                if tris > 1 {
                    budget.take(path, || format!("face {r} ({} vertices)", idx.len()), (tris - 1) * 12)?;
                }
                for k in 1..idx.len() - 1 {
                    mesh.indices.extend([idx[0], idx[k], idx[k + 1]]);
                }
            }
        }
    }
    if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(IoError::malformed(path, format!("vertex {v}: coordinates are not finite")));
    }
    if has_n {
        mesh.normals = normals;
    }
    if has_uv {
        mesh.uv0 = Some(uvs);
    }
    if has_c {
        mesh.colors = Some(colors);
    }
    Ok(Scene { meshes: vec![mesh], ..Scene::default() })
}

fn ended(path: &Path, element: &str, row: u64, count: u64) -> IoError {
    IoError::truncated(
        path,
        format!("data ends in {element} {} of the {} the header declares", group(row.into()), group(count.into())),
    )
}
