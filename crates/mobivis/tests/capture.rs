//! `mobivis capture synth` → `mobivis capture` end to end, bad manifests,
//! and `mobivis bake ao`.

mod common;

use std::path::{Path, PathBuf};

use common::{mobivis, stderr};
use mobivis_data::HdrImage;

fn scratch(name: &str) -> PathBuf {
    common::scratch_in("capture", name)
}

fn data_dir() -> Option<PathBuf> {
    common::data_dir_with("hdr")
}

/// A textured panorama with a sun 4,000× the sky: tiles (corners to match)
/// over a vertical gradient.
fn panorama(path: &Path) {
    let (w, h) = (512u32, 256u32);
    let hash = |x: u32, y: u32| {
        let mut v = x.wrapping_mul(0x8DA6_B343) ^ y.wrapping_mul(0xD816_3841);
        v ^= v >> 13;
        v = v.wrapping_mul(0x5BD1_E995);
        ((v >> 8) & 0xFFFF) as f32 / 65535.0
    };
    let sun = glam::Vec3::new(0.4, 0.5, -0.77).normalize();
    let px = (0..w * h)
        .map(|p| {
            let (x, y) = (p % w, p / w);
            let (u, v) = ((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
            let d = mobivis_data::env::equirect_direction(u, v);
            let tile = hash((u * 64.0) as u32, (v * 32.0) as u32);
            let l = (0.05 + 1.2 * (1.0 - v) * (1.0 - v)) * (0.2 + 1.6 * tile)
                + 4000.0 * ((d.dot(sun) - 1.0) * 3000.0).exp();
            [l, l * 0.9, l * (0.7 + 0.5 * tile)]
        })
        .collect();
    mobivis_io::write_exr_rgb(path, &HdrImage::new(w, h, px).unwrap()).unwrap();
}

fn report(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The "Done when" of the capture on a generated panorama: 2° IMU noise,
/// auto-exposure and an HDR burst through synth → capture.
fn check_capture(env: &Path, dir: &Path, size: &str, map_size: &str) {
    let scan = dir.join("scan");
    let out = mobivis(&[
        "capture",
        "synth",
        env.to_str().unwrap(),
        "-o",
        scan.to_str().unwrap(),
        "--size",
        size,
        "--auto-exposure",
        "--imu-noise",
        "2",
        "--hdr-burst",
        "6",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let manifest = scan.join("capture.json");
    let exr = dir.join("env.exr");
    let rep = dir.join("report.json");
    let out = mobivis(&[
        "capture",
        manifest.to_str().unwrap(),
        "-o",
        exr.to_str().unwrap(),
        "--size",
        map_size,
        "--report",
        rep.to_str().unwrap(),
        "--truth",
        env.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    println!("{}", String::from_utf8_lossy(&out.stdout));
    assert!(exr.exists() && dir.join("env.coverage.png").exists());
    let r = report(&rep);
    let t = &r["truth"];
    let med = t["median_abs_log2_error"].as_f64().unwrap();
    let irr = t["sh9_irradiance_error_max"].as_f64().unwrap();
    let before = t["orientation_error_deg_before"].as_f64().unwrap();
    let after = t["orientation_error_deg_after"].as_f64().unwrap();
    assert!(med <= 0.15, "median |log2 error| {med}");
    assert!(irr <= 0.05, "SH9 irradiance error {irr}");
    assert!(after * 4.0 <= before && after <= 0.5, "orientation {before}° → {after}°");
    assert!(r["totals"]["coverage"].as_f64().unwrap() > 0.99);
    let frames = r["frames"].as_array().unwrap();
    assert!(
        frames.iter().all(|f| f["orientation"].as_array().unwrap().len() == 4 && f["exposure"].as_f64().unwrap() > 0.0)
    );
    // Most poses align (burst members share their first frame's pose and
    // report no residual of their own).
    let m = report(&manifest);
    let poses =
        m["frames"].as_array().unwrap().windows(2).filter(|w| w[0]["orientation"] != w[1]["orientation"]).count() + 1;
    let aligned = frames.iter().filter(|f| f["residual_px"].is_number()).count();
    assert!(aligned * 10 >= poses * 8, "{aligned} of {poses} poses aligned");
}

#[test]
fn synth_then_capture_recovers_a_generated_panorama() {
    let dir = scratch("generated");
    let env = dir.join("pano.exr");
    panorama(&env);
    check_capture(&env, &dir, "200x150", "256x128");
}

#[test]
fn synth_then_capture_recovers_a_real_panorama() {
    let Some(data) = data_dir() else { return };
    let dir = scratch("real");
    check_capture(&data.join("hdr/blender/city.exr"), &dir, "320x240", "512x256");
}

/// Issue 22's scan of small lamps and low suns: four pitch rings of 12 at
/// 70°, every frame metered on its own, HDR bursts 3 stops apart until
/// nothing clips, 2° of IMU noise, no sensor noise. Estimated one at a
/// time (each burst member against the previous one, kept when its base
/// was re-estimated later), the exposures of whole bursts came out 87 %
/// (studio) and 72 % (sunset) off; solved jointly from every overlap
/// (the members following their base through the measured steps) they are
/// within 1.6 % and 0.7 %, and the highlights come back (sunset ×1.62 →
/// ×0.994, studio ×0.959 → ×0.976; studio's SH band 1 ×0.717 → ×0.856 —
/// the rest is the photometric alignment of its blank backdrop: ×0.994
/// with perfect poses).
#[test]
fn bursts_under_small_lamps_keep_their_exposures() {
    let Some(data) = data_dir() else { return };
    // Not a GPU test: once per `cargo test`, not again in the tier passes.
    if std::env::var_os("MOBIVIS_TIER").is_some() {
        return;
    }
    // (map, exposure error, highlights ±, SH band-1 energy ±): measured 1.6 %,
    // ×0.976, ×0.856 (studio); 0.7 %, ×0.994, ×0.997 (sunset).
    for (name, exposure, highlights, band1) in [("studio", 0.04, 0.05, 0.17), ("sunset", 0.03, 0.03, 0.03)] {
        let dir = scratch(&format!("lamps-{name}"));
        let env = data.join(format!("hdr/pmndrs/{name}.exr"));
        let scan = dir.join("scan");
        let out = mobivis(&[
            "capture",
            "synth",
            env.to_str().unwrap(),
            "-o",
            scan.to_str().unwrap(),
            "--size",
            "320x240",
            "--fov",
            "70",
            "--rings=-67.5:12,-22.5:12,22.5:12,67.5:12",
            "--auto-exposure",
            "--meter-each-frame",
            "--noise",
            "0",
            "--hdr-burst",
            "8",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let rep = dir.join("report.json");
        let out = mobivis(&[
            "capture",
            scan.join("capture.json").to_str().unwrap(),
            "-o",
            dir.join("env.exr").to_str().unwrap(),
            "--size",
            "256x128",
            "--report",
            rep.to_str().unwrap(),
            "--truth",
            env.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let t = &report(&rep)["truth"];
        let (e, h, b1) = (
            t["exposure_error_max"].as_f64().unwrap(),
            t["highlight_ratio"].as_f64().unwrap(),
            t["sh9_band_energy_ratio"][1].as_f64().unwrap(),
        );
        eprintln!("{name}: exposure error max {:.1} %, highlights ×{h:.3}, band 1 ×{b1:.3}", 100.0 * e);
        assert!(e < exposure, "{name}: exposure error max {:.1} %", 100.0 * e);
        assert!((h - 1.0).abs() < highlights, "{name}: highlights ×{h:.3}");
        assert!((b1 - 1.0).abs() < band1, "{name}: SH band-1 energy ×{b1:.3}");
    }
}

#[test]
fn bad_manifests_exit_2_naming_the_frame() {
    let dir = scratch("bad");
    for (name, w, h) in [("a.png", 32, 24), ("b.png", 32, 24), ("small.png", 16, 16)] {
        mobivis_io::write_png(&dir.join(name), w, h, &vec![100u8; (w * h * 4) as usize]).unwrap();
    }
    let frame = |img: &str| serde_json::json!({"image": img, "orientation": [1, 0, 0, 0], "fx": 30, "fy": 30, "cx": 16, "cy": 12});
    let mut quat = frame("b.png");
    quat["orientation"] = serde_json::json!([0.9, 0.1, 0, 0]);
    let mut focal = frame("b.png");
    focal["fy"] = 0.into();
    let cases = [
        ("missing", vec![frame("a.png"), frame("nope.png")], "frame 1 (nope.png)"),
        ("quat", vec![frame("a.png"), quat], "not a unit quaternion"),
        ("focal", vec![frame("a.png"), focal], "focal length fy"),
        ("mixed", vec![frame("a.png"), frame("small.png")], "frame 1 (small.png) is 16×16 but frame 0 is 32×24"),
    ];
    for (case, frames, want) in cases {
        let m = dir.join(format!("{case}.json"));
        std::fs::write(&m, serde_json::json!({ "frames": frames }).to_string()).unwrap();
        let out_exr = dir.join(format!("{case}.exr"));
        let res = mobivis(&["capture", m.to_str().unwrap(), "-o", out_exr.to_str().unwrap()]);
        let e = stderr(&res);
        assert_eq!(res.status.code(), Some(2), "{case}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{case}: {e}");
        assert!(e.contains(want) && e.contains(&format!("{case}.json")), "{case}: {e}");
        assert!(!out_exr.exists());
    }
    // Bad options.
    let m = dir.join("quat.json");
    for args in [
        vec!["capture", m.to_str().unwrap(), "-o", "x.exr", "--size", "100x100"],
        vec!["capture", m.to_str().unwrap(), "-o", "x.exr", "--align", "sift"],
        vec!["capture", m.to_str().unwrap(), "-o", "x.png"],
        vec!["capture", "synth", "nope.hdr", "-o", "scan", "--fov", "0"],
        vec!["capture", "synth", "nope.hdr", "-o", "scan", "--rings", "100:12"],
        vec!["capture", "synth", "nope.hdr", "-o", "scan", "--rings=-30:0"],
        vec!["capture", "synth", "nope.hdr", "-o", "scan", "--rings", "30"],
    ] {
        let res = mobivis(&args);
        assert_eq!(res.status.code(), Some(2), "{args:?}: {}", stderr(&res));
    }
}

/// The box's faces (outward): four sides, the top, the bottom.
const FACES: [&str; 6] = ["1 2 6 5", "2 3 7 6", "3 4 8 7", "4 1 5 8", "5 6 7 8", "1 4 3 2"];

/// A 1-wide, 1-high box standing at the origin, closed, or open at the
/// bottom on a 4 × 4 floor when `floor`, as OBJ.
fn box_obj(path: &Path, floor: bool) {
    let c = [(-0.5, 0.0, -0.5), (0.5, 0.0, -0.5), (0.5, 0.0, 0.5), (-0.5, 0.0, 0.5)];
    let mut s = String::new();
    for (x, y, z) in c {
        s += &format!("v {x} {y} {z}\n");
    }
    for (x, _, z) in c {
        s += &format!("v {x} 1 {z}\n");
    }
    // Open at the bottom when it stands on the floor.
    let faces: &[&str] = if floor { &FACES[..5] } else { &FACES };
    for f in faces {
        s += &format!("f {f}\n");
    }
    if floor {
        s += "v -2 0 -2\nv 2 0 -2\nv 2 0 2\nv -2 0 2\nf 9 11 10\nf 9 12 11\n";
    }
    std::fs::write(path, s).unwrap();
}

#[test]
fn bake_ao_writes_vertex_and_ground_ao_and_refuses_bad_input() {
    let dir = scratch("ao");
    let model = dir.join("box.obj");
    box_obj(&model, true);
    let out = dir.join("ao");
    let res =
        mobivis(&["bake", "ao", model.to_str().unwrap(), "-o", out.to_str().unwrap(), "--rays", "256", "--ground"]);
    assert!(res.status.success(), "{}", stderr(&res));
    let m = report(&out.join("manifest.json"));
    assert_eq!(m["mode"], "per-vertex");
    let bytes = std::fs::read(out.join("vertex_ao.bin")).unwrap();
    let vertices: u64 = m["meshes"].as_array().unwrap().iter().map(|x| x["count"].as_u64().unwrap()).sum();
    assert_eq!(bytes.len() as u64, 4 * vertices);
    let ao: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    assert!(ao.iter().all(|a| (0.0..=1.0).contains(a)));
    // The box's top corners are open (access 1); its base corners sit in a
    // floor/wall crease (access ½ of a wall… less at the corner): below 0.75.
    assert!(ao.iter().any(|&a| a > 0.99) && ao.iter().any(|&a| a < 0.75), "{ao:?}");
    let g = image::open(out.join("ground.png")).unwrap().to_luma8();
    let (w, h) = g.dimensions();
    // Dark under the box, open far from it.
    assert!(g.get_pixel(w / 2, h / 2)[0] < 40 && g.get_pixel(1, 1)[0] > 200);
    // A lightmap of a model without UV1: one is generated, and the model
    // with it written beside the maps, the same triangles.
    let lm = dir.join("ao-lightmap");
    let res = mobivis(&["bake", "ao", model.to_str().unwrap(), "-o", lm.to_str().unwrap(), "--lightmap", "64"]);
    assert!(res.status.success(), "{}", stderr(&res));
    let m = report(&lm.join("manifest.json"));
    assert_eq!(m["model_with_uv1"], "model.glb");
    assert_eq!(m["meshes"][0]["uv1"], "generated");
    let back = mobivis_io::read_mesh(&lm.join("model.glb"), &mobivis_io::MeshOptions::default()).unwrap();
    let original = mobivis_io::read_mesh(&model, &mobivis_io::MeshOptions::default()).unwrap();
    assert_eq!(back.triangle_count(), original.triangle_count());
    assert!(back.meshes.iter().all(|m| m.uv1.is_some()));
    let map = image::open(lm.join("lightmap_0.png")).unwrap().to_luma8();
    assert!(map.pixels().any(|p| p[0] > 250) && map.pixels().any(|p| p[0] < 190), "the crease is darker");
    // Bad input: exit 2, one line, no output.
    for args in [
        vec!["bake", "ao", "missing.obj", "-o", "x"],
        vec!["bake", "ao", model.to_str().unwrap(), "-o", "y", "--rays", "0"],
        vec!["bake", "ao", model.to_str().unwrap(), "-o", "z", "--lightmap", "2"],
    ] {
        let res = mobivis(&args);
        let e = stderr(&res);
        assert_eq!(res.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        assert!(!Path::new(args[4]).exists());
    }
}

fn has_gpu() -> bool {
    mobivis_gpu::test_gpu().is_some()
}

/// `render ar` over a flat grey photograph: far from the object the photo
/// is untouched, the object covers the middle, and the ground under it is
/// darkened (its AO and shadow); bad input exits 2.
#[test]
fn render_ar_composites_the_object_and_its_ground_shadow() {
    let dir = scratch("ar");
    let model = dir.join("box.obj");
    box_obj(&model, false);
    let env = dir.join("pano.exr");
    panorama(&env);
    let photo = dir.join("photo.png");
    let (w, h) = (160u32, 120u32);
    mobivis_io::write_png(&photo, w, h, &vec![128u8; (w * h * 4) as usize]).unwrap();
    let out = dir.join("ar.png");
    let args = [
        "render",
        "ar",
        "--background",
        photo.to_str().unwrap(),
        "--env",
        env.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--place",
        "0,-1,-3",
        "--scale",
        "0.8",
        "--rays",
        "64",
        "-o",
        out.to_str().unwrap(),
    ];
    if !has_gpu() {
        eprintln!("skipped: no GPU adapter");
        return;
    }
    let res = mobivis(&args);
    assert!(res.status.success(), "{}", stderr(&res));
    let img = image::open(&out).unwrap().to_rgba8();
    // The top corner sees sky over the photo: untouched.
    assert!(img.get_pixel(2, 2).0[..3].iter().all(|&c| c.abs_diff(128) <= 1), "{:?}", img.get_pixel(2, 2));
    // The box stands at the centre bottom; its middle is rendered.
    let centre = img.get_pixel(w / 2, h * 58 / 100).0;
    assert!(centre[..3].iter().any(|&c| c.abs_diff(128) > 8), "{centre:?}");
    // The ground right in front of the box's base is darker than far away.
    let mut darkest = 255u8;
    for y in h * 70 / 100..h {
        for x in w * 40 / 100..w * 60 / 100 {
            let p = img.get_pixel(x, y).0;
            if p[..3].iter().all(|&c| c < 128) {
                darkest = darkest.min(p[1]);
            }
        }
    }
    let far = img.get_pixel(2, h - 2).0[1];
    assert!(darkest < 120 && far >= 124, "ground under the box {darkest}, far {far}");
    for bad_args in [
        vec![
            "render",
            "ar",
            "--background",
            "missing.png",
            "--env",
            env.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
            "-o",
            "a.png",
        ],
        vec![
            "render",
            "ar",
            "--background",
            photo.to_str().unwrap(),
            "--env",
            env.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
            "--place",
            "0,1,-3",
            "-o",
            "b.png",
        ],
    ] {
        let res = mobivis(&bad_args);
        assert_eq!(res.status.code(), Some(2), "{bad_args:?}: {}", stderr(&res));
        assert!(!Path::new(bad_args[bad_args.len() - 1]).exists());
    }
}

/// `bench ar` writes the seed's table: a run per model with its frame time
/// and triangle count, and the capture's time per frame.
#[test]
fn bench_ar_writes_a_run_per_model() {
    if !has_gpu() {
        eprintln!("skipped: no GPU adapter");
        return;
    }
    let dir = scratch("bench");
    let json = dir.join("ar.json");
    let res = mobivis(&[
        "bench",
        "ar",
        "--size",
        "64x48",
        "--frames",
        "1",
        "--rays",
        "4",
        "--capture-frames",
        "4",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(res.status.success(), "{}", stderr(&res));
    let doc = report(&json);
    let runs = doc["runs"].as_array().unwrap();
    let cup = runs.iter().find(|r| r["name"] == "mobivis/cup").expect("the cup always runs");
    assert_eq!(cup["triangles"], 25_600);
    assert!(cup["ms_p50"].as_f64().unwrap() > 0.0 && cup["bake_ao_s"].as_f64().unwrap() > 0.0);
    let capture = runs.iter().find(|r| r["name"] == "mobivis/capture").expect("the capture runs");
    assert!(capture["ms_per_frame"].as_f64().unwrap() > 0.0);
    if let Some(d) = common::data_dir_with("meshes") {
        // The binary names the folder it used: the tests' own.
        assert!(stderr(&res).contains(&format!("data: {}", d.display())), "{}", stderr(&res));
        for name in ["mobivis/teapot", "mobivis/dragon"] {
            assert!(runs.iter().any(|r| r["name"] == name), "{name} missing");
        }
    }
}
