//! Screen-space AO against closed forms and the ray-traced reference
//! (`mobivis_bake::ao::ray_traced_ao`, 256 cosine-weighted rays per pixel
//! with the same radius, itself checked against the closed forms of a
//! plane, a wall and a corner in mobivis-bake), for every algorithm in its
//! naive and optimized forms:
//!
//! - a plane is open: mean error ≤ 0.015 and no pixel under 0.85 (GTAO's two
//!   slices per pixel scatter around 1 before the filter: 0.90 measured);
//! - an inside corner of three planes: mean absolute error ≤ 0.09 against the
//!   reference (0.019–0.082 measured at 128², lavapipe), and the closed forms
//!   (1 far from the walls, ½ at the foot of one, ¼ in the corner) within
//!   the per-algorithm tolerances the test states;
//! - the Stanford bunny: PSNR ≥ 21 dB against the reference (22.2–29.0 measured);
//! - similar triangles, the inverse projection and stored positions give
//!   the same AO; the filters lower the error, the separable bilateral
//!   filter stays ≥ 30 dB from the full one (50–62 measured); progressive AO
//!   converges, and keeps its gain through a camera move.
//!
//! Failures write the images to `target/test-failures/`.

use std::path::PathBuf;

use glam::{Vec2, Vec3};
use mobivis_bake::ao::{AccessError, access_error, ray_traced_ao};
use mobivis_data::mesh::{Mesh, Scene};
use mobivis_gpu::{Gpu, test_gpu};
use mobivis_render::ao::{
    AoAlgorithm, AoBlur, AoDepth, AoKernels, AoNormals, AoRenderer, AoResolution, AoSettings, Reconstruction,
};
use mobivis_render::scene::{SceneRenderer, SceneView};

#[path = "support/data.rs"]
mod data;
use data::data_dir;

const W: u32 = 128;
const H: u32 = 128;

fn kernels_for(s: &AoSettings) -> AoKernels {
    mobivis_bake::ao::kernel(s.kernel, s.kernel_points())
}

/// A square of half-size `s` centred on `c`, normal `n` (one of the axes).
fn square(c: Vec3, n: Vec3, s: f32) -> Mesh {
    let (u, v) = if n.x.abs() > 0.5 {
        (Vec3::Y, Vec3::Z)
    } else if n.y.abs() > 0.5 {
        (Vec3::Z, Vec3::X)
    } else {
        (Vec3::X, Vec3::Y)
    };
    let (u, v) = if u.cross(v).dot(n) > 0.0 { (u, v) } else { (v, u) };
    let p = vec![c - u * s - v * s, c + u * s - v * s, c + u * s + v * s, c - u * s + v * s];
    let mut m = Mesh::new("square", p, vec![0, 1, 2, 0, 2, 3]);
    m.normals = vec![n; 4];
    m
}

fn scene_of(meshes: Vec<Mesh>) -> Scene {
    Scene { meshes, ..Default::default() }
}

fn reference(scene: &Scene, view: &SceneView, radius: f32) -> Vec<Option<f32>> {
    let bvh = mobivis_bake::lightmap::scene_bvh(scene);
    let vp = view.projection(W as f32 / H as f32) * view.view_matrix();
    ray_traced_ao(&bvh, view.eye, vp, W, H, radius, 256)
}

fn save_failure(name: &str, img: &[f32], reference: &[Option<f32>]) {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../target/test-failures"));
    let _ = std::fs::create_dir_all(&dir);
    let grey = |v: &[f32]| -> Vec<u8> {
        v.iter()
            .flat_map(|a| {
                let g = (a.clamp(0.0, 1.0) * 255.0).round() as u8;
                [g, g, g, 255]
            })
            .collect()
    };
    let r: Vec<f32> = reference.iter().map(|r| r.unwrap_or(1.0)).collect();
    let _ = image::save_buffer(dir.join(format!("{name}.png")), &grey(img), W, H, image::ColorType::Rgba8);
    let _ = image::save_buffer(dir.join(format!("{name}-reference.png")), &grey(&r), W, H, image::ColorType::Rgba8);
}

fn render(gpu: &Gpu, scene: &SceneRenderer, view: &SceneView, s: &AoSettings) -> Vec<f32> {
    let ao = AoRenderer::new(gpu, scene, s, &kernels_for(s)).unwrap_or_else(|e| panic!("{s}: {e}"));
    ao.render(gpu, scene, view, W, H).unwrap_or_else(|e| panic!("{s}: {e}"))
}

fn error_of(gpu: &Gpu, scene: &SceneRenderer, view: &SceneView, s: &AoSettings, r: &[Option<f32>]) -> AccessError {
    access_error(&render(gpu, scene, view, s), r)
}

fn corner_scene() -> (Scene, SceneView) {
    let scene = mobivis_data::synthetic::inside_corner();
    let view = SceneView {
        eye: Vec3::new(3.2, 2.6, 3.2),
        target: Vec3::new(0.4, 0.3, 0.4),
        up: Vec3::Y,
        fov_y_deg: 60.0,
        near: 0.1,
        far: 20.0,
    };
    (scene, view)
}

#[test]
fn a_plane_is_open_for_every_algorithm() {
    let Some(gpu) = test_gpu() else { return };
    let scene = scene_of(vec![square(Vec3::ZERO, Vec3::Y, 10.0)]);
    let renderer = SceneRenderer::new(&gpu, &scene, None).unwrap();
    let view = SceneView {
        eye: Vec3::new(0.0, 2.0, 3.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 50.0,
        near: 0.1,
        far: 30.0,
    };
    let r = reference(&scene, &view, 0.5);
    assert!(r.iter().flatten().all(|&a| a == 1.0), "the reference sees an open plane");
    for &algo in AoAlgorithm::ALL {
        for s in [AoSettings::naive(algo, 0.5), AoSettings::optimized(algo, 0.5)] {
            let img = render(&gpu, &renderer, &view, &s);
            let e = access_error(&img, &r);
            let min = img.iter().zip(&r).filter(|(_, r)| r.is_some()).map(|(a, _)| *a).fold(1.0f32, f32::min);
            println!("plane {s}: mean error {:.4}, min access {min:.3}", e.mae);
            if e.mae > 0.015 || min < 0.85 {
                save_failure(&format!("ao-plane-{algo}"), &img, &r);
            }
            assert!(e.mae <= 0.015 && min >= 0.85, "{s}: a plane should be open: mean error {:.4}, min {min}", e.mae);
        }
    }
}

#[test]
fn an_inside_corner_matches_the_closed_form_reference() {
    let Some(gpu) = test_gpu() else { return };
    let (scene, view) = corner_scene();
    let renderer = SceneRenderer::new(&gpu, &scene, None).unwrap();
    let radius = 1.0;
    let r = reference(&scene, &view, radius);
    for &algo in AoAlgorithm::ALL {
        for s in [AoSettings::naive(algo, radius), AoSettings::optimized(algo, radius)] {
            let img = render(&gpu, &renderer, &view, &s);
            let e = access_error(&img, &r);
            println!("corner {s}: MAE {:.4}, PSNR {:.1} dB", e.mae, e.psnr);
            if e.mae > 0.09 {
                save_failure(&format!("ao-corner-{algo}"), &img, &r);
            }
            assert!(e.mae <= 0.09, "{s}: MAE {:.4} against the reference", e.mae);
            // The closed forms themselves at three floor points (3 × 3
            // pixel means): open far from the walls (1), half open at the
            // foot of one wall (½), a quarter open in the corner (¼; the
            // reference reads 0.53 and 0.30 there, the pixels reaching a
            // little away from the walls). Screen-space AO is lighter in
            // creases; how much is stated per algorithm, from measurement:
            // Crytek, without normals, up to 0.54 off in the corner, HBAO
            // (its 1 − r²/R² attenuation) 0.42, the others ≤ 0.18.
            let tol = match algo {
                AoAlgorithm::Crytek => 0.6,
                AoAlgorithm::Hbao => 0.45,
                _ => 0.2,
            };
            let far = at(&img, &view, Vec3::new(2.5, 0.0, 2.5));
            let edge = at(&img, &view, Vec3::new(0.03, 0.0, 2.0));
            let corner = at(&img, &view, Vec3::new(0.05, 0.0, 0.05));
            println!("  far {far:.3} (1), edge {edge:.3} (½), corner {corner:.3} (¼)");
            assert!((far - 1.0).abs() <= 0.05, "{s}: {far:.3} far from the walls");
            assert!((edge - 0.5).abs() <= tol, "{s}: {edge:.3} at the foot of a wall (½)");
            assert!((corner - 0.25).abs() <= tol, "{s}: {corner:.3} in the corner (¼)");
            assert!(edge < 0.85 && corner <= edge + 0.05, "{s}: the corner is darker than the edge");
        }
    }
}

/// The mean access over the 3 × 3 pixels around the projection of `p`.
fn at(img: &[f32], view: &SceneView, p: Vec3) -> f32 {
    let clip = view.projection(W as f32 / H as f32) * view.view_matrix() * p.extend(1.0);
    let ndc = clip.truncate() / clip.w;
    let (x, y) = (((ndc.x * 0.5 + 0.5) * W as f32) as i64, ((0.5 - ndc.y * 0.5) * H as f32) as i64);
    let mut sum = 0.0;
    for dy in -1..=1 {
        for dx in -1..=1 {
            let (u, v) = ((x + dx).clamp(0, W as i64 - 1), (y + dy).clamp(0, H as i64 - 1));
            sum += img[(v * W as i64 + u) as usize];
        }
    }
    sum / 9.0
}

#[test]
fn similar_triangles_match_the_inverse_projection() {
    // The closed forms, in f32 as the shaders compute them: the view ray
    // through the pixel times the linear depth, against the inverse
    // projection of the hardware depth, over the frustum.
    let view = SceneView {
        eye: Vec3::new(0.0, 0.0, 5.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 50.0,
        near: 0.1,
        far: 100.0,
    };
    let (w, h) = (640.0f32, 480.0f32);
    let proj = view.projection(w / h);
    let inv = proj.inverse();
    let tan = (view.fov_y_deg.to_radians() * 0.5).tan();
    let mut worst = 0.0f32;
    for &l in &[0.2f32, 1.0, 4.0, 20.0, 90.0] {
        for &(px, py) in &[(0.5f32, 0.5f32), (320.0, 240.0), (639.5, 10.5), (100.25, 479.5)] {
            let ndc = Vec2::new(px / w * 2.0 - 1.0, 1.0 - py / h * 2.0);
            let similar = Vec3::new(ndc.x * tan * (w / h), ndc.y * tan, -1.0) * l;
            let clip = proj * glam::Vec4::new(similar.x, similar.y, similar.z, 1.0);
            let d = clip.z / clip.w;
            let p = inv * glam::Vec4::new(ndc.x, ndc.y, d, 1.0);
            let inverse = p.truncate() / p.w;
            worst = worst.max((similar - inverse).length() / l);
        }
    }
    // A D32F depth value near the far plane carries about 2⁻²⁴ / (1 − n/f)
    // of relative error; through the inverse projection that grows to ~f/n × 2⁻²⁴.
    assert!(worst < 1e-3, "relative difference {worst}");
    let Some(gpu) = test_gpu() else { return };
    // On the GPU: the same view of the corner through both reconstructions
    // (and stored positions) gives the same AO image.
    let (scene, view) = corner_scene();
    let renderer = SceneRenderer::new(&gpu, &scene, None).unwrap();
    for &algo in AoAlgorithm::ALL {
        let base = AoSettings { depth: AoDepth::D32, ..AoSettings::naive(algo, 1.0) };
        let a = render(&gpu, &renderer, &view, &AoSettings { reconstruction: Reconstruction::Similar, ..base });
        let b = render(&gpu, &renderer, &view, &AoSettings { reconstruction: Reconstruction::Inverse, ..base });
        let c = render(&gpu, &renderer, &view, &AoSettings { depth: AoDepth::Position, ..base });
        let diff = |x: &[f32], y: &[f32]| {
            let n = x.iter().zip(y).filter(|(p, q)| (*p - *q).abs() > 2.5 / 255.0).count();
            n as f64 / x.len() as f64
        };
        let (ab, ac) = (diff(&a, &b), diff(&a, &c));
        println!(
            "{algo}: similar vs inverse {:.2} % of pixels differ, vs stored positions {:.2} %",
            ab * 100.0,
            ac * 100.0
        );
        assert!(ab <= 0.01, "{algo}: similar vs inverse: {:.2} % of pixels differ by over 2 levels", ab * 100.0);
        assert!(ac <= 0.05, "{algo}: similar vs stored positions: {:.2} % of pixels differ", ac * 100.0);
    }
}

#[test]
fn every_algorithm_is_close_to_the_ray_traced_reference_on_the_bunny() {
    let Some(gpu) = test_gpu() else { return };
    let Some(dir) = data_dir("meshes") else { return };
    let scene = mobivis_io::read_mesh(&dir.join("meshes/bunny00.off"), &Default::default()).unwrap();
    let renderer = SceneRenderer::new(&gpu, &scene, None).unwrap();
    let b = scene.bounds();
    let view = SceneView::orbit(&b, 30.0, 20.0, 0.9);
    let radius = 0.1 * b.size().length();
    let r = reference(&scene, &view, radius);
    for &algo in AoAlgorithm::ALL {
        for s in [AoSettings::naive(algo, radius), AoSettings::optimized(algo, radius)] {
            let img = render(&gpu, &renderer, &view, &s);
            let e = access_error(&img, &r);
            println!("bunny {s}: PSNR {:.1} dB, MAE {:.4}", e.psnr, e.mae);
            if e.psnr < 21.0 {
                save_failure(&format!("ao-bunny-{algo}"), &img, &r);
            }
            assert!(e.psnr >= 21.0, "{s}: PSNR {:.1} dB against the reference", e.psnr);
        }
    }
}

#[test]
fn filters_and_progressive_ao_reduce_the_error() {
    let Some(gpu) = test_gpu() else { return };
    let (scene, view) = corner_scene();
    let renderer = SceneRenderer::new(&gpu, &scene, None).unwrap();
    let radius = 1.0;
    let r = reference(&scene, &view, radius);
    for &algo in AoAlgorithm::ALL {
        let base = AoSettings { resolution: AoResolution::Full, ..AoSettings::optimized(algo, radius) };
        let none = error_of(&gpu, &renderer, &view, &AoSettings { blur: AoBlur::None, ..base }, &r);
        let full = render(&gpu, &renderer, &view, &AoSettings { blur: AoBlur::Bilateral, ..base });
        let sep = render(&gpu, &renderer, &view, &AoSettings { blur: AoBlur::BilateralSeparable, ..base });
        let (ef, es) = (access_error(&full, &r), access_error(&sep, &r));
        let sep_vs_full = access_error(&sep, &full.iter().map(|v| Some(*v)).collect::<Vec<_>>());
        println!(
            "{algo}: MSE none {:.5}, bilateral {:.5}, separable {:.5}; separable vs full {:.1} dB",
            none.mse, ef.mse, es.mse, sep_vs_full.psnr
        );
        assert!(ef.mse <= none.mse * 1.05 && es.mse <= none.mse * 1.05, "{algo}: the filters should not add error");
        assert!(sep_vs_full.psnr >= 30.0, "{algo}: separable vs full bilateral {:.1} dB", sep_vs_full.psnr);
        // Progressive: 8 frames of a static camera beat one frame.
        let p = AoSettings { samples: 4, blur: AoBlur::None, progressive: 8, ..base };
        let ao = AoRenderer::new(&gpu, &renderer, &p, &kernels_for(&p)).unwrap();
        let first = access_error(&ao.render(&gpu, &renderer, &view, W, H).unwrap(), &r);
        let mut last = first;
        for _ in 1..8 {
            last = access_error(&ao.render(&gpu, &renderer, &view, W, H).unwrap(), &r);
        }
        println!("{algo}: progressive MSE frame 1 {:.5}, frame 8 {:.5}", first.mse, last.mse);
        assert!(last.mse < first.mse, "{algo}: progressive AO should converge ({} → {})", first.mse, last.mse);
        // A moving camera: the history is reprojected; the frame after a
        // small move stays close to a fresh converged view of it.
        let moved = SceneView { eye: view.eye + Vec3::new(0.15, 0.0, -0.15), ..view };
        let rm = reference(&scene, &moved, radius);
        let after = access_error(&ao.render(&gpu, &renderer, &moved, W, H).unwrap(), &rm);
        let single = error_of(&gpu, &renderer, &moved, &AoSettings { progressive: 0, ..p }, &rm);
        println!("{algo}: after a move MSE {:.5} (one fresh frame {:.5})", after.mse, single.mse);
        assert!(after.mse <= single.mse * 1.05, "{algo}: reprojection should keep the history's gain");
    }
}

#[test]
fn settings_reject_out_of_range_values() {
    let s = AoSettings::optimized(AoAlgorithm::Gtao, 1.0);
    assert!(AoSettings { samples: 3, ..s }.validate().unwrap_err().contains("--samples"));
    assert!(AoSettings { samples: 64, ..s }.validate().is_err());
    assert!(AoSettings { radius: f32::NAN, ..s }.validate().unwrap_err().contains("--radius"));
    assert!(AoSettings { blur_radius: 0, ..s }.validate().is_err());
    assert!(AoSettings { normals: AoNormals::Rgb, ..s }.validate().is_ok());
}

#[test]
fn progressive_ao_drops_the_history_where_a_move_uncovers_the_floor() {
    // A floating box in front of the foot of a wall; the camera slides
    // sideways after 8 still frames. The dark floor-wall edge the box hid
    // must not inherit the box's open front face (depth-based rejection):
    // there the error stays that of a fresh frame.
    let Some(gpu) = test_gpu() else { return };
    let mut meshes = vec![square(Vec3::ZERO, Vec3::Y, 5.0), square(Vec3::new(0.0, 2.5, -1.0), Vec3::Z, 2.5)];
    for (c, n) in [
        (Vec3::new(0.0, 1.3, 0.5), Vec3::Y),
        (Vec3::new(0.0, 0.3, 0.5), -Vec3::Y),
        (Vec3::new(0.5, 0.8, 0.5), Vec3::X),
        (Vec3::new(-0.5, 0.8, 0.5), -Vec3::X),
        (Vec3::new(0.0, 0.8, 1.0), Vec3::Z),
        (Vec3::new(0.0, 0.8, 0.0), -Vec3::Z),
    ] {
        meshes.push(square(c, n, 0.5));
    }
    let scene = scene_of(meshes);
    let renderer = SceneRenderer::new(&gpu, &scene, None).unwrap();
    let a = SceneView {
        eye: Vec3::new(0.0, 0.9, 4.0),
        target: Vec3::new(0.0, 0.4, -1.0),
        up: Vec3::Y,
        fov_y_deg: 55.0,
        near: 0.1,
        far: 30.0,
    };
    let b = SceneView { eye: Vec3::new(2.2, 0.9, 3.4), ..a };
    let radius = 0.6;
    let s = AoSettings::progressive(AoAlgorithm::Gtao, radius, 8);
    let ao = AoRenderer::new(&gpu, &renderer, &s, &kernels_for(&s)).unwrap();
    for _ in 0..8 {
        ao.render(&gpu, &renderer, &a, W, H).unwrap();
    }
    let moved = ao.render(&gpu, &renderer, &b, W, H).unwrap();
    let fresh = render(&gpu, &renderer, &b, &AoSettings { progressive: 0, ..s });
    let r = reference(&scene, &b, radius);
    // The floor and wall pixels of view b that view a could not see.
    let bvh = mobivis_bake::lightmap::scene_bvh(&scene);
    let inv = (b.projection(W as f32 / H as f32) * b.view_matrix()).inverse();
    let mut uncovered = Vec::new();
    for i in 0..W * H {
        let (x, y) = (i % W, i / W);
        let ndc = Vec2::new((x as f32 + 0.5) / W as f32 * 2.0 - 1.0, 1.0 - (y as f32 + 0.5) / H as f32 * 2.0);
        let far = inv * glam::Vec4::new(ndc.x, ndc.y, 1.0, 1.0);
        let d = (far.truncate() / far.w - b.eye).normalize();
        let Some(hit) = bvh.nearest(b.eye, d, f32::INFINITY) else { continue };
        let p = b.eye + d * hit.t;
        let to_a = a.eye - p;
        let background = p.y.abs() < 1e-3 || (p.z + 1.0).abs() < 1e-3;
        if background && bvh.occluded(p + to_a.normalize() * 1e-3, to_a.normalize(), to_a.length()) {
            uncovered.push(i as usize);
        }
    }
    assert!(uncovered.len() > 100, "the move uncovers the wall's foot ({} pixels)", uncovered.len());
    let mae = |img: &[f32]| {
        uncovered.iter().map(|&i| (img[i] - r[i].unwrap_or(1.0)).abs() as f64).sum::<f64>() / uncovered.len() as f64
    };
    let (m, f) = (mae(&moved), mae(&fresh));
    println!("uncovered ({} pixels): MAE after the move {m:.4}, fresh frame {f:.4}", uncovered.len());
    // Without the rejection this measured 0.084 against 0.054.
    assert!(m <= f + 0.01, "ghosting: {m:.4} against a fresh frame's {f:.4}");
    let (em, ef) = (access_error(&moved, &r), access_error(&fresh, &r));
    // Screen-space AO depends on the view, so after a move this large the
    // kept history carries view a's estimate: printed, not asserted (the
    // gain through a small move is asserted above).
    println!("whole frame: MSE after the move {:.5}, fresh frame {:.5}", em.mse, ef.mse);
}
