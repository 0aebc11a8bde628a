//! End-to-end tests of the `mobivis` binary: exit codes, error lines, the
//! exact mode on real data, the demo, and GPU against `--cpu`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{mobivis, stderr};

fn scratch(name: &str) -> PathBuf {
    common::scratch_in("cli", name)
}

/// The real datasets, or `None` (skipped) — but under CI they must be there.
fn data_dir() -> Option<PathBuf> {
    common::data_dir_with("volumes")
}

fn has_gpu() -> bool {
    mobivis_gpu::test_gpu().is_some_and(|g| g.tier().has_3d_textures())
}

/// `args` must fail as bad input: exit code 2, one line on stderr, and no `output` left behind.
fn assert_bad_input(args: &[&str], output: &Path) {
    let res = mobivis(args);
    let e = stderr(&res);
    assert_eq!(res.status.code(), Some(2), "{args:?}: {e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
    assert!(!output.exists(), "{args:?}: no output after a failure");
}

#[test]
fn bad_files_exit_2_with_one_line_naming_the_file_and_no_output() {
    let dir = scratch("bad");
    let out = dir.join("out.png");
    let garbage: Vec<u8> = (0..3000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("garbage.nrrd", garbage.clone()),
        ("truncated.nrrd", b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 10 10 10\nencoding: raw\n\n1234".to_vec()),
        ("huge.nrrd", b"NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\n\n".to_vec()),
        ("zero.nrrd", b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 0 10 10\nencoding: raw\n\n".to_vec()),
        ("type.nrrd", b"NRRD0004\ntype: complex\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n\nx".to_vec()),
        ("garbage.nii", garbage.clone()),
        ("garbage.nii.gz", garbage.clone()),
        ("garbage.mhd", garbage.clone()),
        ("garbage.mha", garbage.clone()),
        ("garbage.vtk", garbage.clone()),
        ("garbage.vti", garbage.clone()),
        ("garbage.dcm", garbage.clone()),
        ("empty.nii", Vec::new()),
    ];
    for (name, bytes) in &cases {
        let f = dir.join(name);
        std::fs::write(&f, bytes).unwrap();
        let o = mobivis(&["render", "volume", f.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{name}: one line expected: {e}");
        assert!(e.contains(name), "{name}: the error must name the file: {e}");
        assert!(!out.exists(), "{name}: no output on failure");
    }
    // A DICOM folder with a damaged file is reported by that file's name.
    let series = dir.join("series");
    std::fs::create_dir_all(&series).unwrap();
    let mut dcm = vec![0u8; 128];
    dcm.extend_from_slice(b"DICM");
    dcm.extend_from_slice(&garbage[..200]);
    std::fs::write(series.join("slice_007.dcm"), dcm).unwrap();
    let o = mobivis(&["render", "volume", series.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("slice_007.dcm"), "{}", stderr(&o));
}

/// The binary and the tests find the datasets by one rule: run from a
/// crate's folder (as `cargo test` runs it) with `MOBIVIS_DATA` unset, the
/// binary names the folder the library's rule gives for that folder, and a
/// `MOBIVIS_DATA` that is not a folder is refused, never silently skipped.
#[test]
fn the_binary_finds_the_datasets_by_the_tests_rule() {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(env!("CARGO_BIN_EXE_mobivis"))
        .arg("info")
        .env_remove("MOBIVIS_DATA")
        .current_dir(here)
        .output()
        .unwrap();
    let first = String::from_utf8_lossy(&out.stdout).lines().next().unwrap_or_default().to_string();
    let want = match mobivis_io::data_root_from(None, here) {
        Ok(r) => format!("datasets          {r}"),
        Err(e) => format!("datasets          none: {e}"),
    };
    assert_eq!(first, want);
    if let Some(d) = data_dir() {
        // The tests' folder (MOBIVIS_DATA under CI) is the one the binary uses.
        let out = Command::new(env!("CARGO_BIN_EXE_mobivis")).arg("info").env("MOBIVIS_DATA", &d).output().unwrap();
        let first = String::from_utf8_lossy(&out.stdout).lines().next().unwrap_or_default().to_string();
        assert_eq!(first, format!("datasets          {} (from MOBIVIS_DATA)", d.display()));
    }
    let wrong = scratch("no-such-datasets");
    let res = Command::new(env!("CARGO_BIN_EXE_mobivis"))
        .args(["bench", "volume", "--frames", "1"])
        .env("MOBIVIS_DATA", wrong.join("missing"))
        .output()
        .unwrap();
    let e = stderr(&res);
    assert_eq!(res.status.code(), Some(2), "{e}");
    assert!(e.contains("MOBIVIS_DATA=") && e.contains("not a folder"), "{e}");
}

/// `bake env` gives the same SH9 at every `--size`: the manifest's
/// coefficients at 16, 64 and 512 against the source's own projection (the
/// library's, itself checked against a sub-pixel integration). Before, SH9
/// came from the cube of that size: 4.5 % (16), 3.1 % (64), 0.5 % (512) of
/// band 0 off on this map.
#[test]
fn bake_env_sh9_does_not_depend_on_the_size() {
    let dir = scratch("bake-env-sizes");
    let img = mobivis_data::synthetic::suns_panorama();
    let src = dir.join("suns.exr");
    mobivis_io::write_exr_rgb(&src, &img).unwrap();
    let want = mobivis_bake::env::project_sh9_equirect(&img);
    for size in ["16", "64", "512"] {
        let out = dir.join(format!("env-{size}"));
        let res = mobivis(&[
            "bake",
            "env",
            src.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--size",
            size,
            "--cpu",
            "--no-ggx",
        ]);
        assert!(res.status.success(), "{}", stderr(&res));
        let m: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
        let sh = m["sh9"].as_array().unwrap();
        let mut worst = 0.0f64;
        for (i, c) in sh.iter().enumerate() {
            for k in 0..3 {
                let got = c[k].as_f64().unwrap();
                worst = worst.max((got - want.coeffs[i][k] as f64).abs() / want.coeffs[0][k] as f64);
            }
        }
        // Measured 0 (the same f32 values; the EXR holds f32).
        assert!(worst < 1e-5, "--size {size}: SH9 off by {:.4} % of band 0", worst * 100.0);
    }
}

#[test]
fn bad_options_exit_2() {
    let dir = scratch("opts");
    let raw = dir.join("v.raw");
    std::fs::write(&raw, vec![1u8; 64]).unwrap();
    let r = raw.to_str().unwrap();
    let out = dir.join("o.png");
    let o = out.to_str().unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["render", "volume", "/nonexistent/file.nrrd", "-o", o],
        vec!["render", "volume", r, "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,4", "--raw-type", "u64", "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,5", "--raw-type", "u8", "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,4", "--raw-type", "u8", "--size", "0x9", "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,4", "--raw-type", "u8", "--path", "slices", "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,4", "--raw-type", "u8", "--window", "5,1", "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,4", "--raw-type", "u8", "--preset", "nope", "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,4", "--raw-type", "u8", "--mode", "nope", "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,4", "--raw-type", "u8", "--view", "+w", "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,4", "--raw-type", "u8", "--tf", r, "-o", o],
        vec!["render", "volume", r, "--raw-dims", "4,4,4", "--raw-type", "u8", "-o", "x.jpg"],
    ];
    for args in cases {
        let res = mobivis(&args);
        assert_eq!(res.status.code(), Some(2), "{args:?}: {}", stderr(&res));
        assert!(!out.exists());
    }
}

#[test]
fn serve_refuses_bad_options_before_listening() {
    let dir = scratch("serve");
    let d = dir.to_str().unwrap();
    let file = dir.join("f.txt");
    std::fs::write(&file, "x").unwrap();
    let cases: Vec<Vec<&str>> = vec![
        vec!["serve", "--data", d, "--bind", "localhost"],
        vec!["serve", "--data", d, "--bind", "127.0.0.1:99999"],
        vec!["serve", "--data", d, "--token", "short"],
        vec!["serve", "--data", d, "--token", "has spaces in it, sixteen+"],
        vec!["serve", "--data", d, "--max-sessions", "0"],
        vec!["serve", "--data", d, "--idle-timeout", "0"],
        vec!["serve", "--data", "/nonexistent/folder"],
        vec!["serve", "--data", file.to_str().unwrap()],
        vec!["serve", "--data", d, "--dataset", "../etc"],
        vec!["serve", "--data", d, "--dataset", "missing"],
        vec!["bench", "remote", "--data", d, "--size", "8x8"],
        vec!["bench", "remote", "--data", d, "--drag-s", "0"],
    ];
    for args in cases {
        let res = mobivis(&args);
        let e = stderr(&res);
        assert_eq!(res.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: one line: {e}");
    }
}

fn read_png(p: &Path) -> image::RgbaImage {
    image::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).to_rgba8()
}

/// Exact-mode MIP through the CLI (texture `path`) against the maximum
/// projection computed directly from the voxels: RMS ≤ 1/255 of the window.
fn check_exact_mip(file: &Path, view: &str, path: &str, extra: &[&str]) {
    let dir = scratch("exact");
    let out = dir.join("mip.png");
    let args = [
        "render",
        "volume",
        file.to_str().unwrap(),
        "--mode",
        "mip",
        "--ortho",
        "--view",
        view,
        "--path",
        path,
        "-o",
        out.to_str().unwrap(),
    ];
    let o = mobivis(&[&args[..], extra].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("path: {path}")), "the CLI says which path");
    let img = read_png(&out);
    let vol = mobivis_io::read_volume(file, &Default::default()).unwrap();
    let d = vol.dims();
    let (lo, hi) = vol.range();
    let v: mobivis_data::ViewAxis = view.parse().unwrap();
    let (ca, ra) = v.image_axes();
    let (_, up, right) = v.basis();
    assert_eq!((img.width(), img.height()), (d[ca], d[ra]), "exact mode: one pixel per voxel");
    let mut sq = 0.0f64;
    for py in 0..d[ra] {
        for px in 0..d[ca] {
            let mut idx = [0i64; 3];
            idx[ca] = if right[ca] > 0.0 { px as i64 } else { (d[ca] - 1 - px) as i64 };
            idx[ra] = if up[ra] > 0.0 { (d[ra] - 1 - py) as i64 } else { py as i64 };
            let mut m = f32::NEG_INFINITY;
            for k in 0..d[v.axis()] as i64 {
                idx[v.axis()] = k;
                m = m.max(vol.voxel(idx[0], idx[1], idx[2]));
            }
            let want = ((m - lo) / (hi - lo) * 255.0) as f64;
            let e = img.get_pixel(px, py)[0] as f64 - want;
            sq += e * e;
        }
    }
    let rms = (sq / (d[ca] * d[ra]) as f64).sqrt();
    eprintln!("{} {view} {path} {extra:?}: exact MIP RMS {rms:.3} (of 255)", file.display());
    assert!(rms <= 1.0, "{} {path}: RMS {rms:.3} > 1/255 of the window", file.display());
}

#[test]
fn exact_mip_of_real_volumes_equals_voxel_maximum() {
    let Some(data) = data_dir() else { return };
    if !has_gpu() {
        return;
    }
    for path in ["3d", "mosaic"] {
        check_exact_mip(&data.join("volumes/cranium_ct.nhdr"), "+z", path, &[]);
        check_exact_mip(&data.join("volumes/ch2.nii.gz"), "-x", path, &[]);
        check_exact_mip(&data.join("volumes/heart.vtk"), "+y", path, &[]);
    }
    // Four slices per RGBA tile (the CT quantized to 8 bits: half a level of its window at most).
    check_exact_mip(&data.join("volumes/cranium_ct.nhdr"), "+z", "mosaic", &["--pack-slices"]);
    check_exact_mip(&data.join("volumes/ch2.nii.gz"), "-x", "mosaic", &["--pack-slices"]);
    // The slice renderers: 2D stacks and view-aligned planes on voxel centres.
    for path in ["slices2d", "slices3d"] {
        check_exact_mip(&data.join("volumes/cranium_ct.nhdr"), "+z", path, &[]);
        check_exact_mip(&data.join("volumes/ch2.nii.gz"), "-x", path, &[]);
    }
}

#[test]
fn gpu_and_cpu_paths_of_the_cli_agree() {
    if !has_gpu() {
        return;
    }
    // A 24³ u8 volume: a ramp along x times a ball.
    let dir = scratch("twins");
    let n = 24usize;
    let mut bytes = Vec::with_capacity(n * n * n);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let r = ((x as f32 - 11.5).powi(2) + (y as f32 - 11.5).powi(2) + (z as f32 - 11.5).powi(2)).sqrt();
                bytes.push(if r < 10.0 { (40 + x * 8) as u8 } else { 0 });
            }
        }
    }
    let raw = dir.join("ball.raw");
    std::fs::write(&raw, &bytes).unwrap();
    for mode in ["composite", "mip", "iso"] {
        let g = dir.join(format!("{mode}-gpu.png"));
        let c = dir.join(format!("{mode}-cpu.png"));
        let common = [
            "render",
            "volume",
            raw.to_str().unwrap(),
            "--raw-dims",
            "24,24,24",
            "--raw-type",
            "u8",
            "--raw-spacing",
            "1,1,2",
            "--mode",
            mode,
            "--size",
            "64x48",
            "--iso",
            "20",
        ];
        for (out, extra) in [(&g, None), (&c, Some("--cpu"))] {
            let mut args: Vec<&str> = common.to_vec();
            args.extend(["-o", out.to_str().unwrap()]);
            args.extend(extra);
            let o = mobivis(&args);
            assert!(o.status.success(), "{mode}: {}", stderr(&o));
        }
        let (a, b) = (read_png(&g), read_png(&c));
        assert_eq!(a.dimensions(), (64, 48));
        let psnr = mobivis_bake::metrics::psnr_rgb8(a.as_raw(), b.as_raw());
        assert!(psnr >= 35.0, "{mode}: GPU vs CPU PSNR {psnr:.1}");
        let lit = a.pixels().filter(|p| p[0] > 0).count();
        assert!(lit > 64 * 48 / 8, "{mode}: the ball must cover the image centre ({lit} lit pixels)");
    }
}

#[test]
fn demo_renders_every_mode_of_both_datasets() {
    if !has_gpu() {
        return;
    }
    let dir = scratch("demo");
    let o = mobivis(&["demo", "--out", dir.to_str().unwrap(), "--size", "48x40"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    for ds in ["shepp-logan", "marschner-lobb"] {
        for mode in ["composite", "mip", "minip", "average", "iso"] {
            let p = dir.join(format!("{ds}-{mode}.png"));
            let img = read_png(&p);
            assert_eq!(img.dimensions(), (48, 40));
            assert!(table.contains(&format!("{ds}-{mode}.png")), "the table lists {ds} {mode}");
        }
        // The volume is in view: the centre of the MIP is lit.
        let mip = read_png(&dir.join(format!("{ds}-mip.png")));
        assert!(mip.get_pixel(24, 20)[0] > 50, "{ds}: MIP centre is dark");
    }
    // Every image the demo writes shows something: at least 1 % of its
    // pixels differ from its most common colour (MinIP of the head phantom
    // was one black frame while its minimum met the background).
    let mut pngs = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "png") {
            continue;
        }
        let img = read_png(&p);
        let mut counts = std::collections::HashMap::new();
        for px in img.pixels() {
            *counts.entry(px.0).or_insert(0usize) += 1;
        }
        let most = counts.values().copied().max().unwrap_or(0);
        let n = img.pixels().len();
        let other = n - most;
        assert!(other * 100 >= n, "{}: {other} of {n} pixels differ from its main colour", p.display());
        pngs += 1;
    }
    assert!(pngs >= 20, "the demo wrote {pngs} images");
    // The AO showcase: the reference and every algorithm, each with its error.
    for name in ["reference", "crytek", "alchemy", "hbao", "sc2", "gtao"] {
        let img = read_png(&dir.join(format!("ao-spheres-{name}.png")));
        assert!(img.pixels().any(|p| p[0] < 200), "ao-spheres-{name}.png shows occlusion");
        assert!(table.contains(&format!("ao-spheres-{name}.png")), "the table lists AO {name}");
    }
    // The AR showcase: the composite is the photograph away from the cup
    // (the wall up left, the far corner of the floor), and not on the cup.
    let photo = read_png(&dir.join("ar-room-photo.png"));
    let ar = read_png(&dir.join("ar-room.png"));
    assert_eq!(photo.dimensions(), ar.dimensions());
    let diff = |x: u32, y: u32| (0..3).map(|c| photo.get_pixel(x, y)[c].abs_diff(ar.get_pixel(x, y)[c])).max().unwrap();
    for (x, y) in [(40, 120), (600, 120), (40, 460)] {
        assert!(diff(x, y) <= 1, "ar-room.png differs from the photograph at ({x}, {y}), far from the cup");
    }
    let cup = (330..390).flat_map(|x| (320..400).map(move |y| (x, y))).filter(|&(x, y)| diff(x, y) > 8).count();
    assert!(cup > 60 * 80 / 2, "the cup covers only {cup} pixels of its box in ar-room.png");
    // The capture behind it aligned the scan: the line reports IMU → aligned orientation error.
    let line = table.lines().find(|l| l.contains("ar-room.png")).expect("the table lists the AR composite");
    let degrees: Vec<f32> = line
        .split("orientation ")
        .nth(1)
        .and_then(|s| s.split(',').next())
        .map(|s| s.split('→').filter_map(|d| d.trim().trim_end_matches('°').parse().ok()).collect())
        .unwrap_or_default();
    assert!(degrees.len() == 2 && degrees[1] < 0.5 * degrees[0], "no alignment in: {line}");
    // The room's soft shadows by every technique: each shows the sunlit
    // patch and the shade around it, and the hybrid (which shadows the
    // ball) is closer to the ray-traced image than the cubemap alone.
    let mut imgs = std::collections::HashMap::new();
    for t in ["cubemap", "pcf", "pcss", "hybrid", "raytraced"] {
        let name = format!("room-{t}.png");
        let img = read_png(&dir.join(&name));
        let lum: Vec<u8> = img.pixels().map(|p| p[1]).collect();
        let (lo, hi) = (lum.iter().min().unwrap(), lum.iter().max().unwrap());
        assert!(img.dimensions() == (320, 200) && hi - lo > 100, "{name}: {lo}…{hi}");
        assert!(table.contains(&name), "the table lists {name}");
        imgs.insert(t, img);
    }
    // The floor (the lower 40 % of rows; the windows show the environment
    // on the GPU, a sky on the CPU).
    let floor_rmse = |t: &str| {
        let (a, b) = (&imgs[t], &imgs["raytraced"]);
        let (mut se, mut n) = (0f64, 0f64);
        for y in 120..200 {
            for x in 0..320 {
                let d = f64::from(a.get_pixel(x, y)[1]) - f64::from(b.get_pixel(x, y)[1]);
                se += d * d;
                n += 1.0;
            }
        }
        (se / n).sqrt()
    };
    let (hybrid, cubemap) = (floor_rmse("hybrid"), floor_rmse("cubemap"));
    assert!(hybrid < cubemap, "floor RMSE against the ray-traced room: hybrid {hybrid:.1}, cubemap {cubemap:.1}");
    // Local-corrected reflections: the polished floor shows the lit walls
    // and windows, so it differs from the matte hybrid's (same shadows).
    let shiny = read_png(&dir.join("room-reflections.png"));
    assert!(table.contains("room-reflections.png"), "the table lists room-reflections.png");
    let changed = (120..200)
        .flat_map(|y| (0..320).map(move |x| (x, y)))
        .filter(|&(x, y)| shiny.get_pixel(x, y)[1].abs_diff(imgs["hybrid"].get_pixel(x, y)[1]) > 8)
        .count();
    assert!(changed > 320 * 80 / 10, "reflections change only {changed} floor pixels");
    let glb = std::fs::read(dir.join("gallery.glb")).expect("the demo writes gallery.glb");
    assert!(glb.starts_with(b"glTF") && table.contains("gallery.glb"), "gallery.glb is a listed GLB");
}

#[test]
fn no_adapter_tells_the_user_what_to_install() {
    // No D3D12 on Linux: the demo finds no adapter and must say what to do.
    if !cfg!(target_os = "linux") {
        return;
    }
    let o = Command::new(env!("CARGO_BIN_EXE_mobivis"))
        .args(["demo", "--out", "/nonexistent/x"])
        .env("MOBIVIS_BACKEND", "dx12")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("apt-get install mesa-vulkan-drivers"), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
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

#[test]
fn bench_volume_compares_the_paths() {
    if !has_gpu() {
        return;
    }
    let dir = scratch("benchpaths");
    let json = dir.join("volume.json");
    let o = mobivis(&[
        "bench",
        "volume",
        "--size",
        "64x64",
        "--frames",
        "2",
        "--warmup",
        "1",
        "--compare-paths",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = doc["runs"].as_array().unwrap();
    let find = |prefix: &str| {
        runs.iter()
            .find(|r| r["name"].as_str().is_some_and(|n| n.starts_with(prefix)))
            .unwrap_or_else(|| panic!("no {prefix}* run in {runs:?}"))
    };
    for prefix in ["mobivis/3d/", "mobivis/mosaic/"] {
        let r = find(prefix);
        assert!(r["gpu_bytes"].as_u64().is_some_and(|b| b > 0), "{prefix}");
        assert!(r["ms_p50"].as_f64().is_some_and(|v| v > 0.0), "{prefix}");
        assert!(r["psnr_vs_reference"].as_f64().is_some_and(|v| v >= 35.0), "{prefix}: {}", r["psnr_vs_reference"]);
    }
    let m = find("mobivis/mosaic/");
    assert!(m["psnr_vs_3d"].as_f64().is_some_and(|v| v >= 40.0), "mosaic vs 3d: {}", m["psnr_vs_3d"]);
}

/// A raw u8 fixture of `d` voxels: a bright ball in a ramp.
fn raw_fixture(path: &Path, d: [u32; 3]) {
    let mut v = Vec::with_capacity((d[0] * d[1] * d[2]) as usize);
    for z in 0..d[2] {
        for y in 0..d[1] {
            for x in 0..d[0] {
                let c = |i: u32, n: u32| (i as f32 + 0.5) / n as f32 - 0.5;
                let r = (c(x, d[0]).powi(2) + c(y, d[1]).powi(2) + c(z, d[2]).powi(2)).sqrt();
                v.push(if r < 0.3 { 200 + (x % 7) as u8 * 8 } else { (x * 3 + y + z) as u8 % 90 });
            }
        }
    }
    std::fs::write(path, v).unwrap();
}

#[test]
fn baked_volumes_render_like_their_source_and_corruption_is_a_clear_error() {
    if !has_gpu() {
        return;
    }
    let dir = scratch("mvol");
    let raw = dir.join("ball.raw");
    raw_fixture(&raw, [40, 36, 30]);
    let rawargs = ["--raw-dims", "40,36,30", "--raw-type", "u8"];
    let r = |extra: &[&str]| {
        let mut a = vec!["render", "volume"];
        a.extend_from_slice(extra);
        mobivis(&a)
    };
    let exact = ["--mode", "mip", "--ortho", "--view", "+z"];
    // Uncompressed for this adapter: the exact MIP of the asset is the source's.
    let plain = dir.join("plain.mvol");
    let o = mobivis(
        &[
            &["bake", "volume", raw.to_str().unwrap()][..],
            &rawargs,
            &["--target", "gpu", "--compress", "none", "-o", plain.to_str().unwrap()],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (a, b) = (dir.join("a.png"), dir.join("b.png"));
    let o = r(&[&[raw.to_str().unwrap()][..], &rawargs, &exact, &["-o", a.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let o = r(&[&[plain.to_str().unwrap()][..], &exact, &["-o", b.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("path: baked: "), "{}", String::from_utf8_lossy(&o.stdout));
    let (ia, ib) = (read_png(&a), read_png(&b));
    let worst = ia.pixels().zip(ib.pixels()).map(|(p, q)| p[0].abs_diff(q[0])).max().unwrap();
    assert!(worst <= 1, "the baked asset's exact MIP differs from the source's by {worst}");
    // Block-compressed for a phone: the GPU frame against the CPU reference of the decoded asset.
    let phone = dir.join("phone.mvol");
    let o = mobivis(
        &[
            &["bake", "volume", raw.to_str().unwrap()][..],
            &rawargs,
            &["--compress", "eac", "-o", phone.to_str().unwrap()],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(phone.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["texel_format"], "eac");
    let (g, c) = (dir.join("g.png"), dir.join("c.png"));
    let view = ["--size", "64x64", "--mode", "composite"];
    let o = r(&[&[phone.to_str().unwrap()][..], &view, &["-o", g.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let o = r(&[&[phone.to_str().unwrap()][..], &view, &["--cpu", "-o", c.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let db = mobivis_bake::metrics::psnr_rgb8(read_png(&g).as_raw(), read_png(&c).as_raw());
    assert!(db >= 35.0, "baked EAC on the GPU vs the CPU decoder: {db:.1} dB");
    // A corrupted asset: exit 2, one line naming the file, no output.
    let bad = dir.join("bad.mvol");
    std::fs::create_dir_all(&bad).unwrap();
    for f in ["manifest.json", "texels.ktx2"] {
        std::fs::copy(phone.join(f), bad.join(f)).unwrap();
    }
    let mut t = std::fs::read(bad.join("texels.ktx2")).unwrap();
    let n = t.len();
    t[n / 2 + 40] ^= 1;
    std::fs::write(bad.join("texels.ktx2"), &t).unwrap();
    let out = dir.join("bad.png");
    assert_bad_input(&["render", "volume", bad.to_str().unwrap(), "-o", out.to_str().unwrap()], &out);
    let e = stderr(&r(&[bad.to_str().unwrap(), "-o", out.to_str().unwrap()]));
    assert!(e.contains("texels.ktx2") && e.contains("corrupted"), "{e}");
    std::fs::write(bad.join("texels.ktx2"), &t[..n - 64]).unwrap();
    assert_bad_input(&["render", "volume", bad.to_str().unwrap(), "-o", out.to_str().unwrap()], &out);
    // The output must be an .mvol folder; an unknown target is refused.
    let not = dir.join("x.ktx2");
    assert_bad_input(
        &[&["bake", "volume", raw.to_str().unwrap()][..], &rawargs, &["-o", not.to_str().unwrap()]].concat(),
        &not,
    );
    let tgt = dir.join("t.mvol");
    assert_bad_input(
        &[
            &["bake", "volume", raw.to_str().unwrap()][..],
            &rawargs,
            &["--target", "fridge", "-o", tgt.to_str().unwrap()],
        ]
        .concat(),
        &tgt,
    );
}

#[test]
fn a_volume_over_the_budget_still_renders_and_says_what_was_reduced() {
    if !has_gpu() {
        return;
    }
    let dir = scratch("budget");
    let raw = dir.join("ball.raw");
    raw_fixture(&raw, [128, 128, 96]);
    let out = dir.join("o.png");
    let run = |extra: &[&str]| {
        let o = mobivis(
            &[
                &[
                    "render",
                    "volume",
                    raw.to_str().unwrap(),
                    "--raw-dims",
                    "128,128,96",
                    "--raw-type",
                    "u8",
                    "--size",
                    "48x48",
                    "-o",
                    out.to_str().unwrap(),
                ][..],
                extra,
            ]
            .concat(),
        );
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    // 1.5 MB of voxels in 1 MB, uncompressed: downsampled, and a note says so.
    let s = run(&["--gpu-memory", "1", "--compress", "none"]);
    assert!(s.contains("note: downsampled 128×128×96 → ") && s.contains("budget of 1.0 MB"), "{s}");
    // Compression where the adapter has a block format: full resolution, and the choice says why.
    let s = run(&["--gpu-memory", "1"]);
    if !s.contains("note: downsampled") {
        assert!(s.contains(":1 over 8 bits") && s.contains("fits 1.0 MB"), "{s}");
    }
    assert_bad_input(
        &[
            "render",
            "volume",
            raw.to_str().unwrap(),
            "--raw-dims",
            "128,128,96",
            "--raw-type",
            "u8",
            "--gpu-memory",
            "0",
            "-o",
            out.to_str().unwrap(),
        ],
        &dir.join("none.png"),
    );
    assert_bad_input(
        &[
            "render",
            "volume",
            raw.to_str().unwrap(),
            "--raw-dims",
            "128,128,96",
            "--raw-type",
            "u8",
            "--compress",
            "zip",
            "-o",
            dir.join("z.png").to_str().unwrap(),
        ],
        &dir.join("z.png"),
    );
}

#[test]
fn mpr_axis_planes_are_the_voxels_and_bad_planes_exit_2() {
    let dir = scratch("mpr");
    let raw = dir.join("ball.raw");
    raw_fixture(&raw, [40, 36, 30]);
    let vol = mobivis_io::read_volume(
        &raw,
        &mobivis_io::ReadOptions {
            raw: Some(mobivis_io::RawParams {
                dims: [40, 36, 30],
                voxel: "u8".parse().unwrap(),
                spacing: [1.0, 1.0, 1.0],
                offset: 0,
                big_endian: false,
            }),
            ..Default::default()
        },
    )
    .unwrap();
    let base = [raw.to_str().unwrap(), "--raw-dims", "40,36,30", "--raw-type", "u8"];
    let out = dir.join("mpr.png");
    let mpr = |extra: &[&str]| {
        let mut a = vec!["render", "mpr"];
        a.extend_from_slice(&base);
        a.extend_from_slice(extra);
        mobivis(&a)
    };
    // The CPU twin always; the GPU where there is one (mosaic path: every tier).
    let mut runs = vec![vec!["--cpu"]];
    if mobivis_gpu::test_gpu().is_some() {
        runs.push(vec!["--path", "mosaic"]);
    }
    for extra in runs {
        let o = mpr(&[
            &["--view", "+z", "--slice", "11", "--window", "0,255", "-o", out.to_str().unwrap()][..],
            &extra[..],
        ]
        .concat());
        assert!(o.status.success(), "{}", stderr(&o));
        let img = read_png(&out);
        assert_eq!((img.width(), img.height()), (40, 36));
        // Row 0 is y = 35 (the exact mode's orientation), column i is x = i.
        for (x, y) in [(0u32, 0u32), (20, 18), (39, 35), (7, 30)] {
            let v = vol.voxel(x as i64, (35 - y) as i64, 11);
            let got = img.get_pixel(x, y)[0];
            assert!((got as f32 - v).abs() <= 1.0, "{extra:?} pixel ({x}, {y}): {got}, voxel {v}");
        }
    }
    let bad = dir.join("bad.png");
    let b = bad.to_str().unwrap();
    for extra in [
        vec!["--slice", "30", "-o", b],
        vec!["--wl", "0,40", "-o", b],
        vec!["--normal", "0,0,0", "-o", b],
        vec!["--size", "64x64", "-o", b],
        vec!["--normal", "0,1,1", "--slice", "3", "-o", b],
        vec!["--window", "5,5", "-o", b],
        vec!["--path", "slices2d", "-o", b],
        vec!["--view", "+w", "-o", b],
    ] {
        let mut a = vec!["render", "mpr"];
        a.extend_from_slice(&base);
        a.extend_from_slice(&extra);
        assert_bad_input(&a, &bad);
    }
}

#[test]
fn bench_volume_compares_skipping_on_the_ct() {
    let Some(data) = data_dir() else { return };
    if !has_gpu() {
        return;
    }
    let dir = scratch("benchskip");
    let json = dir.join("skip.json");
    let ct = data.join("volumes/cranium_ct.nhdr");
    let o = mobivis(&[
        "bench",
        "volume",
        "--input",
        ct.to_str().unwrap(),
        "--preset",
        "ct-bone",
        "--compare-skip",
        "--size",
        "64x64",
        "--frames",
        "2",
        "--warmup",
        "1",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = doc["runs"].as_array().unwrap();
    let get = |n: &str| runs.iter().find(|r| r["name"] == n).unwrap_or_else(|| panic!("no {n} in {runs:?}"));
    let (skip, noskip) = (get("mobivis/skip"), get("mobivis/noskip"));
    let ratio = noskip["samples_per_frame"].as_f64().unwrap() / skip["samples_per_frame"].as_f64().unwrap();
    assert!(ratio >= 3.0, "skipping saves {ratio:.2}× of the samples");
    for r in [skip, noskip] {
        assert!(r["psnr_vs_reference"].as_f64().is_some_and(|v| v >= 35.0), "{r}");
    }
    assert!(skip["occupancy_ms"].as_f64().is_some() && skip["skip"] == true && noskip["skip"] == false);
}

/// A 32³ `u8` NRRD of a soft ball (values rising to the centre), in `dir`.
fn ball_nrrd(dir: &Path) -> PathBuf {
    let n = 32usize;
    let mut bytes = format!("NRRD0004\ntype: uint8\ndimension: 3\nsizes: {n} {n} {n}\nencoding: raw\n\n").into_bytes();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let c = |i: usize| (i as f32 + 0.5) / n as f32 - 0.5;
                let r = (c(x).powi(2) + c(y).powi(2) + c(z).powi(2)).sqrt();
                bytes.push((255.0 * (1.0 - 2.2 * r).clamp(0.0, 1.0)) as u8);
            }
        }
    }
    let p = dir.join("ball.nrrd");
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn clipping_and_tf_edits_are_checked_before_the_gpu_and_exit_2() {
    let dir = scratch("clipflags");
    let out = dir.join("out.png");
    let o = out.to_str().unwrap();
    let ball = ball_nrrd(&dir);
    let ball = ball.to_str().unwrap();
    for args in [
        &["render", "volume", ball, "--crop", "0,10,5,5,0,10", "-o", o][..],
        &["render", "volume", ball, "--crop", "0,10,0,10", "-o", o],
        &["render", "volume", ball, "--clip", "1,2,3,0,0,0", "-o", o],
        &["render", "volume", ball, "--tf-wl", "-5,40", "-o", o],
        &["render", "volume", ball, "--colormap", "rainbow", "-o", o],
        &["bench", "volume", "--protocol", "nope"],
        &["bench", "volume", "--drag", "0"],
        &["bench", "volume", "--target-ms", "0", "--drag", "3"],
        &["bench", "volume", "--tf-rebuild", "4"],
        &["render", "volume", ball, "--light", "1,2", "-o", o],
        &["render", "volume", ball, "--light", "0,0,0", "-o", o],
        &["render", "volume", ball, "--shadows", "--mode", "mip", "-o", o],
        &["render", "volume", ball, "--shadows", "--shadow-factor", "0", "-o", o],
    ] {
        assert_bad_input(args, &out);
    }
    let seven: Vec<String> = (0..7).map(|_| "0,0,0,1,0,0".to_string()).collect();
    let mut args = vec!["render", "volume", ball, "-o", o];
    for c in &seven {
        args.extend(["--clip", c.as_str()]);
    }
    assert_bad_input(&args, &out);
}

#[test]
fn a_crop_on_the_cpu_empties_what_it_cuts_and_the_tf_saved_reads_back() {
    let dir = scratch("crop");
    let (full, half, tf) = (dir.join("full.png"), dir.join("half.png"), dir.join("tf.json"));
    let ball = ball_nrrd(&dir);
    let ball = ball.to_str().unwrap();
    let base = ["render", "volume", ball, "--cpu", "--view", "+z", "--ortho", "--no-jitter"];
    let o = mobivis(&[&base[..], &["-o", full.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    // The ball is 32³: keep x < 16.
    let args = ["--crop", "0,16,0,32,0,32", "--tf-wl", "0.8,0.5", "--save-tf", tf.to_str().unwrap()];
    let o = mobivis(&[&base[..], &args, &["-o", half.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let (a, b) = (image::open(&full).unwrap().to_rgba8(), image::open(&half).unwrap().to_rgba8());
    let right: u64 = b.enumerate_pixels().filter(|(x, _, _)| *x >= b.width() / 2).map(|(_, _, p)| p[0] as u64).sum();
    assert_eq!(right, 0, "the cropped half is empty");
    let left = |img: &image::RgbaImage| -> u64 {
        img.enumerate_pixels().filter(|(x, _, _)| *x < img.width() / 2).map(|(_, _, p)| p[0] as u64).sum()
    };
    assert!(left(&a) > 0 && left(&b) > 0, "the kept half shows the ball");
    let saved = mobivis_data::TransferFunction::from_json(&std::fs::read_to_string(&tf).unwrap()).unwrap();
    let (w, c) = saved.window_level();
    assert!((w - 0.8).abs() < 1e-5 && (c - 0.5).abs() < 1e-5, "{w}, {c}");
}

#[test]
fn bench_volume_drag_meets_the_target_and_converges() {
    if !has_gpu() {
        return;
    }
    let dir = scratch("drag");
    let json = dir.join("drag.json");
    let ball = ball_nrrd(&dir);
    let ball = ball.to_str().unwrap();
    let o = mobivis(&[
        "bench",
        "volume",
        "--input",
        ball,
        "--preset",
        "mip-grey",
        "--drag",
        "6",
        "--size",
        "96x96",
        "--warmup",
        "1",
        "--target-ms",
        "1000",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let runs = doc["runs"].as_array().unwrap();
    let get = |n: &str| runs.iter().find(|r| r["name"] == n).unwrap_or_else(|| panic!("no {n} in {runs:?}"));
    let (i, s) = (get("mobivis/interactive"), get("mobivis/still"));
    assert_eq!(i["frames"], 6);
    assert!(i["scale_p50"].as_f64().is_some_and(|v| (0.25..=1.0).contains(&v)), "{i}");
    assert_eq!(s["converged"], true);
    assert_eq!(s["passes"], 4);
    assert!(s["psnr_vs_full_quality"].as_f64().is_some_and(|v| v >= 40.0), "{s}");
    assert!(s["psnr_vs_reference"].as_f64().is_some_and(|v| v >= 35.0), "{s}");
}

#[test]
fn a_2d_transfer_function_file_renders_saves_back_and_bad_widgets_exit_2() {
    let dir = scratch("tf2d");
    let (out, saved) = (dir.join("out.png"), dir.join("saved.json"));
    let ball = ball_nrrd(&dir);
    let ball = ball.to_str().unwrap();
    // The ball's values fall from 255 at the centre to 0: a box over its
    // bright core at low gradients only, in normalized units.
    let tf = |widget: &str| {
        format!(
            r#"{{"name":"core","units":"normalized","shade":false,"color":[[0,1,1,1]],"opacity":[[0,0]],
                "tf2d":{{"gradient_max":100,"widgets":[{widget}]}}}}"#
        )
    };
    let good = dir.join("good.json");
    std::fs::write(&good, tf(r#"{"shape":"box","value":[0.5,1],"gradient":[0,100],"color":[1,0.5,0],"opacity":0.5}"#))
        .unwrap();
    let base = ["render", "volume", ball, "--cpu", "--view", "+z", "--ortho", "--no-jitter"];
    let args = ["--tf", good.to_str().unwrap(), "--save-tf", saved.to_str().unwrap(), "-o", out.to_str().unwrap()];
    let o = mobivis(&[&base[..], &args].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let img = image::open(&out).unwrap().to_rgba8();
    let centre = img.get_pixel(img.width() / 2, img.height() / 2);
    // The 1D opacity is 0 everywhere: only the 2D box can draw, orange.
    assert!(centre[0] > 100 && centre[2] < 10, "centre {centre:?}");
    let back = mobivis_data::TransferFunction::from_json(&std::fs::read_to_string(&saved).unwrap()).unwrap();
    let orig = mobivis_data::TransferFunction::from_json(&std::fs::read_to_string(&good).unwrap()).unwrap();
    assert_eq!(back.tf2d, orig.tf2d);
    std::fs::remove_file(&out).unwrap();
    let bad = dir.join("bad.json");
    for widget in [
        r#"{"shape":"box","value":[1,0.5],"gradient":[0,100],"color":[1,0.5,0],"opacity":0.5}"#,
        r#"{"shape":"triangle","value":0.5,"width":0,"gradient":[0,100],"color":[1,1,1],"opacity":0.5}"#,
        r#"{"shape":"blob","value":0.5,"color":[1,1,1],"opacity":0.5}"#,
        r#"{"shape":"box","value":[0,1],"gradient":[0,100],"color":[1,1,1],"opacity":0.5,"extra":1}"#,
    ] {
        std::fs::write(&bad, tf(widget)).unwrap();
        assert_bad_input(&[&base[..], &["--tf", bad.to_str().unwrap(), "-o", out.to_str().unwrap()]].concat(), &out);
    }
    // The slice paths have no gradient: they refuse, before writing.
    if has_gpu() {
        let o = out.to_str().unwrap();
        assert_bad_input(
            &["render", "volume", ball, "--preset", "ct-boundaries-2d", "--path", "slices2d", "-o", o],
            &out,
        );
    }
}

#[test]
fn volume_shadows_on_the_cpu_darken_the_ball_lit_from_the_side() {
    let dir = scratch("shadows");
    let (plain, shadowed) = (dir.join("plain.png"), dir.join("shadowed.png"));
    let ball = ball_nrrd(&dir);
    let ball = ball.to_str().unwrap();
    // A dense ball: lit from +x its -x half is in its own shadow.
    let tf = dir.join("dense.json");
    std::fs::write(&tf, r#"{"name":"d","units":"normalized","color":[[0,1,1,1]],"opacity":[[0,0],[0.2,0.6],[1,0.9]]}"#)
        .unwrap();
    let base =
        ["render", "volume", ball, "--cpu", "--view", "+z", "--ortho", "--no-jitter", "--tf", tf.to_str().unwrap()];
    let o = mobivis(
        &[&base[..], &["--light", "-1,0,0.2", "-o", plain.to_str().unwrap(), "--shadow-factor", "16"]].concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = mobivis(&[&base[..], &["--light", "-1,0,0.2", "-o", shadowed.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("shadows: 16×16×16 grid"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    // The coarse grid (2 points per axis) smears the shadow; the fine one darkens
    // the side away from the light (+x, the right half of a +z view).
    let (a, b) = (image::open(&plain).unwrap().to_rgba8(), image::open(&shadowed).unwrap().to_rgba8());
    let right = |img: &image::RgbaImage| -> f64 {
        img.enumerate_pixels().filter(|(x, _, _)| *x >= img.width() * 5 / 8).map(|(_, _, p)| p[0] as f64).sum()
    };
    assert!(right(&b) < 0.8 * right(&a), "shadowed {} vs coarse {}", right(&b), right(&a));
}
