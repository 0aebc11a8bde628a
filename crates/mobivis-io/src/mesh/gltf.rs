//! glTF 2.0: `.gltf` JSON with external or `data:` buffers and images, and
//! `.glb` containers. The `gltf` crate parses and validates the JSON; the
//! GLB container, buffers, accessors and images are read here, bounded.
//!
//! The default scene (else the first, else every root node) is walked
//! with an explicit stack; each instance of a mesh primitive becomes one
//! world-space [`Mesh`]. Triangle lists, strips and fans are read; points
//! and lines are skipped and counted.

use std::collections::hash_map::Entry;
use std::collections::{HashMap, HashSet};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use base64::Engine as _;
use glam::{Mat4, Quat, Vec2, Vec3, Vec4};
use gltf::accessor::Dimensions;
use gltf::mesh::{Mode, Semantic};
use mobivis_data::{AlphaMode, Material, Mesh, Scene, Texture, TextureRef, Wrap};

use super::accessor::{read_f32, read_indices, view_bytes};
use super::{Budget, MeshReport, read_file, resolve_beside, shown, texture};
use crate::error::{IoError, group, quote};

/// Required extensions this reader handles (quantized attributes are read
/// by the accessor code).
const HANDLED_REQUIRED: &[&str] = &["KHR_mesh_quantization"];

/// Reads a `.gltf` (`glb == false`) or `.glb` file held in `bytes`.
pub(super) fn read(
    path: &Path,
    bytes: &[u8],
    glb: bool,
    budget: &mut Budget,
    report: &mut MeshReport,
) -> Result<Scene, IoError> {
    let (json, bin) = if glb { split_glb(path, bytes)? } else { (bytes, None) };
    let doc = parse(path, json)?;
    let owned = load_buffers(path, &doc, bin, budget)?;
    let buffers: Vec<&[u8]> = owned.iter().map(|b| b.as_slice()).collect();
    let mut textures = TextureCache::default();
    let mut materials = Vec::new();
    for m in doc.materials() {
        materials.push(material(path, &m, &buffers, &mut textures, budget, report)?);
    }
    let mut scene = Scene { materials, textures: Vec::new(), meshes: Vec::new() };
    walk(path, &doc, &buffers, &mut scene, budget, report)?;
    scene.textures = textures.list;
    Ok(scene)
}

/// Splits a GLB container into its JSON chunk and optional BIN chunk.
fn split_glb<'a>(path: &Path, b: &'a [u8]) -> Result<(&'a [u8], Option<&'a [u8]>), IoError> {
    let u32_at = |at: usize| b.get(at..at + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]));
    if b.len() < 20 {
        return Err(IoError::truncated(
            path,
            format!("GLB file is {} bytes, shorter than its 12-byte header and first chunk header", b.len()),
        ));
    }
    if &b[..4] != b"glTF" {
        return Err(IoError::malformed(path, "not a GLB file (no 'glTF' magic)"));
    }
    let version = u32_at(4).unwrap_or(0);
    if version != 2 {
        return Err(IoError::unsupported(path, format!("GLB version {version} (only 2 is read)")));
    }
    let length = u32_at(8).unwrap_or(0) as usize;
    if length > b.len() {
        return Err(IoError::truncated(
            path,
            format!("GLB header says {} bytes but the file has {}", group(length as u128), group(b.len() as u128)),
        ));
    }
    if length < 20 {
        return Err(IoError::malformed(path, format!("GLB header length {length} is too small")));
    }
    let b = &b[..length];
    let mut at = 12;
    let mut json = None;
    let mut bin = None;
    let mut index = 0;
    while at + 8 <= b.len() {
        let len = u32_at(at).unwrap_or(0) as usize;
        let kind = &b[at + 4..at + 8];
        let start = at + 8;
        if len > b.len() - start {
            return Err(IoError::malformed(
                path,
                format!(
                    "GLB chunk {index} ({}) length {} exceeds the {} bytes left in the file",
                    quote(&String::from_utf8_lossy(kind)),
                    group(len as u128),
                    group((b.len() - start) as u128)
                ),
            ));
        }
        let data = &b[start..start + len];
        match (index, kind) {
            (0, b"JSON") => json = Some(data),
            (0, _) => {
                return Err(IoError::malformed(
                    path,
                    format!("the first GLB chunk is {}, not JSON", quote(&String::from_utf8_lossy(kind))),
                ));
            }
            (_, b"BIN\0") if bin.is_none() => bin = Some(data),
            _ => {} // unknown chunks are skipped, as the specification asks
        }
        at = start + len.next_multiple_of(4).min(b.len() - start);
        index += 1;
    }
    let json = json.ok_or_else(|| IoError::truncated(path, "GLB file has no JSON chunk"))?;
    Ok((json, bin))
}

/// Parses and validates the JSON (the library code runs under
/// `catch_unwind`, like the other third-party decoders of this crate).
fn parse(path: &Path, json: &[u8]) -> Result<gltf::Document, IoError> {
    let parsed = catch_unwind(AssertUnwindSafe(|| -> Result<gltf::Document, IoError> {
        let mut root: gltf::json::Root = gltf::json::deserialize::from_slice(json)
            .map_err(|e| IoError::malformed(path, format!("invalid glTF JSON: {e}")))?;
        let unknown: Vec<&String> =
            root.extensions_required.iter().filter(|e| !HANDLED_REQUIRED.contains(&e.as_str())).collect();
        if !unknown.is_empty() {
            let list = unknown.iter().map(|s| quote(s)).collect::<Vec<_>>().join(", ");
            return Err(IoError::unsupported(path, format!("required glTF extensions {list}")));
        }
        root.extensions_required.clear();
        lenient_positions(path, &mut root)?;
        gltf::Document::from_json(root).map_err(|e| IoError::malformed(path, e.to_string()))
    }));
    parsed.unwrap_or_else(|_| Err(IoError::malformed(path, "the glTF parser failed (panicked) on this file")))
}

/// The `gltf` crate's validation indexes the POSITION accessor without a
/// bounds check and insists on its `min` / `max`, which this reader does
/// not use: check the index here, and fill in a missing `min` / `max`.
fn lenient_positions(path: &Path, root: &mut gltf::json::Root) -> Result<(), IoError> {
    use gltf::json::validation::Checked;
    let key = Checked::Valid(gltf::json::mesh::Semantic::Positions);
    let n = root.accessors.len();
    let mut fill = Vec::new();
    for (mi, mesh) in root.meshes.iter().enumerate() {
        for (pi, p) in mesh.primitives.iter().enumerate() {
            if let Some(a) = p.attributes.get(&key) {
                if a.value() >= n {
                    return Err(IoError::malformed(
                        path,
                        format!(
                            "meshes[{mi}].primitives[{pi}]: POSITION accessor {} does not exist ({n} accessors)",
                            a.value()
                        ),
                    ));
                }
                fill.push(a.value());
            }
        }
    }
    for a in fill {
        let acc = &mut root.accessors[a];
        for v in [&mut acc.min, &mut acc.max] {
            if v.is_none() {
                *v = Some(gltf::json::Value::from(vec![0.0f64; 3]));
            }
        }
    }
    Ok(())
}

/// Loads every buffer: the GLB BIN chunk, `data:` URIs and files beside
/// the model, each at least as long as its `byteLength` (then cut to it).
fn load_buffers(
    path: &Path,
    doc: &gltf::Document,
    bin: Option<&[u8]>,
    budget: &mut Budget,
) -> Result<Vec<Vec<u8>>, IoError> {
    let mut out = Vec::new();
    for b in doc.buffers() {
        let want = b.length();
        let what = format!("buffer {}", b.index());
        let mut data = match b.source() {
            gltf::buffer::Source::Bin => {
                let bin = bin.ok_or_else(|| {
                    IoError::malformed(path, format!("{what} has no URI and the file has no GLB BIN chunk"))
                })?;
                if bin.len() < want {
                    return Err(IoError::truncated(
                        path,
                        format!(
                            "{what}: BIN chunk is {} bytes but byteLength is {}",
                            group(bin.len() as u128),
                            group(want as u128)
                        ),
                    ));
                }
                budget.take(path, || what.clone(), want as u128)?;
                bin[..want].to_vec()
            }
            gltf::buffer::Source::Uri(uri) => uri_bytes(path, uri, &what, budget)?,
        };
        if data.len() < want {
            return Err(IoError::truncated(
                path,
                format!("{what} is {} bytes but byteLength is {}", group(data.len() as u128), group(want as u128)),
            ));
        }
        data.truncate(want);
        out.push(data);
    }
    Ok(out)
}

/// The bytes a URI names: a base64 `data:` URI or a file beside the model.
fn uri_bytes(path: &Path, uri: &str, what: &str, budget: &mut Budget) -> Result<Vec<u8>, IoError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let Some((head, payload)) = rest.split_once(',') else {
            return Err(IoError::malformed(path, format!("{what}: data: URI without a comma")));
        };
        if !head.ends_with(";base64") {
            return Err(IoError::unsupported(path, format!("{what}: data: URI that is not base64")));
        }
        budget.take(path, || format!("{what} (data: URI)"), (payload.len() as u128).div_ceil(4) * 3)?;
        let engine = base64::engine::GeneralPurpose::new(
            &base64::alphabet::STANDARD,
            base64::engine::GeneralPurposeConfig::new()
                .with_decode_padding_mode(base64::engine::DecodePaddingMode::Indifferent),
        );
        return engine
            .decode(payload.trim())
            .map_err(|e| IoError::malformed(path, format!("{what}: bad base64 in data: URI ({e})")));
    }
    let file = resolve_beside(path, uri, true)?;
    if !crate::source::is_file(&file) {
        return Err(IoError::not_found(path, format!("{what}: file {} not found", shown(&file))));
    }
    read_file(path, &file, budget)
}

/// Decoded textures, one per (glTF image, colour space).
#[derive(Default)]
struct TextureCache {
    list: Vec<Texture>,
    index: HashMap<(usize, bool), usize>,
}

/// One texture slot of a material.
#[allow(clippy::too_many_arguments)]
fn texture_ref(
    path: &Path,
    tex: gltf::Texture,
    tex_coord: u32,
    srgb: bool,
    buffers: &[&[u8]],
    cache: &mut TextureCache,
    budget: &mut Budget,
    report: &mut MeshReport,
) -> Result<TextureRef, IoError> {
    let image = tex.source();
    let key = (image.index(), srgb);
    let index = match cache.index.get(&key) {
        Some(&i) => i,
        None => {
            let (name, bytes): (String, std::borrow::Cow<[u8]>) = match image.source() {
                gltf::image::Source::View { view, .. } => {
                    let name = image.name().map(str::to_string).unwrap_or_else(|| format!("image {}", image.index()));
                    (name, view_bytes(path, &view, buffers)?.into())
                }
                gltf::image::Source::Uri { uri, .. } => {
                    let name = if uri.starts_with("data:") {
                        image.name().map(str::to_string).unwrap_or_else(|| format!("image {}", image.index()))
                    } else {
                        uri.to_string()
                    };
                    let what = format!("image {}", image.index());
                    (name, uri_bytes(path, uri, &what, budget)?.into())
                }
            };
            let t = texture::decode(path, &quote(&name), &bytes, srgb, budget)?;
            cache.list.push(t);
            cache.index.insert(key, cache.list.len() - 1);
            cache.list.len() - 1
        }
    };
    let uv_set = if tex_coord > 1 {
        report.warn(format!("texture {} uses TEXCOORD_{tex_coord}; read with TEXCOORD_0", tex.index()));
        0
    } else {
        tex_coord
    };
    let wrap = |w: gltf::texture::WrappingMode| match w {
        gltf::texture::WrappingMode::ClampToEdge => Wrap::ClampToEdge,
        gltf::texture::WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
        gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
    };
    let s = tex.sampler();
    Ok(TextureRef { texture: index, uv_set, wrap: [wrap(s.wrap_s()), wrap(s.wrap_t())] })
}

/// The texture and UV set of a texture slot.
fn info<'a>(i: Option<gltf::texture::Info<'a>>) -> Option<(gltf::Texture<'a>, u32)> {
    i.map(|i| (i.texture(), i.tex_coord()))
}

/// A glTF material with its five texture kinds.
fn material(
    path: &Path,
    m: &gltf::Material,
    buffers: &[&[u8]],
    cache: &mut TextureCache,
    budget: &mut Budget,
    report: &mut MeshReport,
) -> Result<Material, IoError> {
    let pbr = m.pbr_metallic_roughness();
    let mut slot = |t: Option<(gltf::Texture, u32)>, srgb: bool| -> Result<Option<TextureRef>, IoError> {
        t.map(|(t, c)| texture_ref(path, t, c, srgb, buffers, cache, budget, report)).transpose()
    };
    let base_color_texture = slot(info(pbr.base_color_texture()), true)?;
    let metallic_roughness_texture = slot(info(pbr.metallic_roughness_texture()), false)?;
    let normal = m.normal_texture();
    let normal_texture = slot(normal.as_ref().map(|n| (n.texture(), n.tex_coord())), false)?;
    let occlusion = m.occlusion_texture();
    let occlusion_texture = slot(occlusion.as_ref().map(|o| (o.texture(), o.tex_coord())), false)?;
    let emissive_texture = slot(info(m.emissive_texture()), true)?;
    let strength = m.emissive_strength().unwrap_or(1.0);
    Ok(Material {
        name: m.name().unwrap_or("").to_string(),
        base_color: Vec4::from_array(pbr.base_color_factor()),
        base_color_texture,
        metallic: pbr.metallic_factor(),
        roughness: pbr.roughness_factor(),
        metallic_roughness_texture,
        normal_texture,
        normal_scale: normal.as_ref().map_or(1.0, |n| n.scale()),
        occlusion_texture,
        occlusion_strength: occlusion.as_ref().map_or(1.0, |o| o.strength()),
        emissive: Vec3::from_array(m.emissive_factor()) * strength,
        emissive_texture,
        alpha_mode: match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
            gltf::material::AlphaMode::Mask => AlphaMode::Mask,
            gltf::material::AlphaMode::Blend => AlphaMode::Blend,
        },
        alpha_cutoff: m.alpha_cutoff().unwrap_or(0.5),
        double_sided: m.double_sided(),
    })
}

/// A node's local transform.
fn local_matrix(node: &gltf::Node) -> Mat4 {
    match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => Mat4::from_cols_array_2d(&matrix),
        gltf::scene::Transform::Decomposed { translation, rotation, scale } => Mat4::from_scale_rotation_translation(
            Vec3::from_array(scale),
            Quat::from_array(rotation).normalize(),
            Vec3::from_array(translation),
        ),
    }
}

/// Walks the scene graph and appends a world-space mesh per primitive instance.
fn walk(
    path: &Path,
    doc: &gltf::Document,
    buffers: &[&[u8]],
    scene: &mut Scene,
    budget: &mut Budget,
    report: &mut MeshReport,
) -> Result<(), IoError> {
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(s) => s.nodes().collect(),
        None => {
            let children: HashSet<usize> = doc.nodes().flat_map(|n| n.children().map(|c| c.index())).collect();
            doc.nodes().filter(|n| !children.contains(&n.index())).collect()
        }
    };
    let mut stack: Vec<(gltf::Node, Mat4)> = roots.into_iter().rev().map(|n| (n, Mat4::IDENTITY)).collect();
    let mut visited = HashSet::new();
    let mut local: HashMap<(usize, usize), Option<Mesh>> = HashMap::new();
    let mut sources = HashSet::new();
    while let Some((node, parent)) = stack.pop() {
        if !visited.insert(node.index()) {
            report.warn(format!("node {} is reached twice (a cycle or a shared child); visited once", node.index()));
            continue;
        }
        let world = parent * local_matrix(&node);
        if let Some(mesh) = node.mesh() {
            for p in mesh.primitives() {
                let key = (mesh.index(), p.index());
                if let Entry::Vacant(slot) = local.entry(key) {
                    let name = match (mesh.name(), mesh.primitives().len()) {
                        (Some(n), 1) => n.to_string(),
                        (Some(n), _) => format!("{n}#{}", p.index()),
                        (None, _) => format!("mesh {}#{}", mesh.index(), p.index()),
                    };
                    if let Some(m) = slot.insert(primitive(path, &p, name, buffers, budget, report)?) {
                        if sources.insert(mesh.index()) {
                            report.source_meshes += 1;
                        }
                        report.source_triangles += m.triangle_count() as u64;
                    }
                }
                // The first instance is paid for with the cached copy it is cloned from.
                if let Some(Some(m)) = local.get(&key) {
                    budget.take(
                        path,
                        || format!("instance of mesh {} (node {})", mesh.index(), node.index()),
                        mesh_bytes(m),
                    )?;
                    scene.meshes.push(place(m.clone(), world, node.index(), report));
                }
            }
        }
        for c in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((c, world));
        }
    }
    scene.meshes.retain(|m| !m.positions.is_empty());
    Ok(())
}

/// Bytes a mesh occupies.
fn mesh_bytes(m: &Mesh) -> u128 {
    let n = m.positions.len() as u128;
    n * 24
        + m.tangents.as_ref().map_or(0, |_| n * 16)
        + m.uv0.as_ref().map_or(0, |_| n * 8)
        + m.uv1.as_ref().map_or(0, |_| n * 8)
        + m.colors.as_ref().map_or(0, |_| n * 16)
        + m.indices.len() as u128 * 4
}

/// Moves a primitive to world space; a singular node transform drops it
/// (returned empty, removed after the walk) with a warning.
fn place(mut m: Mesh, world: Mat4, node: usize, report: &mut MeshReport) -> Mesh {
    if m.transform(world).is_err() {
        report.warn(format!("node {node}: singular or non-finite transform; mesh '{}' skipped", m.name));
        m.positions.clear();
        m.indices.clear();
    }
    m
}

/// One primitive in its mesh's local space; `None` when skipped (not triangles, no positions).
fn primitive(
    path: &Path,
    p: &gltf::Primitive,
    name: String,
    buffers: &[&[u8]],
    budget: &mut Budget,
    report: &mut MeshReport,
) -> Result<Option<Mesh>, IoError> {
    let mode = p.mode();
    if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
        report.skipped_primitives += 1;
        report.warn(format!("mesh '{name}': {mode:?} primitive skipped (triangles only)"));
        return Ok(None);
    }
    let Some(pos) = p.get(&Semantic::Positions) else {
        report.skipped_primitives += 1;
        report.warn(format!("mesh '{name}': primitive without POSITION skipped"));
        return Ok(None);
    };
    let total: u128 = buffers.iter().map(|b| b.len() as u128).sum();
    for (_, acc) in p.attributes() {
        if acc.view().is_none() && acc.count() as u128 > total + 1024 {
            return Err(IoError::malformed(
                path,
                format!(
                    "accessor {} claims {} elements with no buffer view behind them",
                    acc.index(),
                    group(acc.count() as u128)
                ),
            ));
        }
    }
    let positions: Vec<Vec3> = read_f32::<3>(path, &pos, "POSITION", &[Dimensions::Vec3], 0.0, buffers, budget)?
        .into_iter()
        .map(Vec3::from_array)
        .collect();
    let n = positions.len();
    let same = |what: &str, len: usize| -> Result<(), IoError> {
        if len == n {
            Ok(())
        } else {
            Err(IoError::malformed(
                path,
                format!(
                    "mesh '{name}': {what} has {} elements but POSITION has {}",
                    group(len as u128),
                    group(n as u128)
                ),
            ))
        }
    };
    let mut mesh = Mesh::new(name.clone(), positions, Vec::new());
    if let Some(a) = p.get(&Semantic::Normals) {
        let v = read_f32::<3>(path, &a, "NORMAL", &[Dimensions::Vec3], 0.0, buffers, budget)?;
        same("NORMAL", v.len())?;
        mesh.normals = v.into_iter().map(Vec3::from_array).collect();
    }
    if let Some(a) = p.get(&Semantic::Tangents) {
        let v = read_f32::<4>(path, &a, "TANGENT", &[Dimensions::Vec4], 1.0, buffers, budget)?;
        same("TANGENT", v.len())?;
        mesh.tangents = Some(
            v.into_iter()
                .map(|t| Vec3::new(t[0], t[1], t[2]).normalize_or(Vec3::X).extend(if t[3] < 0.0 { -1.0 } else { 1.0 }))
                .collect(),
        );
    }
    for set in 0..2u32 {
        if let Some(a) = p.get(&Semantic::TexCoords(set)) {
            let v = read_f32::<2>(path, &a, "TEXCOORD", &[Dimensions::Vec2], 0.0, buffers, budget)?;
            same("TEXCOORD", v.len())?;
            let uv = Some(v.into_iter().map(Vec2::from_array).collect());
            if set == 0 { mesh.uv0 = uv } else { mesh.uv1 = uv }
        }
    }
    if let Some(a) = p.get(&Semantic::Colors(0)) {
        let v = read_f32::<4>(path, &a, "COLOR_0", &[Dimensions::Vec3, Dimensions::Vec4], 1.0, buffers, budget)?;
        same("COLOR_0", v.len())?;
        mesh.colors = Some(v.into_iter().map(Vec4::from_array).collect());
    }
    let list = match p.indices() {
        Some(a) => read_indices(path, &a, buffers, budget)?,
        None => {
            let n32 = u32::try_from(n).map_err(|_| {
                IoError::malformed(path, format!("mesh '{name}': too many vertices for 32-bit indices"))
            })?;
            budget.take(path, || format!("mesh '{name}' indices"), n as u128 * 4)?;
            (0..n32).collect()
        }
    };
    mesh.indices = match mode {
        Mode::TriangleStrip => {
            budget.take(path, || format!("mesh '{name}' strip triangles"), list.len() as u128 * 12)?;
            (0..list.len().saturating_sub(2))
                .flat_map(|i| {
                    if i % 2 == 0 { [list[i], list[i + 1], list[i + 2]] } else { [list[i], list[i + 2], list[i + 1]] }
                })
                .collect()
        }
        Mode::TriangleFan => {
            budget.take(path, || format!("mesh '{name}' fan triangles"), list.len() as u128 * 12)?;
            (1..list.len().saturating_sub(1)).flat_map(|i| [list[i], list[i + 1], list[0]]).collect()
        }
        _ => {
            if !list.len().is_multiple_of(3) {
                return Err(IoError::malformed(
                    path,
                    format!("mesh '{name}': {} indices is not a whole number of triangles", group(list.len() as u128)),
                ));
            }
            list
        }
    };
    if let Some(k) = mesh.indices.iter().position(|&i| i as usize >= n) {
        return Err(IoError::malformed(
            path,
            format!(
                "mesh '{name}': index {} (triangle {}) is out of range ({} vertices)",
                mesh.indices[k],
                k / 3,
                group(n as u128)
            ),
        ));
    }
    mesh.material = p.material().index();
    Ok(Some(mesh))
}
