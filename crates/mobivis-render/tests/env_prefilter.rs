//! GPU environment prefilter: white-furnace answers (closed form) and, where
//! the CPU twin exists, agreement with it.

use mobivis_bake::env as cpu;
use mobivis_data::{Cubemap, Face, synthetic};
use mobivis_gpu::test_gpu;
use mobivis_render::env::{EnvPrefilter, GpuEnvironment};

/// Uploads an environment split the way the bake splits it.
fn upload(gpu: &mobivis_gpu::Gpu, env: &Cubemap) -> GpuEnvironment {
    let (residual, lights) = mobivis_bake::env::split_lights(env);
    GpuEnvironment::upload(gpu, env, &residual, &lights).unwrap()
}

/// Box-filtered mips of a one-level cube (each texel the mean of four).
fn with_mips(c: &Cubemap) -> Cubemap {
    let mut levels = vec![c.levels()[0].clone()];
    let mut s = c.size();
    while s > 1 {
        let prev = levels.last().unwrap().clone();
        let n = s / 2;
        let next = Face::ALL.map(|f| {
            let p = &prev[f.index()];
            let mut v = Vec::with_capacity((n * n) as usize);
            for y in 0..n {
                for x in 0..n {
                    let at = |dx: u32, dy: u32| p[((2 * y + dy) * s + 2 * x + dx) as usize];
                    let q = [at(0, 0), at(1, 0), at(0, 1), at(1, 1)];
                    v.push([0, 1, 2].map(|k| q.iter().map(|t| t[k]).sum::<f32>() / 4.0));
                }
            }
            v
        });
        levels.push(next);
        s = n;
    }
    Cubemap::from_levels(c.size(), levels).unwrap()
}

fn max_rel_err(c: &Cubemap, want: f32) -> f32 {
    let mut worst = 0.0f32;
    for lvl in c.levels() {
        for face in lvl {
            for t in face {
                for &v in t {
                    worst = worst.max((v - want).abs() / want);
                }
            }
        }
    }
    worst
}

#[test]
fn white_furnace_on_the_gpu() {
    let Some(gpu) = test_gpu() else { return };
    let pre = match EnvPrefilter::new(&gpu) {
        Ok(p) => p,
        Err(e) => panic!("prefilter must build on every tier ({}): {e}", gpu.tier()),
    };
    let l = 0.75f32;
    let src = upload(&gpu, &with_mips(&Cubemap::from_fn(32, |_| [l; 3])));
    let ggx = pre.ggx(&gpu, &src, 16, 5, 64).unwrap();
    assert_eq!(ggx.mip_count(), 5);
    let e = max_rel_err(&ggx, l);
    assert!(e < 2e-3, "GGX mips of a constant environment must stay constant: {e}");
    let irr = pre.lambert(&gpu, &src, 8, 128).unwrap();
    let e = max_rel_err(&irr, std::f32::consts::PI * l);
    assert!(e < 2e-3, "Lambert irradiance of radiance L must be πL: {e}");
    let lobes = pre.phong(&gpu, &src, 8, &[1.0, 8.0, 32.0, 128.0, 512.0], 64).unwrap();
    assert_eq!(lobes.len(), 5);
    for (i, lobe) in lobes.iter().enumerate() {
        let e = max_rel_err(lobe, l);
        assert!(e < 2e-3, "Phong lobe {i} of a constant environment must stay constant: {e}");
    }
}

#[test]
fn ggx_mip_zero_is_the_mirror_and_rough_mips_blur() {
    let Some(gpu) = test_gpu() else { return };
    let pre = EnvPrefilter::new(&gpu).unwrap();
    // Bright +Y hemisphere over a dark one: rough mips must smooth the edge
    // while keeping the mean; the mirror mip keeps it sharp.
    let env = with_mips(&Cubemap::from_fn(32, |d| if d.y > 0.0 { [4.0; 3] } else { [0.25; 3] }));
    let src = upload(&gpu, &env);
    let out = pre.ggx(&gpu, &src, 32, 6, 256).unwrap();
    let top = out.sample(0, glam::Vec3::Y)[0];
    let bottom = out.sample(0, glam::Vec3::NEG_Y)[0];
    assert!((top - 4.0).abs() < 0.02 && (bottom - 0.25).abs() < 0.01, "mirror mip: {top} {bottom}");
    let horizon = glam::Vec3::new(1.0, 0.15, 0.0).normalize();
    let sharp = out.sample(0, horizon)[0];
    let rough = out.sample(5, horizon)[0];
    assert!(sharp > 3.5, "mirror mip just above the horizon: {sharp}");
    assert!(rough < 3.0 && rough > 1.0, "roughest mip mixes both halves at the horizon: {rough}");
}

#[test]
fn dfg_table_is_bounded_and_smooth_at_the_mirror() {
    let Some(gpu) = test_gpu() else { return };
    let pre = EnvPrefilter::new(&gpu).unwrap();
    let src = upload(&gpu, &Cubemap::from_fn(4, |_| [1.0; 3]));
    let n = 32;
    let lut = pre.dfg(&gpu, &src, n, 256).unwrap();
    assert_eq!(lut.len(), (n * n) as usize);
    for (i, v) in lut.iter().enumerate() {
        // Split-sum furnace: the reflected energy for F0 = 1 never exceeds 1.
        assert!(v[0] >= 0.0 && v[1] >= 0.0 && v[0] + v[1] <= 1.0 + 2e-3, "texel {i}: {v:?}");
    }
    // Smoothest row, normal incidence: a mirror reflects everything (scale ≈ 1, bias ≈ 0).
    let mirror = lut[(n - 1) as usize];
    assert!((mirror[0] + mirror[1] - 1.0).abs() < 0.02 && mirror[1] < 0.02, "{mirror:?}");
}

/// A structured test environment: a warm "sun" blob, a blue sky, a dark
/// ground, and a bright stripe.
fn structured(d: glam::Vec3) -> [f32; 3] {
    let sun = glam::Vec3::new(0.4, 0.6, -0.7).normalize();
    let s = d.dot(sun).max(0.0).powi(32) * 20.0;
    let stripe = if d.x.abs() < 0.15 { 3.0 } else { 0.0 };
    if d.y > 0.0 { [0.3 + s + stripe, 0.5 + s * 0.9, 1.0 + s * 0.7] } else { [0.2 + stripe, 0.15, 0.1] }
}

fn rel_rmse(a: &Cubemap, b: &Cubemap, m: usize) -> f64 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for face in Face::ALL {
        for (x, y) in a.face(m, face).iter().zip(b.face(m, face)) {
            for k in 0..3 {
                num += (x[k] as f64 - y[k] as f64).powi(2);
                den += (y[k] as f64).powi(2);
            }
        }
    }
    (num / den).sqrt()
}

#[test]
fn gpu_prefilters_match_the_cpu_references() {
    let Some(gpu) = test_gpu() else { return };
    let pre = EnvPrefilter::new(&gpu).unwrap();
    let env = mobivis_bake::env::build_mips(&Cubemap::from_fn(64, structured));
    let src = upload(&gpu, &env);
    // GGX: GPU (FIS, 1024 samples) against the CPU no-FIS reference at 4096.
    let gpu_ggx = pre.ggx(&gpu, &src, 16, 5, 1024).unwrap();
    let opts =
        mobivis_bake::env::EnvBakeOptions { ggx_mode: mobivis_bake::env::GgxMode::Reference, ..Default::default() };
    let cpu_ggx = mobivis_bake::env::ggx_prefilter_with(&env, 16, 5, 4096, &opts);
    let cpu_fis = mobivis_bake::env::ggx_prefilter(&env, 16, 5, 1024);
    for m in 0..5 {
        // The GPU pass is the twin of the CPU FIS bake: same taps, same LODs.
        // 1 %: lavapipe agrees to 0.05 %, llvmpipe's GL cube filtering of the
        // 1²…4² source mips differs a little more (0.57 % at roughness 1).
        let twin = rel_rmse(&gpu_ggx, &cpu_fis, m);
        let reference = rel_rmse(&gpu_ggx, &cpu_ggx, m);
        eprintln!(
            "ggx mip {m}: GPU vs CPU FIS {:.3} %, GPU vs no-FIS reference {:.3} %",
            twin * 100.0,
            reference * 100.0
        );
        assert!(twin <= 0.01, "GGX mip {m}: GPU vs its CPU twin {:.3} % > 1 %", twin * 100.0);
        // The bar: ≤ 2 % against the high-sample reference, every mip.
        assert!(reference <= 0.02, "GGX mip {m}: relative RMSE {:.3} % > 2 %", reference * 100.0);
    }
    // Lambert: GPU (cosine-weighted, FIS) against brute-force convolution.
    let e = rel_rmse(&pre.lambert(&gpu, &src, 8, 1024).unwrap(), &mobivis_bake::env::lambert_irradiance(&env, 8), 0);
    eprintln!("lambert: relative RMSE {:.3} %", e * 100.0);
    assert!(e <= 0.02, "Lambert: {:.3} %", e * 100.0);
    // Phong lobes in one MRT pass against brute force.
    let exps = [1.0, 8.0, 32.0, 128.0];
    let g = pre.phong(&gpu, &src, 8, &exps, 1024).unwrap();
    let c = mobivis_bake::env::phong_lobes(&env, 8, &exps);
    for (i, e) in exps.iter().enumerate() {
        let err = rel_rmse(&g[i], &c[i], 0);
        eprintln!("phong {e}: relative RMSE {:.3} %", err * 100.0);
        assert!(err <= 0.02, "Phong {e}: {:.3} %", err * 100.0);
    }
    // DFG against the CPU table.
    let gd = pre.dfg(&gpu, &src, 16, 512).unwrap();
    let cd = mobivis_bake::env::dfg_lut(16, 512);
    let worst = gd.iter().zip(&cd).map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs())).fold(0.0f32, f32::max);
    eprintln!("dfg: max abs difference {worst:.4}");
    assert!(worst <= 5e-3, "DFG differs by {worst}");
}

/// The real HDR maps (skipped without `MOBIVIS_DATA`, required under CI).
fn real_maps() -> Vec<std::path::PathBuf> {
    let Some(root) = mobivis_io::test_data("hdr") else {
        return Vec::new();
    };
    let hdr = root.join("hdr");
    ["colorful_studio_2k.hdr", "blender/sunrise.exr", "blender/forest.exr", "blender/interior.exr"]
        .iter()
        .map(|f| hdr.join(f))
        .collect()
}

/// The converged GGX prefilter by brute force over every source texel:
/// `P(n) = Σ L(ω) D(h) max(0, n·ω) Ω / Σ D(h) max(0, n·ω) Ω`, `h = normalize(ω + n)`
/// (what GGX importance sampling with weights n·l converges to for V = N).
/// Needed on real maps: their tiny, very bright lights make any fixed
/// sample pattern (the no-FIS reference included) miss or hit them.
fn ggx_brute_force(env: &Cubemap, size: u32, mips: usize) -> Cubemap {
    use mobivis_data::env::{face_direction, texel_solid_angle};
    let n0 = env.size();
    let mut src = Vec::new();
    for face in Face::ALL {
        for y in 0..n0 {
            for x in 0..n0 {
                let d = face_direction(face, (x as f32 + 0.5) / n0 as f32, (y as f32 + 0.5) / n0 as f32).normalize();
                src.push((d, env.face(0, face)[(y * n0 + x) as usize], texel_solid_angle(x, y, n0)));
            }
        }
    }
    let mut levels = Vec::new();
    for m in 0..mips {
        let s = (size >> m).max(1);
        let r = m as f32 / (mips - 1) as f32;
        let a2 = (r * r).powi(2);
        let point = |n: glam::Vec3| {
            let (mut acc, mut wsum) = ([0.0f64; 3], 0.0f64);
            for (d, l, om) in &src {
                let ndl = n.dot(*d);
                if ndl <= 0.0 {
                    continue;
                }
                let noh = n.dot((*d + n).normalize());
                let den = noh * noh * (a2 - 1.0) + 1.0;
                let w = (a2 / (std::f32::consts::PI * den * den) * ndl * om) as f64;
                for k in 0..3 {
                    acc[k] += l[k] as f64 * w;
                }
                wsum += w;
            }
            acc.map(|v| v / wsum)
        };
        // Each texel is the prefiltered radiance's mean over its solid angle,
        // at the bake's sub-directions.
        let k = mobivis_data::env::ggx_output_supersample(r, s);
        let level = Face::ALL.map(|face| {
            let mut out = Vec::new();
            for y in 0..s {
                for x in 0..s {
                    if m == 0 {
                        let n = face_direction(face, (x as f32 + 0.5) / s as f32, (y as f32 + 0.5) / s as f32);
                        out.push(env.sample((n0 / s).ilog2() as usize, n.normalize()));
                        continue;
                    }
                    let (mut acc, mut wsum) = ([0.0f64; 3], 0.0f64);
                    for j in 0..k {
                        for i in 0..k {
                            let (sx, sy, side) = (x * k + i, y * k + j, s * k);
                            let n =
                                face_direction(face, (sx as f32 + 0.5) / side as f32, (sy as f32 + 0.5) / side as f32);
                            let w = texel_solid_angle(sx, sy, side) as f64;
                            let v = point(n.normalize());
                            for c in 0..3 {
                                acc[c] += v[c] * w;
                            }
                            wsum += w;
                        }
                    }
                    out.push(acc.map(|v| (v / wsum) as f32));
                }
            }
            out
        });
        levels.push(level);
    }
    Cubemap::from_levels(size, levels).unwrap()
}

/// The bar on real maps: every GPU prefiltered mip within 2 % of the
/// converged prefilter (brute force over every source texel), and Lambert
/// within 2 % of the brute-force convolution. What makes it hold on maps
/// with a sun or small lamps: the bright texels are taken out and summed
/// exactly (`split_lights`) — before that, FIS alone was 2.3–6.7 % off at
/// mid roughness on sunrise / interior / colorful_studio; and the widest lobe
/// is an exact sum over a coarse mip (`brute_force_side`).
/// A normalized Phong lobe by brute force over every level-0 texel.
fn phong_brute_force(env: &Cubemap, size: u32, e: f32) -> Cubemap {
    use mobivis_data::env::{face_direction, texel_solid_angle};
    let n0 = env.size();
    let level = Face::ALL.map(|face| {
        let mut out = Vec::new();
        for y in 0..size {
            for x in 0..size {
                let r =
                    face_direction(face, (x as f32 + 0.5) / size as f32, (y as f32 + 0.5) / size as f32).normalize();
                let mut acc = [0.0f64; 3];
                for sf in Face::ALL {
                    for (i, l) in env.face(0, sf).iter().enumerate() {
                        let (sx, sy) = (i as u32 % n0, i as u32 / n0);
                        let d = face_direction(sf, (sx as f32 + 0.5) / n0 as f32, (sy as f32 + 0.5) / n0 as f32)
                            .normalize();
                        let c = r.dot(d);
                        if c > 0.0 {
                            let w = ((e + 1.0) / (2.0 * std::f32::consts::PI)
                                * c.powf(e)
                                * texel_solid_angle(sx, sy, n0)) as f64;
                            for k in 0..3 {
                                acc[k] += l[k] as f64 * w;
                            }
                        }
                    }
                }
                out.push(acc.map(|v| v as f32));
            }
        }
        out
    });
    Cubemap::from_levels(size, vec![level]).unwrap()
}

#[test]
fn gpu_prefilters_match_the_cpu_references_on_real_maps() {
    let maps = real_maps();
    if maps.is_empty() {
        return;
    }
    let Some(gpu) = test_gpu() else { return };
    let pre = EnvPrefilter::new(&gpu).unwrap();
    let opts =
        mobivis_bake::env::EnvBakeOptions { ggx_mode: mobivis_bake::env::GgxMode::Reference, ..Default::default() };
    let mut failures = Vec::new();
    for path in maps {
        let img = mobivis_io::read_env_image(&path, &Default::default()).unwrap();
        let env = mobivis_bake::env::build_mips(&mobivis_bake::env::equirect_to_cubemap(&img, 64));
        let src = upload(&gpu, &env);
        let g = pre.ggx(&gpu, &src, 16, 5, 1024).unwrap();
        let c = mobivis_bake::env::ggx_prefilter_with(&env, 16, 5, 4096, &opts);
        let bf = ggx_brute_force(&env, 16, 5);
        let fis = mobivis_bake::env::ggx_prefilter(&env, 16, 5, 1024);
        eprintln!(
            "  no-FIS reference vs brute force: {}; CPU FIS vs brute force: {}",
            (0..5).map(|m| format!("{:.2}", rel_rmse(&c, &bf, m) * 100.0)).collect::<Vec<_>>().join(" / "),
            (0..5).map(|m| format!("{:.2}", rel_rmse(&fis, &bf, m) * 100.0)).collect::<Vec<_>>().join(" / ")
        );
        let errs: Vec<f64> = (0..5).map(|m| rel_rmse(&g, &bf, m)).collect();
        let gpu_lam = pre.lambert(&gpu, &src, 8, 1024).unwrap();
        let lam = rel_rmse(&gpu_lam, &mobivis_bake::env::lambert_irradiance(&env, 8), 0);
        // And against the full-resolution convolution: E = π · (normalized Phong n = 1).
        let full = phong_brute_force(&env, 8, 1.0);
        let full = Cubemap::from_levels(
            8,
            vec![Face::ALL.map(|f| full.face(0, f).iter().map(|t| t.map(|v| v * std::f32::consts::PI)).collect())],
        )
        .unwrap();
        let lam_full = rel_rmse(&gpu_lam, &full, 0);
        eprintln!("  lambert vs full-resolution sum: {:.3} %", lam_full * 100.0);
        if lam_full > 0.02 {
            failures.push(format!("Lambert vs the full-resolution sum {:.3} % > 2 %", lam_full * 100.0));
        }
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let exps = [1.0, 8.0, 32.0, 128.0];
        let gp = pre.phong(&gpu, &src, 8, &exps, 1024).unwrap();
        let cp: Vec<Cubemap> = exps.iter().map(|&e| phong_brute_force(&env, 8, e)).collect();
        let phong: Vec<f64> = gp.iter().zip(&cp).map(|(g, c)| rel_rmse(g, c, 0)).collect();
        eprintln!(
            "  phong {}: {} %",
            name,
            phong.iter().map(|e| format!("{:.3}", e * 100.0)).collect::<Vec<_>>().join(" / ")
        );
        for (e, err) in exps.iter().zip(&phong) {
            if *err > 0.02 {
                failures.push(format!("{name}: Phong {e} relative RMSE {:.3} % > 2 %", err * 100.0));
            }
        }
        eprintln!(
            "{name}: GGX mips {} %, Lambert {:.3} %",
            errs.iter().map(|e| format!("{:.3}", e * 100.0)).collect::<Vec<_>>().join(" / "),
            lam * 100.0
        );
        for (m, e) in errs.iter().enumerate() {
            if *e > 0.02 {
                failures.push(format!("{name}: GGX mip {m} relative RMSE {:.3} % > 2 %", e * 100.0));
            }
        }
        if lam > 0.02 {
            failures.push(format!("{name}: Lambert {:.3} % > 2 %", lam * 100.0));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("; "));
}

/// The GPU's GGX levels keep the energy of small bright sources at every
/// side (each level's `Σ L·Ω` against the source's), like the CPU twin.
#[test]
fn gpu_ggx_levels_keep_the_energy_of_small_suns_at_every_side() {
    let Some(gpu) = test_gpu() else { return };
    let pre = EnvPrefilter::new(&gpu).unwrap();
    let four_pi = 4.0 * std::f64::consts::PI;
    for (name, img) in [("suns", synthetic::suns_panorama()), ("lamps", synthetic::lamps_panorama())] {
        let want = cpu::equirect_mean(&img).map(|m| m * four_pi);
        for n in [16u32, 64, 128] {
            let cube = cpu::build_mips(&cpu::equirect_to_cubemap(&img, n));
            let (residual, lights) = cpu::split_lights(&cube);
            let src = GpuEnvironment::upload(&gpu, &cube, &residual, &lights).unwrap();
            let g = pre.ggx(&gpu, &src, n, 5, 64).unwrap();
            let errs: Vec<f64> = (0..g.mip_count())
                .map(|m| {
                    let e = cpu::cubemap_mean(&g, m).map(|v| v * four_pi);
                    (0..3).map(|c| ((e[c] - want[c]) / want[c]).abs()).fold(0.0, f64::max)
                })
                .collect();
            println!(
                "{name} {n}: GPU GGX level energies off by {:?} %",
                errs.iter().map(|e| (e * 1e4).round() / 1e2).collect::<Vec<_>>()
            );
            // Measured ≤ 0.1 % on lavapipe and llvmpipe (RGBA16F storage).
            assert!(errs.iter().all(|&e| e < 0.01), "{name} {n}: {errs:?}");
        }
    }
}
