//! End-to-end tests of the binary's volume commands: `bench volume`, baked
//! `.mvol` volumes, the memory budget, MPR, clipping and transfer-function
//! edits, 2D transfer functions, volume shadows.

mod common;

use std::path::{Path, PathBuf};

use common::{assert_bad_input, has_gpu, mobivis, read_png, stderr};

fn scratch(name: &str) -> PathBuf {
    common::scratch_in("volume", name)
}

/// The real datasets, or `None` (skipped) — but under CI they must be there.
fn data_dir() -> Option<PathBuf> {
    common::data_dir_with("volumes")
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
