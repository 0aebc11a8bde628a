//! End-to-end tests of the `mobivis` binary: exit codes, error lines, the
//! exact mode on real data, the demo, and GPU against `--cpu`.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{has_gpu, mobivis, read_png, stderr};

fn scratch(name: &str) -> PathBuf {
    common::scratch_in("cli", name)
}

/// The real datasets, or `None` (skipped) — but under CI they must be there.
fn data_dir() -> Option<PathBuf> {
    common::data_dir_with("volumes")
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
        vec!["serve", "--data", d, "--gpu-memory", "0"],
        vec!["serve", "--data", d, "--max-queued-mb", "0"],
        vec!["serve", "--data", "/nonexistent/folder"],
        vec!["serve", "--data", file.to_str().unwrap()],
        vec!["serve", "--data", d, "--dataset", "../etc"],
        vec!["serve", "--data", d, "--dataset", "missing"],
        vec!["bench", "remote", "--data", d, "--size", "8x8"],
        vec!["bench", "remote", "--data", d, "--drag-s", "0"],
        vec!["bench", "remote", "--data", d, "--servers", "0"],
    ];
    for args in cases {
        let res = mobivis(&args);
        let e = stderr(&res);
        assert_eq!(res.status.code(), Some(2), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: one line: {e}");
    }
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
