//! The mesh readers on the real files of `$MOBIVIS_DATA/meshes` (default
//! `../shared/data` beside the checkout). Expected values were taken from
//! the files independently of this crate: triangle and vertex counts from
//! the data README and the headers, bounds with awk over the ASCII PLY /
//! OFF text, and the glTF instance counts, triangle sums and world bounds
//! with a short Python script over the GLB JSON and BIN chunk.
//!
//! Without the data folder each test prints "skipped: MOBIVIS_DATA not
//! found" and passes, unless `CI=true`, where it fails.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::Vec3;
use mobivis_data::{Scene, Wrap};
use mobivis_io::{MeshFormat, MeshOptions, MeshReport, bezier_subdivisions_for, read_mesh_with_report};

fn data_dir() -> Option<PathBuf> {
    mobivis_io::test_data("meshes").map(|r| r.join("meshes"))
}

fn read(p: &Path) -> (Scene, MeshReport) {
    read_mesh_with_report(p, &MeshOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Every normal has unit length.
fn assert_unit_normals(s: &Scene) {
    for m in &s.meshes {
        assert_eq!(m.normals.len(), m.positions.len(), "{}", m.name);
        for (i, n) in m.normals.iter().enumerate() {
            assert!((n.length() - 1.0).abs() < 1e-4, "{}: normal {i} = {n:?}", m.name);
        }
    }
}

fn assert_close(a: Vec3, b: [f32; 3], tol: f32, what: &str) {
    let b = Vec3::from_array(b);
    assert!((a - b).abs().max_element() <= tol, "{what}: {a:?} vs {b:?}");
}

/// A closed, consistently oriented surface uses every directed edge once
/// and its reverse once.
fn assert_watertight_and_oriented(indices: &[u32]) {
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for t in indices.chunks_exact(3) {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            *edges.entry((a, b)).or_default() += 1;
        }
    }
    for (&(a, b), &k) in &edges {
        assert_eq!(k, 1, "directed edge {a}->{b} used {k} times");
        assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}->{b} has no twin");
    }
}

#[test]
fn stanford_dragons_from_gzipped_ascii_ply() {
    let Some(dir) = data_dir() else { return };
    // (file, vertices, triangles, min, max) — counts from the headers, bounds by awk.
    let cases = [
        (
            "dragon_vrip_res2.ply.gz",
            100_250,
            202_520,
            [-0.108188, 0.0527392, -0.0503454],
            [0.0964062, 0.197139, 0.0411367],
        ),
        (
            "dragon_vrip_res3.ply.gz",
            22_998,
            47_794,
            [-0.107673, 0.0527743, -0.050051],
            [0.0959825, 0.196644, 0.0408262],
        ),
        ("dragon_vrip_res4.ply.gz", 5_205, 11_102, [-0.107585, 0.0528441, -0.049836], [0.0952357, 0.196343, 0.0408262]),
    ];
    for (file, nv, nt, lo, hi) in cases {
        let (s, r) = read(&dir.join(file));
        println!("{file}: {} triangles, {} vertices, bounds {:?}", s.triangle_count(), s.vertex_count(), r.bounds);
        assert_eq!(r.format, Some(MeshFormat::Ply));
        assert!(r.gzipped);
        assert_eq!(s.meshes.len(), 1);
        assert_eq!(s.vertex_count(), nv, "{file}");
        assert_eq!(s.triangle_count(), nt, "{file}");
        assert_eq!(r.generated_normals, 1, "{file} has no normals: they are generated");
        assert_close(r.bounds.min, lo, 1e-6, file);
        assert_close(r.bounds.max, hi, 1e-6, file);
        assert_unit_normals(&s);
    }
}

#[test]
fn cgal_bunny_from_off() {
    let Some(dir) = data_dir() else { return };
    let (s, r) = read(&dir.join("bunny00.off"));
    println!("bunny00.off: {} triangles, {} vertices", s.triangle_count(), s.vertex_count());
    assert_eq!(r.format, Some(MeshFormat::Off));
    assert_eq!(s.vertex_count(), 37_706);
    assert_eq!(s.triangle_count(), 75_408);
    assert_close(r.bounds.min, [-0.498959, -0.493434, -0.38649], 1e-6, "min");
    assert_close(r.bounds.max, [0.49922, 0.493767, 0.386086], 1e-6, "max");
    assert_unit_normals(&s);
    // The README says watertight: every edge pairs with its reverse, so the
    // indices were read in order. Then the generated normals point out:
    // the signed volume (divergence theorem) is positive, and the normals
    // mostly face away from the centre.
    let m = &s.meshes[0];
    assert_watertight_and_oriented(&m.indices);
    let volume: f32 = m
        .indices
        .chunks_exact(3)
        .map(|t| m.positions[t[0] as usize].dot(m.positions[t[1] as usize].cross(m.positions[t[2] as usize])) / 6.0)
        .sum();
    assert!(volume > 0.0, "signed volume {volume}");
    let c = r.bounds.center();
    let out = m.positions.iter().zip(&m.normals).filter(|(p, n)| (**p - c).dot(**n) > 0.0).count();
    assert!(out as f32 > 0.8 * m.positions.len() as f32, "{out} of {} normals face outwards", m.positions.len());
}

#[test]
fn box_textured_gltf_with_external_buffer_and_png() {
    let Some(dir) = data_dir() else { return };
    let (s, r) = read(&dir.join("gltf/BoxTextured-glTF/BoxTextured.gltf"));
    assert_eq!(r.format, Some(MeshFormat::Gltf));
    assert_eq!(s.triangle_count(), 12);
    assert_eq!(s.vertex_count(), 24);
    assert_eq!(s.meshes.len(), 1);
    // A ±0.5 cube (the root node swaps y and z, which keeps the cube).
    assert_close(r.bounds.min, [-0.5; 3], 1e-6, "min");
    assert_close(r.bounds.max, [0.5; 3], 1e-6, "max");
    assert_unit_normals(&s);
    let m = &s.meshes[0];
    let uv = m.uv0.as_ref().expect("TEXCOORD_0");
    let umax = uv.iter().map(|t| t.x).fold(f32::MIN, f32::max);
    assert_eq!(umax, 6.0, "accessor max of TEXCOORD_0 is 6");
    let mat = &s.materials[m.material.expect("material")];
    assert_eq!(mat.name, "Texture");
    assert_eq!(mat.metallic, 0.0);
    let t = mat.base_color_texture.expect("base colour texture");
    assert_eq!(t.wrap, [Wrap::MirroredRepeat, Wrap::ClampToEdge], "sampler wrapS 33648, wrapT 33071");
    let tex = &s.textures[t.texture];
    // CesiumLogoFlat.png: IHDR says 211 × 211, palette colour.
    assert_eq!((tex.width, tex.height), (211, 211));
    assert_eq!(tex.rgba8.len(), 211 * 211 * 4);
    assert!(tex.srgb);
    assert!(tex.rgba8.chunks_exact(4).any(|p| p[0] != p[1] || p[1] != p[2]), "the logo has colour");
    // The file's normals are face normals of the cube: the reader keeps them.
    assert_eq!(r.generated_normals, 0);
    for (p, n) in m.positions.iter().zip(&m.normals) {
        let axis = n.abs().max_element();
        assert!((axis - 1.0).abs() < 1e-6, "{n:?}");
        assert!((p.dot(*n) - 0.5).abs() < 1e-6, "face normal {n:?} at {p:?} points out of the cube");
    }
}

#[test]
fn two_cylinder_engine_glb_with_instancing() {
    let Some(dir) = data_dir() else { return };
    let (s, r) = read(&dir.join("gltf/2CylinderEngine-glTF-Binary/2CylinderEngine.glb"));
    println!(
        "2CylinderEngine.glb: {} triangles in {} mesh instances; {} source meshes with {} triangles",
        s.triangle_count(),
        s.meshes.len(),
        r.source_meshes,
        r.source_triangles
    );
    assert_eq!(r.format, Some(MeshFormat::Glb));
    // README: 75,730 triangles over 29 meshes; 67 nodes instance them (115
    // primitives, 121,496 triangles, 84,657 vertices in world space).
    assert_eq!(r.source_meshes, 29);
    assert_eq!(r.source_triangles, 75_730);
    assert_eq!(s.meshes.len(), 115);
    assert_eq!(s.triangle_count(), 121_496);
    assert_eq!(s.vertex_count(), 84_657);
    assert_eq!(r.skipped_primitives, 0);
    assert_close(r.bounds.min, [-371.69226, -180.97156, -139.99999], 2e-3, "min");
    assert_close(r.bounds.max, [371.69217, 92.04156, 128.0], 2e-3, "max");
    assert_unit_normals(&s);
    assert!(s.textures.is_empty());
    assert!(s.meshes.iter().all(|m| m.material.is_some_and(|i| i < s.materials.len())));
}

/// Independent cubic Bézier evaluation (de Casteljau, in f64) for the teapot check.
fn casteljau(p: [[f64; 3]; 4], t: f64) -> [f64; 3] {
    let mut q = p;
    for k in (1..4).rev() {
        for i in 0..k {
            let (a, b) = (q[i], q[i + 1]);
            q[i] = [0, 1, 2].map(|c| a[c] * (1.0 - t) + b[c] * t);
        }
    }
    q[0]
}

#[test]
fn utah_teapot_from_bezier_patches() {
    let Some(dir) = data_dir() else { return };
    let file = dir.join("teapot.bez");
    // Our own reading of the text: the keyword, then 28 × 16 points.
    let text = std::fs::read_to_string(&file).unwrap();
    let nums: Vec<f64> = text.split_whitespace().skip(1).map(|w| w.parse().unwrap()).collect();
    assert_eq!(nums.len(), 28 * 16 * 3);
    for n in [1u32, 4, 16] {
        let opts = MeshOptions { teapot_subdivisions: n, ..MeshOptions::default() };
        let (s, r) = read_mesh_with_report(&file, &opts).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.format, Some(MeshFormat::Bezier));
        let n = n as usize;
        assert_eq!(s.triangle_count(), 28 * n as u64 * n as u64 * 2);
        let m = &s.meshes[0];
        assert_eq!(m.positions.len(), 28 * (n + 1) * (n + 1));
        assert_unit_normals(&s);
        // Vertex (patch k, row r, column c) is the patch at u = c/n, v = r/n.
        for k in 0..28 {
            for (r, c) in [(0, 0), (n, n), (n / 2, n / 3), (1, n - 1)] {
                let (u, v) = (c as f64 / n as f64, r as f64 / n as f64);
                let pt = |i: usize, j: usize| {
                    let at = (k * 16 + 4 * i + j) * 3;
                    [nums[at], nums[at + 1], nums[at + 2]]
                };
                let rows: Vec<[f64; 3]> =
                    (0..4).map(|i| casteljau([pt(i, 0), pt(i, 1), pt(i, 2), pt(i, 3)], u)).collect();
                let want = casteljau([rows[0], rows[1], rows[2], rows[3]], v);
                let got = m.positions[k * (n + 1) * (n + 1) + r * (n + 1) + c];
                for d in 0..3 {
                    assert!((f64::from(got[d]) - want[d]).abs() < 1e-5, "patch {k} ({u}, {v}): {got:?} vs {want:?}");
                }
            }
        }
        if n == 16 {
            println!("teapot.bez at 16×16: {} triangles", s.triangle_count());
            // Outward: the body (patches 4–11, a surface of revolution about
            // the vertical line x = 0.5, y = 0) has every normal facing away
            // from its axis; and the signed volume about the centre of the
            // open bottom (z = min z, so the missing disk adds nothing) is
            // positive for outward-facing triangles.
            let per = (n + 1) * (n + 1);
            let body = &m.positions[4 * per..12 * per];
            let body_n = &m.normals[4 * per..12 * per];
            let out = body.iter().zip(body_n).filter(|(p, nn)| Vec3::new(p.x - 0.5, p.y, 0.0).dot(**nn) > 0.0).count();
            assert!(out as f32 > 0.99 * body.len() as f32, "{out} of {} body normals face outwards", body.len());
            let o = Vec3::new(0.5, 0.0, r.bounds.min.z);
            let volume: f32 = m
                .indices
                .chunks_exact(3)
                .map(|t| {
                    let [a, b, c] = [0, 1, 2].map(|k| m.positions[t[k] as usize] - o);
                    a.dot(b.cross(c)) / 6.0
                })
                .sum();
            assert!(volume > 0.0, "signed volume {volume}");
            // The analytic normals agree with the winding of the triangles.
            let g = mobivis_data::mesh::generate_normals(&m.positions, &m.indices);
            let agree = g.iter().zip(&m.normals).filter(|(a, b)| a.dot(**b) > 0.9).count();
            assert!(agree as f32 > 0.98 * g.len() as f32, "{agree} of {} analytic normals match the winding", g.len());
        }
    }
    // The seed's 15.7K-triangle teapot.
    assert_eq!(bezier_subdivisions_for(28, 15_700), 17);
    assert_eq!(28 * 17 * 17 * 2, 16_184);
}
