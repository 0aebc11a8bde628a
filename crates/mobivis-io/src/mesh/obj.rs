//! Wavefront OBJ with MTL material libraries, parsed by `tobj`
//! (triangulated, one index per vertex). MTL libraries and textures are
//! read from the model's folder only; a missing one is a warning, not an
//! error. Materials map to metallic-roughness: `Kd` → base colour,
//! `map_Kd` → base-colour texture, `d` → alpha (blended below 1), `Ke` →
//! emissive, `Pr` / `Pm` when present, else roughness `√(2 / (Ns + 2))`
//! (the Blinn-Phong ↔ Beckmann correspondence) and metallic 0;
//! `map_Bump` / `bump` / `norm` → normal map. OBJ's `vt` origin is the
//! bottom-left: v is flipped to glTF's top-left origin.

use std::cell::RefCell;
use std::collections::HashMap;
use std::io::Cursor;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use glam::{Vec2, Vec3, Vec4};
use mobivis_data::{AlphaMode, Material, Mesh, Scene, Texture, TextureRef};

use super::{Budget, MeshReport, read_file, resolve_beside, shown, texture};
use crate::error::{IoError, group, quote};

/// Reads an OBJ file held in `bytes`.
pub(super) fn read(path: &Path, bytes: &[u8], budget: &mut Budget, report: &mut MeshReport) -> Result<Scene, IoError> {
    // tobj keeps about 3 floats per number read plus index maps: bound its
    // working memory by the text size before parsing.
    budget.take(path, || "parsing the OBJ text".into(), bytes.len() as u128 * 4)?;
    check_face_indices(path, bytes)?;
    let opts = tobj::LoadOptions { single_index: true, triangulate: true, ignore_points: true, ignore_lines: true };
    // The MTL loader records what went wrong, for a better message than tobj's.
    let mtl_notes: RefCell<Vec<String>> = RefCell::new(Vec::new());
    let mtl_budget = RefCell::new(budget.left());
    let loader = |name: &Path| -> tobj::MTLLoadResult {
        let shown_name = name.display().to_string();
        let file = match resolve_beside(path, &shown_name, false) {
            Ok(f) => f,
            Err(e) => {
                mtl_notes.borrow_mut().push(e.to_string());
                return Err(tobj::LoadError::OpenFileFailed);
            }
        };
        let mut local = Budget::new(*mtl_budget.borrow());
        let text = match read_file(path, &file, &mut local) {
            Ok(t) => t,
            Err(e) => {
                mtl_notes.borrow_mut().push(e.to_string());
                return Err(tobj::LoadError::OpenFileFailed);
            }
        };
        *mtl_budget.borrow_mut() = local.left();
        if let Err(why) = check_mtl(&text) {
            mtl_notes.borrow_mut().push(format!("material library {}: {why}", shown(&file)));
            return Err(tobj::LoadError::MaterialParseError);
        }
        let r = catch_unwind(AssertUnwindSafe(|| tobj::load_mtl_buf(&mut Cursor::new(&text[..]))));
        match r {
            Ok(Ok(m)) => Ok(m),
            Ok(Err(e)) => {
                mtl_notes.borrow_mut().push(format!("material library {}: {e}", shown(&file)));
                Err(e)
            }
            Err(_) => {
                mtl_notes.borrow_mut().push(format!("material library {}: the MTL parser failed on it", shown(&file)));
                Err(tobj::LoadError::MaterialParseError)
            }
        }
    };
    let result = catch_unwind(AssertUnwindSafe(|| tobj::load_obj_buf(&mut Cursor::new(bytes), &opts, loader)));
    let (models, materials) = match result {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => return Err(IoError::malformed(path, format!("invalid OBJ: {e}"))),
        Err(_) => return Err(IoError::malformed(path, "invalid OBJ (the OBJ parser failed on it)")),
    };
    let used = budget.left().saturating_sub(*mtl_budget.borrow());
    budget.take(path, || "material libraries".into(), u128::from(used))?;
    for n in mtl_notes.into_inner() {
        report.warn(n);
    }
    let materials = match materials {
        Ok(m) => m,
        Err(e) => {
            report.warn(format!("materials not loaded ({e}); default material used"));
            Vec::new()
        }
    };
    let mut textures = Textures::default();
    let mut scene = Scene::default();
    for m in &materials {
        scene.materials.push(material(path, m, &mut textures, budget, report));
    }
    scene.textures = textures.list;
    for model in models {
        let mesh = model.mesh;
        let n = mesh.positions.len() / 3;
        budget.take(
            path,
            || format!("object {}", quote(&model.name)),
            n as u128 * 48 + mesh.indices.len() as u128 * 4,
        )?;
        let mut m = Mesh::new(
            model.name.clone(),
            mesh.positions.chunks_exact(3).map(|p| Vec3::new(p[0], p[1], p[2])).collect(),
            mesh.indices,
        );
        if mesh.normals.len() == mesh.positions.len() {
            m.normals = mesh.normals.chunks_exact(3).map(|p| Vec3::new(p[0], p[1], p[2])).collect();
        }
        if mesh.texcoords.len() == 2 * n && n > 0 {
            m.uv0 = Some(mesh.texcoords.chunks_exact(2).map(|t| Vec2::new(t[0], 1.0 - t[1])).collect());
        }
        if mesh.vertex_color.len() == mesh.positions.len() && n > 0 {
            m.colors = Some(mesh.vertex_color.chunks_exact(3).map(|c| Vec4::new(c[0], c[1], c[2], 1.0)).collect());
        }
        m.material = mesh.material_id.filter(|&i| i < scene.materials.len());
        if let Some(k) = m.indices.iter().position(|&i| i as usize >= n) {
            return Err(IoError::malformed(
                path,
                format!(
                    "object {}: index {} is out of range ({} vertices)",
                    quote(&m.name),
                    m.indices[k],
                    group(n as u128)
                ),
            ));
        }
        scene.meshes.push(m);
    }
    Ok(scene)
}

/// Refuses what `tobj`'s MTL parser would panic on (natively the panic is
/// caught, but in a page a panic aborts the whole module): a colour
/// (`Ka`, `Kd`, `Ks`, `Ke`) with fewer than three numbers.
fn check_mtl(text: &[u8]) -> Result<(), String> {
    for (no, line) in text.split(|&b| b == b'\n').enumerate() {
        let Ok(line) = std::str::from_utf8(line) else { continue };
        let mut words = line.split_whitespace();
        if let Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) = words.next()
            && words.count() < 3
        {
            return Err(format!("line {}: {key} needs three numbers (r g b)", no + 1));
        }
    }
    Ok(())
}

/// Checks every index of the `f` / `l` / `p` statements against the
/// positions, texture coordinates and normals defined before it (OBJ
/// indices are 1-based, negative ones count back), for a message with the
/// line number and so that no absurd index reaches `tobj`'s arithmetic.
fn check_face_indices(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    let mut defined = [0i64; 3];
    let names = ["position", "texture coordinate", "normal"];
    for (no, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = String::from_utf8_lossy(line);
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => defined[0] += 1,
            Some("vt") => defined[1] += 1,
            Some("vn") => defined[2] += 1,
            Some("f" | "l" | "p") => {
                for w in words {
                    for (k, part) in w.split('/').take(3).enumerate() {
                        let Ok(i) = part.parse::<i64>() else { continue };
                        if i == 0 || i.unsigned_abs() > defined[k] as u64 {
                            return Err(IoError::malformed(
                                path,
                                format!(
                                    "line {}: {} index {i} is out of range ({} defined before it)",
                                    no + 1,
                                    names[k],
                                    group(defined[k] as u128)
                                ),
                            ));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// Textures loaded so far, by file name and colour space.
#[derive(Default)]
struct Textures {
    list: Vec<Texture>,
    index: HashMap<(String, bool), usize>,
}

/// The file name of an MTL texture statement: the last word after any
/// `-option value` pairs.
fn texture_name(stmt: &str) -> &str {
    let stmt = stmt.trim();
    if stmt.starts_with('-') { stmt.split_whitespace().last().unwrap_or(stmt) } else { stmt }
}

/// Loads a texture an MTL names; a missing or unreadable one is a warning.
fn load_texture(
    path: &Path,
    stmt: &str,
    srgb: bool,
    textures: &mut Textures,
    budget: &mut Budget,
    report: &mut MeshReport,
) -> Option<TextureRef> {
    let name = texture_name(stmt).to_string();
    if let Some(&i) = textures.index.get(&(name.clone(), srgb)) {
        return Some(TextureRef::new(i));
    }
    let loaded = resolve_beside(path, &name, false).and_then(|file| {
        if !crate::source::is_file(&file) {
            return Err(IoError::not_found(path, format!("texture {} not found", shown(&file))));
        }
        let bytes = read_file(path, &file, budget)?;
        texture::decode(path, &quote(&name), &bytes, srgb, budget)
    });
    match loaded {
        Ok(t) => {
            textures.list.push(t);
            textures.index.insert((name, srgb), textures.list.len() - 1);
            Some(TextureRef::new(textures.list.len() - 1))
        }
        Err(e) => {
            report.warn(format!("{e}; texture ignored"));
            None
        }
    }
}

/// An MTL material as metallic-roughness.
fn material(
    path: &Path,
    m: &tobj::Material,
    textures: &mut Textures,
    budget: &mut Budget,
    report: &mut MeshReport,
) -> Material {
    let param = |k: &str| m.unknown_param.get(k).and_then(|v| v.trim().parse::<f32>().ok()).filter(|v| v.is_finite());
    let kd = m.diffuse.unwrap_or([0.8, 0.8, 0.8]);
    let alpha = m.dissolve.filter(|d| d.is_finite()).unwrap_or(1.0).clamp(0.0, 1.0);
    let roughness = param("Pr").unwrap_or_else(|| match m.shininess.filter(|s| s.is_finite()) {
        Some(ns) => (2.0 / (ns.max(0.0) + 2.0)).sqrt(),
        None => 1.0,
    });
    let mut tex =
        |stmt: Option<&String>, srgb: bool| stmt.and_then(|s| load_texture(path, s, srgb, textures, budget, report));
    let base_color_texture = tex(m.diffuse_texture.as_ref(), true);
    let normal_texture = tex(m.normal_texture.as_ref().or(m.unknown_param.get("norm")), false);
    let emissive_texture = tex(m.unknown_param.get("map_Ke"), true);
    Material {
        name: m.name.clone(),
        base_color: Vec4::new(kd[0], kd[1], kd[2], alpha),
        base_color_texture,
        metallic: param("Pm").unwrap_or(0.0).clamp(0.0, 1.0),
        roughness: roughness.clamp(0.0, 1.0),
        normal_texture,
        emissive: m.emissive.map_or(Vec3::ZERO, Vec3::from_array),
        emissive_texture,
        alpha_mode: if alpha < 1.0 { AlphaMode::Blend } else { AlphaMode::Opaque },
        ..Material::default()
    }
}
