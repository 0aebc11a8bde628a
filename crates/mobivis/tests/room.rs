//! `mobivis bake cubemap` and `mobivis render room`: the local cubemap
//! written and read back, its shadows against the ray-traced reference, and
//! bad input.

mod common;

use std::path::Path;

use common::{mobivis, scratch_in, stderr};

fn scratch(name: &str) -> std::path::PathBuf {
    scratch_in("room", name)
}

fn read_rgba(p: &Path) -> image::RgbaImage {
    image::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).to_rgba8()
}

/// PSNR (dB) between two RGB images.
fn psnr(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    let mut se = 0f64;
    let mut n = 0f64;
    for (p, q) in a.pixels().zip(b.pixels()) {
        for c in 0..3 {
            let d = f64::from(p[c]) - f64::from(q[c]);
            se += d * d;
            n += 1.0;
        }
    }
    10.0 * (255.0f64 * 255.0 / (se / n).max(1e-12)).log10()
}

/// The baked folder holds the manifest's box and an RGBA16F cube with the
/// whole mip chain; the cubemap's shadows of the static room are close to
/// the ray-traced ones and far from no shadows at all.
#[test]
fn bake_cubemap_and_render_room_against_the_reference() {
    let dir = scratch("bake");
    let cube = dir.join("cube");
    let o = mobivis(&["bake", "cubemap", "room", "--size", "64", "-o", cube.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cube.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["size"], 64);
    assert_eq!(m["mips"], 7);
    assert_eq!(m["bbox"]["min"], serde_json::json!([-4.0, 0.0, -4.0]));
    let (colour, alpha) = mobivis_io::read_ktx2_cubemap_rgba(&cube.join("cubemap.ktx2")).unwrap();
    assert_eq!((colour.size(), alpha.mip_count()), (64, 7));
    // Seen from the room's centre, up is the ceiling (opaque), −Z through the
    // left window (open).
    assert!(alpha.sample(0, glam::Vec3::Y)[0] > 0.99);
    let window = glam::Vec3::new(-1.6, 0.2, -4.0).normalize();
    assert!(alpha.sample(0, window)[0] < 0.01, "{:?}", alpha.sample(0, window));
    let render = |name: &str, extra: &[&str]| {
        let out = dir.join(format!("{name}.png"));
        let mut args = vec!["render", "room", "--static-only", "--size", "96x60", "-o", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = mobivis(&args);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        read_rgba(&out)
    };
    let cubemap = render("cubemap", &["--shadows", "cubemap", "--cpu", "--cubemap", cube.to_str().unwrap()]);
    let traced = render("traced", &["--shadows", "raytraced", "--rays", "64"]);
    // No shadows at all: a light inside the room, no occluder between it and the floor.
    let unshadowed =
        render("unshadowed", &["--shadows", "cubemap", "--cpu", "--light", "0,2.9,0", "--light-radius", "0.05"]);
    let (good, bad) = (psnr(&cubemap, &traced), psnr(&unshadowed, &traced));
    eprintln!("cubemap vs ray-traced {good:.1} dB; unshadowed vs ray-traced {bad:.1} dB");
    assert!(good > 30.0 && good > bad + 10.0, "cubemap {good:.1} dB, unshadowed {bad:.1} dB");
    // The GPU's render (deferred, GGX specular on top of the same diffuse
    // light) against the CPU twin's, on the floor (the lower 40 % of rows;
    // the windows show the environment on the GPU, a sky on the CPU).
    if mobivis_gpu::test_gpu().is_none() {
        return;
    }
    let gpu = render("gpu", &["--shadows", "cubemap", "--cubemap", cube.to_str().unwrap()]);
    let floor = |img: &image::RgbaImage| image::imageops::crop_imm(img, 0, 36, 96, 24).to_image();
    let (on_floor, off) = (psnr(&floor(&gpu), &floor(&cubemap)), psnr(&floor(&unshadowed), &floor(&cubemap)));
    eprintln!("GPU vs CPU twin on the floor {on_floor:.1} dB (unshadowed {off:.1} dB)");
    assert!(on_floor > 25.0 && on_floor > off + 8.0, "GPU {on_floor:.1} dB, unshadowed {off:.1} dB");
}

#[test]
fn bad_input_exits_2_with_one_line_and_no_output() {
    let dir = scratch("bad");
    let out = dir.join("x");
    let png = dir.join("x.png");
    for args in [
        vec!["bake", "cubemap", "--at", "9,1,0", "-o", out.to_str().unwrap()],
        vec!["bake", "cubemap", "--size", "3", "-o", out.to_str().unwrap()],
        vec!["bake", "cubemap", "--bbox", "1,1,1,0,2,2", "-o", out.to_str().unwrap()],
        vec!["bake", "cubemap", "missing.glb", "-o", out.to_str().unwrap()],
        vec!["render", "room", "--shadows", "soft", "-o", png.to_str().unwrap()],
        vec!["render", "room", "--shadows", "pcf", "--shadow-map-size", "3", "-o", png.to_str().unwrap()],
        vec!["render", "room", "--shadows", "pcss", "--cpu", "-o", png.to_str().unwrap()],
        vec!["render", "room", "--shadows", "pcf", "--light", "0,1.5,0", "-o", png.to_str().unwrap()],
        vec!["render", "room", "--shadows", "pcf", "--reflections", "-o", png.to_str().unwrap()],
        vec!["render", "room", "--floor-roughness", "2", "-o", png.to_str().unwrap()],
        vec!["bench", "shadows", "missing.glb", "--json", png.to_str().unwrap()],
        vec!["bench", "shadows", "--frames", "0", "--json", png.to_str().unwrap()],
        vec!["render", "room", "--light-radius=-1", "-o", png.to_str().unwrap()],
        vec!["render", "room", "--cubemap", "/nonexistent", "-o", png.to_str().unwrap()],
    ] {
        let o = mobivis(&args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        assert!(!out.exists() && !png.exists(), "{args:?} left output");
    }
}

/// `bench shadows` on the built-in gallery and on the same gallery as a
/// glTF file (its `dynamic…` meshes move): the same figures, every run of
/// the contract, and the techniques' errors ordered as they must be — the
/// hybrid beats the cubemap alone (which misses what moves), PCSS beats PCF
/// in the penumbra, and on the static scene the cubemap's penumbra is no
/// worse than PCF's.
#[test]
fn bench_shadows_on_the_gallery_and_its_gltf() {
    if mobivis_gpu::test_gpu().is_none() {
        return;
    }
    let dir = scratch("bench");
    let glb = dir.join("gallery.glb");
    let g = mobivis_data::synthetic::shadow_gallery();
    let mut scene = g.statics.clone();
    scene.meshes.extend(g.dynamics.iter().cloned());
    mobivis_io::write_glb(&glb, &scene).unwrap();
    let light = format!("--light={},{},{}", g.light.x, g.light.y, g.light.z);
    let radius = g.light_radius.to_string();
    let bench = |scene: &str, name: &str| -> serde_json::Value {
        let json = dir.join(format!("{name}.json"));
        let o = mobivis(&[
            "bench",
            "shadows",
            scene,
            &light,
            "--light-radius",
            &radius,
            "--frames",
            "2",
            "--warmup",
            "1",
            "--size",
            "160x100",
            "--psnr-size",
            "160x100",
            "--rays",
            "64",
            "--json",
            json.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{scene}: {}", stderr(&o));
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(out.contains("13 static + 2 moving meshes"), "{scene}: {out}");
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
    };
    let builtin = bench("gallery", "builtin");
    let file = bench(glb.to_str().unwrap(), "file");
    assert_eq!(builtin["bench"], "shadows");
    let run = |doc: &serde_json::Value, name: &str, key: &str| -> f64 {
        let r =
            doc["runs"].as_array().unwrap().iter().find(|r| r["name"] == name).unwrap_or_else(|| panic!("no {name}"));
        r[key].as_f64().unwrap_or_else(|| panic!("{name}: no {key}"))
    };
    for name in ["mobivis/none", "mobivis/cubemap", "mobivis/pcf", "mobivis/pcss", "mobivis/hybrid"] {
        assert!(run(&builtin, name, "ms_p50") > 0.0);
        let (a, b) = (run(&builtin, name, "psnr_vs_reference"), run(&file, name, "psnr_vs_reference"));
        assert!((a - b).abs() < 0.05, "{name}: built-in {a:.2} dB, glTF {b:.2} dB");
    }
    assert!(run(&builtin, "mobivis/raytraced", "ms_p50") > 0.0);
    let p = |name: &str, key: &str| run(&builtin, name, key);
    eprintln!(
        "PSNR: none {:.1}, cubemap {:.1}, pcf {:.1}, pcss {:.1}, hybrid {:.1}; static penumbra: cubemap {:.1}, pcf {:.1}",
        p("mobivis/none", "psnr_vs_reference"),
        p("mobivis/cubemap", "psnr_vs_reference"),
        p("mobivis/pcf", "psnr_vs_reference"),
        p("mobivis/pcss", "psnr_vs_reference"),
        p("mobivis/hybrid", "psnr_vs_reference"),
        p("mobivis/cubemap", "psnr_static_penumbra"),
        p("mobivis/pcf", "psnr_static_penumbra")
    );
    assert!(p("mobivis/none", "psnr_vs_reference") + 10.0 < p("mobivis/pcf", "psnr_vs_reference"));
    assert!(p("mobivis/hybrid", "psnr_vs_reference") > p("mobivis/cubemap", "psnr_vs_reference") + 1.0);
    assert!(p("mobivis/pcss", "psnr_penumbra") > p("mobivis/pcf", "psnr_penumbra") + 3.0);
    assert!(p("mobivis/cubemap", "psnr_static_penumbra") > p("mobivis/pcf", "psnr_static_penumbra") - 1.0);
}
