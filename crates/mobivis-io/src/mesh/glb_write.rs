//! A `.glb` writer for baked meshes: every mesh of a scene as one node and
//! one triangle primitive with `POSITION`, `NORMAL`, `TEXCOORD_0`,
//! `TEXCOORD_1` (a generated lightmap UV set) and `COLOR_0` where present,
//! 32-bit indices, and each material's factors (textures are not written).
//! Positions are the scene's world space (metres, +Y up), which is glTF's.

use std::path::Path;

use glam::{Vec2, Vec3, Vec4};
use mobivis_data::{AlphaMode, Scene};
use serde_json::{Value, json};

use crate::error::IoError;

/// The binary chunk and the JSON arrays that describe it.
#[derive(Default)]
struct Packer {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Packer {
    /// Appends `bytes` as a buffer view (4-byte aligned) with one accessor;
    /// its index.
    fn push(&mut self, bytes: &[u8], count: usize, kind: &str, component: u32, target: u32, extra: Value) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.views
            .push(json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len(), "target": target}));
        self.bin.extend_from_slice(bytes);
        let mut a =
            json!({"bufferView": self.views.len() - 1, "componentType": component, "count": count, "type": kind});
        if let (Some(a), Value::Object(e)) = (a.as_object_mut(), extra) {
            a.extend(e);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn floats<const N: usize>(&mut self, v: impl Iterator<Item = [f32; N]>, kind: &str, extra: Value) -> usize {
        let mut bytes = Vec::new();
        let mut count = 0;
        for x in v {
            bytes.extend(x.iter().flat_map(|f| f.to_le_bytes()));
            count += 1;
        }
        self.push(&bytes, count, kind, 5126, 34962, extra)
    }
}

/// Writes `scene` as a binary glTF 2.0 file, atomically (a temporary file
/// beside `path`, then renamed).
pub fn write_glb(path: &Path, scene: &Scene) -> Result<(), IoError> {
    let mut p = Packer::default();
    let mut meshes = Vec::new();
    for m in &scene.meshes {
        let (lo, hi) = m
            .positions
            .iter()
            .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), &q| (lo.min(q), hi.max(q)));
        let mut attributes = serde_json::Map::new();
        let bounds =
            if m.positions.is_empty() { json!({}) } else { json!({"min": lo.to_array(), "max": hi.to_array()}) };
        attributes.insert("POSITION".into(), p.floats(m.positions.iter().map(|v| v.to_array()), "VEC3", bounds).into());
        if m.normals.len() == m.positions.len() && !m.normals.is_empty() {
            attributes
                .insert("NORMAL".into(), p.floats(m.normals.iter().map(|v| v.to_array()), "VEC3", json!({})).into());
        }
        let uv = |p: &mut Packer, u: &Vec<Vec2>| p.floats(u.iter().map(|v| v.to_array()), "VEC2", json!({}));
        if let Some(u) = &m.uv0 {
            attributes.insert("TEXCOORD_0".into(), uv(&mut p, u).into());
        }
        if let Some(u) = &m.uv1 {
            attributes.insert("TEXCOORD_1".into(), uv(&mut p, u).into());
        }
        if let Some(c) = &m.colors {
            attributes
                .insert("COLOR_0".into(), p.floats(c.iter().map(|v: &Vec4| v.to_array()), "VEC4", json!({})).into());
        }
        let idx: Vec<u8> = m.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let indices = p.push(&idx, m.indices.len(), "SCALAR", 5125, 34963, json!({}));
        let mut prim = json!({"attributes": attributes, "indices": indices, "mode": 4});
        if let Some(mat) = m.material.filter(|&i| i < scene.materials.len()) {
            prim["material"] = mat.into();
        }
        meshes.push(json!({"name": m.name, "primitives": [prim]}));
    }
    let materials: Vec<Value> = scene
        .materials
        .iter()
        .map(|m| {
            let mut v = json!({
                "name": m.name,
                "pbrMetallicRoughness": {"baseColorFactor": m.base_color.to_array(), "metallicFactor": m.metallic,
                                         "roughnessFactor": m.roughness},
                "emissiveFactor": m.emissive.to_array(),
                "doubleSided": m.double_sided,
            });
            match m.alpha_mode {
                AlphaMode::Opaque => {}
                AlphaMode::Mask => {
                    v["alphaMode"] = "MASK".into();
                    v["alphaCutoff"] = m.alpha_cutoff.into();
                }
                AlphaMode::Blend => v["alphaMode"] = "BLEND".into(),
            }
            v
        })
        .collect();
    let nodes: Vec<Value> = (0..meshes.len()).map(|i| json!({"mesh": i})).collect();
    while !p.bin.len().is_multiple_of(4) {
        p.bin.push(0);
    }
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": "mobivis"},
        "scene": 0,
        "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "accessors": p.accessors,
        "bufferViews": p.views,
        "buffers": [{"byteLength": p.bin.len()}],
    });
    if !materials.is_empty() {
        doc["materials"] = materials.into();
    }
    let mut text = serde_json::to_vec(&doc).map_err(|e| IoError::Malformed {
        path: path.to_path_buf(),
        detail: format!("cannot encode the glTF JSON: {e}"),
    })?;
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let total = 12 + 8 + text.len() + 8 + p.bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    out.extend_from_slice(&(p.bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&p.bin);
    crate::atomic_write(path, &out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mobivis_data::{Material, Mesh};

    /// What is written reads back through the glTF reader: positions,
    /// normals, both UV sets, indices and the material's factors.
    #[test]
    fn a_written_glb_reads_back() {
        let mut m = Mesh::new(
            "tri",
            vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 2.0, 0.5)],
            vec![0, 1, 2],
        );
        m.normals = vec![Vec3::Z; 3];
        m.uv0 = Some(vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(0.0, 1.0)]);
        m.uv1 = Some(vec![Vec2::new(0.25, 0.5), Vec2::new(0.75, 0.5), Vec2::new(0.25, 0.125)]);
        m.material = Some(0);
        let mat = Material { base_color: Vec4::new(0.8, 0.2, 0.1, 1.0), roughness: 0.3, ..Material::default() };
        let scene = Scene { meshes: vec![m.clone()], materials: vec![mat], textures: Vec::new() };
        let dir = std::env::temp_dir().join(format!("mobivis-glb-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.glb");
        write_glb(&path, &scene).unwrap();
        let back = crate::read_mesh(&path, &crate::MeshOptions::default()).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        let b = &back.meshes[0];
        assert_eq!(b.positions, m.positions);
        assert_eq!(b.indices, m.indices);
        assert_eq!(b.uv1, m.uv1);
        assert_eq!(b.uv0, m.uv0);
        assert!(b.normals.iter().all(|n| (*n - Vec3::Z).length() < 1e-6));
        let bm = &back.materials[b.material.unwrap()];
        assert!((bm.base_color - Vec4::new(0.8, 0.2, 0.1, 1.0)).length() < 1e-6 && (bm.roughness - 0.3).abs() < 1e-6);
    }
}
