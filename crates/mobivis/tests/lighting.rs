//! End-to-end tests of the binary's lighting commands: `bake env` and
//! `render env`, `render scene` / `bench scene`, `render ao` / `bench ao`.

mod common;

use std::path::{Path, PathBuf};

use common::{assert_bad_input, has_gpu, mobivis, read_png, stderr};

fn scratch(name: &str) -> PathBuf {
    common::scratch_in("lighting", name)
}

/// A flat (uncompressed) Radiance RGBE file of `w × h` pixels from `f(x, y)`.
fn rgbe_file(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> [f32; 3]) {
    let mut bytes = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n").into_bytes();
    for y in 0..h {
        for x in 0..w {
            let c = f(x, y);
            let m = c.iter().cloned().fold(0.0f32, f32::max);
            if m < 1e-32 {
                bytes.extend([0, 0, 0, 0]);
            } else {
                let e = m.log2().floor() as i32 + 1;
                let scale = 256.0 / 2f32.powi(e);
                bytes.extend([(c[0] * scale) as u8, (c[1] * scale) as u8, (c[2] * scale) as u8, (e + 128) as u8]);
            }
        }
    }
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn env_bake_is_deterministic_and_renders_its_check_image() {
    if !has_gpu() {
        return;
    }
    let dir = scratch("env");
    let hdr = dir.join("sky.hdr");
    rgbe_file(&hdr, 64, 32, |x, y| if y < 16 { [0.4 + x as f32 / 64.0, 0.6, 1.0] } else { [0.3, 0.2, 0.1] });
    let mut bytes = Vec::new();
    for (run, extra) in [("a", None), ("b", None), ("cpu", Some("--cpu"))] {
        let out = dir.join(format!("bake-{run}"));
        let mut args = vec![
            "bake",
            "env",
            hdr.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--size",
            "32",
            "--samples",
            "64",
            "--phong",
            "1,32",
            "--dfg-size",
            "16",
            "--sh-window",
        ];
        args.extend(extra);
        let o = mobivis(&args);
        assert!(o.status.success(), "{run}: {}", stderr(&o));
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
        assert_eq!(m["sh9"].as_array().map(|a| a.len()), Some(9));
        assert!(m["min_irradiance"]["windowed"].as_f64().unwrap() >= 0.0, "windowing must remove negative light");
        let files: Vec<&str> = m["outputs"].as_array().unwrap().iter().map(|o| o["file"].as_str().unwrap()).collect();
        for f in ["irradiance.ktx2", "ggx.ktx2", "dfg.ktx2", "phong_1.ktx2", "phong_32.ktx2"] {
            assert!(files.contains(&f) && out.join(f).exists(), "{run}: {f} missing");
        }
        if run != "cpu" {
            let all: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(out.join(f)).unwrap()).collect();
            bytes.push((all, std::fs::read(out.join("manifest.json")).unwrap()));
        }
        // The GPU and CPU bakes agree on the prefiltered mips.
        if run == "cpu" {
            let g = mobivis_io::read_ktx2_cubemap(&dir.join("bake-a/ggx.ktx2")).unwrap();
            let c = mobivis_io::read_ktx2_cubemap(&out.join("ggx.ktx2")).unwrap();
            for mip in 0..g.mip_count() {
                let (mut num, mut den) = (0.0f64, 0.0f64);
                for face in mobivis_data::Face::ALL {
                    for (a, b) in g.face(mip, face).iter().zip(c.face(mip, face)) {
                        for k in 0..3 {
                            num += (a[k] - b[k]) as f64 * (a[k] - b[k]) as f64;
                            den += (b[k] as f64).powi(2);
                        }
                    }
                }
                let e = (num / den).sqrt();
                assert!(e < 0.02, "GGX mip {mip}: GPU vs CPU bake differ by {:.2} %", e * 100.0);
            }
        }
    }
    assert!(bytes[0] == bytes[1], "two GPU bakes of the same input and options must be identical");
    let png = dir.join("spheres.png");
    let o = mobivis(&[
        "render",
        "env",
        dir.join("bake-a").to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
        "--width",
        "120",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = read_png(&png);
    assert_eq!(img.dimensions(), (120, 60), "6 columns of 20 px, 3 rows");
}

#[test]
fn env_bad_input_exits_2_and_leaves_no_output() {
    let dir = scratch("envbad");
    let out = dir.join("out");
    let trunc = dir.join("trunc.hdr");
    rgbe_file(&trunc, 16, 8, |_, _| [1.0, 1.0, 1.0]);
    let b = std::fs::read(&trunc).unwrap();
    std::fs::write(&trunc, &b[..b.len() - 100]).unwrap();
    let square = dir.join("square.hdr");
    rgbe_file(&square, 16, 16, |_, _| [1.0, 1.0, 1.0]);
    let garbage = dir.join("garbage.exr");
    std::fs::write(&garbage, b"not an exr at all, just bytes").unwrap();
    let o_str = out.to_str().unwrap();
    let png = dir.join("x.png");
    let cases: Vec<Vec<&str>> = vec![
        vec!["bake", "env", trunc.to_str().unwrap(), "-o", o_str, "--cpu"],
        vec!["bake", "env", square.to_str().unwrap(), "-o", o_str, "--layout", "equirect", "--cpu"],
        vec!["bake", "env", garbage.to_str().unwrap(), "-o", o_str, "--cpu"],
        vec!["bake", "env", "/nonexistent.hdr", "-o", o_str, "--cpu"],
        vec!["bake", "env", square.to_str().unwrap(), "-o", o_str, "--size", "100", "--cpu"],
        vec!["render", "env", dir.to_str().unwrap(), "-o", png.to_str().unwrap()],
    ];
    for args in cases {
        assert_bad_input(&args, &out);
    }
}

/// The decoder of `mobivis-bake`, for reading BC6H cubes back in tests.
struct Bc6hDecoder;

impl mobivis_io::BlockCodec for Bc6hDecoder {
    fn format(&self) -> mobivis_io::Ktx2Format {
        mobivis_io::Ktx2Format::Bc6hUfloat
    }
    fn encode(&self, texels: &[[f32; 3]], width: u32, height: u32) -> Vec<u8> {
        mobivis_bake::compress::encode_bc6h(texels, width, height, Default::default())
    }
    fn decode(&self, blocks: &[u8], width: u32, height: u32) -> Result<Vec<[f32; 3]>, String> {
        mobivis_bake::compress::decode_bc6h(blocks, width, height)
    }
}

/// `--format bc6h` writes BC6H cubes (1 byte per texel) whose decoded mips
/// stay within BC6H's error of the RGBA16F bake of the same input, and
/// `render env` reads them.
#[test]
fn env_bake_writes_bc6h_on_request() {
    let dir = scratch("envbc6h");
    let hdr = dir.join("sky.hdr");
    rgbe_file(&hdr, 128, 64, |x, y| {
        if y < 32 { [0.4 + x as f32 / 64.0, 0.6 + y as f32 / 64.0, 1.0] } else { [0.3, 0.2 + x as f32 / 256.0, 0.1] }
    });
    let mut cubes = Vec::new();
    for format in ["rgba16f", "bc6h"] {
        let out = dir.join(format);
        let o = mobivis(&[
            "bake",
            "env",
            hdr.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--size",
            "32",
            "--samples",
            "32",
            "--dfg-size",
            "16",
            "--phong",
            "8",
            "--cpu",
            "--format",
            format,
        ]);
        assert!(o.status.success(), "{format}: {}", stderr(&o));
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
        let ggx = m["outputs"].as_array().unwrap().iter().find(|o| o["brdf"] == "ggx").unwrap().clone();
        assert_eq!(ggx["format"], format);
        cubes.push(mobivis_io::read_ktx2_cubemap_with(&out.join("ggx.ktx2"), Some(&Bc6hDecoder)).unwrap());
    }
    // 32² × 6 faces at 1 byte per texel plus its mips, against 8 bytes per texel.
    let (a, b) = (
        std::fs::metadata(dir.join("rgba16f/ggx.ktx2")).unwrap(),
        std::fs::metadata(dir.join("bc6h/ggx.ktx2")).unwrap(),
    );
    assert!(b.len() * 6 < a.len(), "BC6H {} bytes vs RGBA16F {}", b.len(), a.len());
    for mip in 0..cubes[0].mip_count() {
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for face in mobivis_data::Face::ALL {
            for (x, y) in cubes[0].face(mip, face).iter().zip(cubes[1].face(mip, face)) {
                for k in 0..3 {
                    num += ((x[k] - y[k]) as f64).powi(2);
                    den += (x[k] as f64).powi(2);
                }
            }
        }
        let e = (num / den).sqrt();
        println!("GGX mip {mip}: BC6H vs RGBA16F relative RMSE {:.3} %", e * 100.0);
        // One 4×4 block holds two endpoints and 16 steps on the line between
        // them: 2 % where a block covers a small patch of a face; a mip of
        // side ≤ 4 puts a whole face (non-collinear colours) in one block: 5 %.
        let tol = if cubes[0].level_size(mip) <= 4 { 0.05 } else { 0.02 };
        assert!(e < tol, "GGX mip {mip}: BC6H off by {:.2} %", e * 100.0);
    }
    let png = dir.join("spheres.png");
    let o =
        mobivis(&["render", "env", dir.join("bc6h").to_str().unwrap(), "-o", png.to_str().unwrap(), "--width", "120"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn scene_bad_input_exits_2_with_one_line_and_no_output() {
    let dir = scratch("scenebad");
    let png = dir.join("out.png");
    let ply = dir.join("cut.ply");
    let mut body = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n".to_vec();
    body.extend([0u8; 20]);
    std::fs::write(&ply, &body).unwrap();
    let notenv = dir.join("notenv");
    std::fs::create_dir_all(&notenv).unwrap();
    let p = png.to_str().unwrap();
    let jpg = dir.join("out.jpg");
    let cases: Vec<Vec<&str>> = vec![
        vec!["render", "scene", "/nonexistent/model.glb", "-o", p],
        vec!["render", "scene", "spheres", "-o", p],
        vec!["render", "scene", ply.to_str().unwrap(), "-o", p],
        vec!["render", "scene", "builtin:spheres", "--layout", "thin", "-o", p],
        vec!["render", "scene", "builtin:spheres", "--normals", "xyz", "-o", p],
        vec!["render", "scene", "builtin:spheres", "--camera", "10", "-o", p],
        vec!["render", "scene", "builtin:spheres", "--camera", "0,120,1", "-o", p],
        vec!["render", "scene", "builtin:spheres", "--tonemap", "filmic", "-o", p],
        vec!["render", "scene", "builtin:spheres", "--size", "0x10", "-o", p],
        vec!["render", "scene", "builtin:spheres", "--env", notenv.to_str().unwrap(), "-o", p],
        vec!["render", "scene", "builtin:spheres", "-o", jpg.to_str().unwrap()],
        vec!["bench", "scene", "builtin:spheres", "--frames", "0"],
    ];
    for args in cases {
        assert_bad_input(&args, &png);
    }
}

/// `render scene` along the deferred path (every layout) and the forward
/// path: the images agree within 40 dB, and are not empty.
#[test]
fn render_scene_deferred_agrees_with_forward() {
    if !has_gpu() {
        return;
    }
    let dir = scratch("scene");
    let forward = dir.join("forward.png");
    let o = mobivis(&[
        "render",
        "scene",
        "builtin:spheres",
        "--forward",
        "--size",
        "160x96",
        "-o",
        forward.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let reference = read_png(&forward);
    for layout in ["fat", "specular160", "metallic128"] {
        let out = dir.join(format!("{layout}.png"));
        let o = mobivis(&[
            "render",
            "scene",
            "builtin:spheres",
            "--layout",
            layout,
            "--normals",
            "rgb",
            "--size",
            "160x96",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{layout}: {}", stderr(&o));
        let img = read_png(&out);
        let psnr = mobivis_bake::metrics::psnr_rgb8(reference.as_raw(), img.as_raw());
        assert!(psnr >= 40.0, "{layout}: PSNR {psnr:.1} dB against forward");
    }
    let distinct: std::collections::HashSet<&[u8]> = reference.as_raw().chunks(4).collect();
    assert!(distinct.len() > 100, "the image has only {} colours", distinct.len());
}

/// `bench scene --json`: one run per variant with bytes read and written,
/// and the compact layouts move fewer bytes than `fat`.
#[test]
fn bench_scene_writes_the_bandwidth_json() {
    if !has_gpu() {
        return;
    }
    let dir = scratch("benchscene");
    let json = dir.join("scene.json");
    let o = mobivis(&[
        "bench",
        "scene",
        "builtin:spheres",
        "--size",
        "96x64",
        "--frames",
        "1",
        "--warmup",
        "0",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["bench"], "scene");
    let runs = doc["runs"].as_array().unwrap();
    let get = |name: &str, k: &str| -> u64 {
        runs.iter().find(|r| r["name"] == name).unwrap_or_else(|| panic!("{name} missing"))[k].as_u64().unwrap()
    };
    for name in ["mobivis/fat", "mobivis/metallic128", "mobivis/forward-lightmap"] {
        assert!(get(name, "bytes_written") > 0, "{name}");
    }
    assert!(get("mobivis/metallic128", "bytes_read") < get("mobivis/fat", "bytes_read"));
    assert!(get("mobivis/metallic128", "bytes_written") < get("mobivis/fat", "bytes_written"));
    // The transient variant needs the R32F linear depth (not renderable on wgpu's GL backend here).
    if runs.iter().any(|r| r["name"] == "mobivis/transient") {
        assert!(get("mobivis/transient", "bytes_written") < get("mobivis/metallic128", "bytes_written"));
    } else {
        assert!(stderr(&o).is_empty() || String::from_utf8_lossy(&o.stdout).contains("skipped"));
    }
}

#[test]
fn scene_lightmap_options_are_checked() {
    let dir = scratch("scenelm");
    let png = dir.join("out.png");
    for args in [
        vec!["render", "scene", "builtin:spheres", "--lightmaps", "bc9", "-o", png.to_str().unwrap()],
        vec![
            "render",
            "scene",
            "builtin:spheres",
            "--lightmaps",
            "rgbm",
            "--lightmap-size",
            "1",
            "-o",
            png.to_str().unwrap(),
        ],
    ] {
        if !has_gpu() {
            return;
        }
        assert_bad_input(&args, &png);
    }
}

#[test]
fn ao_bad_input_exits_2_with_one_line_and_no_output() {
    let dir = scratch("aobad");
    let png = dir.join("ao.png");
    let p = png.to_str().unwrap();
    let jpg = dir.join("ao.jpg");
    let json = dir.join("ao.json");
    let s = "builtin:spheres";
    let cases: Vec<Vec<&str>> = vec![
        vec!["render", "ao", "/nonexistent/model.glb", "-o", p],
        vec!["render", "ao", s, "--algo", "ssao", "-o", p],
        vec!["render", "ao", s, "--samples", "3", "-o", p],
        vec!["render", "ao", s, "--samples", "33", "-o", p],
        vec!["render", "ao", s, "--kernel", "halton", "-o", p],
        vec!["render", "ao", s, "--res", "eighth", "-o", p],
        vec!["render", "ao", s, "--blur", "gauss", "-o", p],
        vec!["render", "ao", s, "--blur-radius", "0", "-o", p],
        vec!["render", "ao", s, "--depth", "r8", "-o", p],
        vec!["render", "ao", s, "--normals", "xyz", "-o", p],
        vec!["render", "ao", s, "--reconstruct", "guess", "-o", p],
        vec!["render", "ao", s, "--preset", "fast", "-o", p],
        vec!["render", "ao", s, "--progressive", "5000", "-o", p],
        vec!["render", "ao", s, "--radius", "0", "-o", p],
        vec!["render", "ao", s, "--rays", "4", "--reference", "-o", p],
        vec!["render", "ao", s, "-o", jpg.to_str().unwrap()],
        vec!["bench", "ao", s, "--algos", "crytek,foo", "--json", json.to_str().unwrap()],
        vec!["bench", "ao", s, "--progressive", "1", "--json", json.to_str().unwrap()],
    ];
    for args in cases {
        assert_bad_input(&args, &png);
        assert!(!json.exists());
    }
}

/// The least PSNR of `render ao` against its reference on the built-in
/// spheres at 96×72 (see the test for the measured range).
const MIN_PSNR: f64 = 12.0;

#[test]
fn render_ao_is_close_to_its_ray_traced_reference() {
    let dir = scratch("aorender");
    let reference = dir.join("reference.png");
    let o = mobivis(&[
        "render",
        "ao",
        "builtin:spheres",
        "--reference",
        "--size",
        "96x72",
        "-o",
        reference.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = read_png(&reference);
    // The spheres darken the floor where they touch it.
    assert!(r.pixels().any(|p| p[0] < 128), "the reference shows contact occlusion");
    if !has_gpu() {
        return;
    }
    for algo in ["crytek", "alchemy", "hbao", "sc2", "gtao"] {
        for preset in ["naive", "optimized", "progressive"] {
            let out = dir.join(format!("{algo}-{preset}.png"));
            let o = mobivis(&[
                "render",
                "ao",
                "builtin:spheres",
                "--algo",
                algo,
                "--preset",
                preset,
                "--size",
                "96x72",
                "--compare",
                "-o",
                out.to_str().unwrap(),
            ]);
            assert!(o.status.success(), "{algo} {preset}: {}", stderr(&o));
            assert_eq!(read_png(&out).dimensions(), (96, 72));
            let text = String::from_utf8_lossy(&o.stdout);
            let psnr: f64 = text
                .split("PSNR ")
                .nth(1)
                .and_then(|t| t.split(' ').next())
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{algo} {preset}: no PSNR in {text}"));
            println!("{algo} {preset}: {psnr:.2} dB");
            assert!(psnr >= MIN_PSNR, "{algo} {preset}: {psnr:.1} dB against the reference");
        }
    }
}

#[test]
fn bench_ao_writes_every_run_with_time_and_error() {
    if !has_gpu() {
        return;
    }
    let dir = scratch("benchao");
    let json = dir.join("ao.json");
    let o = mobivis(&[
        "bench",
        "ao",
        "builtin:spheres",
        "--size",
        "64x48",
        "--frames",
        "1",
        "--warmup",
        "0",
        "--rays",
        "16",
        "--progressive",
        "2",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["bench"], "ao");
    let runs = doc["runs"].as_array().unwrap();
    for algo in ["crytek", "alchemy", "hbao", "sc2", "gtao"] {
        for variant in ["naive", "optimized", "progressive"] {
            let name = format!("{algo}/{variant}");
            let r = runs.iter().find(|r| r["name"] == name).unwrap_or_else(|| panic!("{name} missing"));
            assert!(r["ms_p50"].as_f64().is_some_and(|v| v > 0.0), "{name}");
            let psnr = r["psnr_vs_reference"].as_f64().unwrap();
            assert!((5.0..=99.0).contains(&psnr), "{name}: {psnr}");
        }
    }
    assert_eq!(doc["filters"].as_array().map(|f| f.len()), Some(5));
    // A coverage sweep: the camera distance that gives each coverage, and
    // the runs there, each with the coverage its reference measured.
    let o = mobivis(&[
        "bench",
        "ao",
        "builtin:spheres",
        "--size",
        "64x48",
        "--frames",
        "1",
        "--warmup",
        "0",
        "--rays",
        "16",
        "--algos",
        "gtao",
        "--coverage",
        "10,40",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for (pct, want) in [("10", 0.10), ("40", 0.40)] {
        let r = doc["runs"].as_array().unwrap().iter().find(|r| r["name"] == format!("gtao/optimized@{pct}%")).unwrap();
        let got = r["coverage"].as_f64().unwrap();
        // The GPU's count and the reference's rays agree to a few pixels of 3072.
        assert!((got - want).abs() < 0.02, "{pct} %: the runs there cover {got}");
    }
    assert!(mobivis(&["bench", "ao", "builtin:spheres", "--coverage", "0,120"]).status.code() == Some(2));
}
