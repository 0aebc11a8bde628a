//! `mobivis bake env`, `mobivis render env` and `mobivis bench env`: the
//! image-based lighting precompute (Kán et al. 2015) on the GPU fragment path
//! or the CPU reference, written as KTX2 + a JSON manifest.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use mobivis_bake::env as cpu;
use mobivis_data::{Cubemap, HdrImage, Sh9};
use mobivis_gpu::Gpu;
use mobivis_io::{EnvLayout, EnvSource, Ktx2Format, ReadOptions};
use mobivis_render::env::{EnvPrefilter, GpuEnvironment};
use serde_json::json;

use crate::errors::bad;
use crate::view::parse_list;

/// The manifest's statement of conventions.
pub(crate) const CONVENTION: &str = "world right-handed, +Y up; cube faces +X,-X,+Y,-Y,+Z,-Z with texel (s,t) (s right, t down) \
looking along the Vulkan/OpenGL cube-map rule; equirect row 0 = +Y, centre = -Z, u = 0.5 + atan2(x,-z)/2pi, v = acos(y)/pi; \
sh9 = radiance coefficients, real orthonormal basis, order (0,0),(1,-1),(1,0),(1,1),(2,-2),(2,-1),(2,0),(2,1),(2,2) on the \
world direction (x,y,z); irradiance E(n) = sum_l A_l sum_m c_lm Y_lm(n), A = (pi, 2pi/3, pi/4); linear radiance";

/// Options of `mobivis bake env`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct BakeEnvArgs {
    /// Environment: equirectangular or cube-cross .hdr / .exr, or a folder of six faces.
    pub(crate) input: PathBuf,
    /// Output folder (written atomically: a failed bake leaves nothing behind).
    #[arg(short, long, value_name = "OUTDIR")]
    pub(crate) output: PathBuf,
    /// Side of the GGX cube's mip 0.
    #[arg(long, default_value_t = 256)]
    pub(crate) size: u32,
    /// GGX mip levels (roughness m / (mips − 1) per level).
    #[arg(long, default_value_t = 5)]
    pub(crate) mips: u32,
    /// Samples per texel of the sampled passes (GGX, Phong, DFG; Lambert is an exact sum).
    #[arg(long, default_value_t = 1024)]
    pub(crate) samples: u32,
    /// Normalized Phong lobes for these exponents, e.g. 1,8,32,128,512.
    #[arg(long, value_name = "LIST")]
    pub(crate) phong: Option<String>,
    /// Skip the GGX mip chain and the DFG table.
    #[arg(long)]
    pub(crate) no_ggx: bool,
    /// Window the SH9 irradiance against ringing (weakest σ⁴-sinc window without negative light).
    #[arg(long)]
    pub(crate) sh_window: bool,
    /// Bake with the CPU reference instead of the GPU.
    #[arg(long)]
    pub(crate) cpu: bool,
    /// Side of the Lambert irradiance and Phong cubes.
    #[arg(long, default_value_t = 32)]
    pub(crate) irradiance_size: u32,
    /// Side of the DFG table.
    #[arg(long, default_value_t = 128)]
    pub(crate) dfg_size: u32,
    /// Texel format of the cubes: rgba16f, rg11b10, rgb9e5 or bc6h (BC6H_UFLOAT blocks, 1 byte per texel).
    #[arg(long, default_value = "rgba16f")]
    pub(crate) format: String,
    /// Input layout: auto, equirect, cross or faces.
    #[arg(long, default_value = "auto")]
    pub(crate) layout: String,
}

/// What a bake produced, before it is written.
pub(crate) struct Baked {
    pub(crate) sh9: Sh9,
    pub(crate) sh_cutoff: Option<f32>,
    pub(crate) min_irradiance: (f32, f32),
    pub(crate) irradiance: Option<Cubemap>,
    pub(crate) ggx: Option<Cubemap>,
    pub(crate) dfg: Option<Vec<[f32; 2]>>,
    pub(crate) phong: Vec<(f32, Cubemap)>,
    pub(crate) path: &'static str,
    pub(crate) seconds: Vec<(&'static str, f64)>,
}

pub(crate) struct BakeParams {
    pub(crate) size: u32,
    pub(crate) mips: u32,
    pub(crate) samples: u32,
    pub(crate) phong: Vec<f32>,
    pub(crate) ggx: bool,
    pub(crate) lambert: bool,
    pub(crate) sh_window: bool,
    pub(crate) irradiance_size: u32,
    pub(crate) dfg_size: u32,
}

fn check_size(flag: &str, v: u32, max: u32) -> Result<()> {
    if v == 0 || v > max || !v.is_power_of_two() {
        return Err(bad(format!("{flag} {v}: expected a power of two between 1 and {max}")));
    }
    Ok(())
}

fn parse_format(s: &str) -> Result<Ktx2Format> {
    Ok(match s {
        "rgba16f" => Ktx2Format::Rgba16Float,
        "rg11b10" => Ktx2Format::Rg11b10Ufloat,
        "rgb9e5" => Ktx2Format::Rgb9e5Ufloat,
        "bc6h" => Ktx2Format::Bc6hUfloat,
        _ => return Err(bad(format!("--format '{s}': use rgba16f, rg11b10, rgb9e5 or bc6h"))),
    })
}

/// The BC6H codec of `mobivis-bake` behind the I/O crate's [`mobivis_io::BlockCodec`].
struct Bc6h;

impl mobivis_io::BlockCodec for Bc6h {
    fn format(&self) -> Ktx2Format {
        Ktx2Format::Bc6hUfloat
    }

    fn encode(&self, texels: &[[f32; 3]], width: u32, height: u32) -> Vec<u8> {
        mobivis_bake::compress::encode_bc6h(texels, width, height, mobivis_bake::compress::Bc6hQuality::default())
    }

    fn decode(&self, blocks: &[u8], width: u32, height: u32) -> Result<Vec<[f32; 3]>, String> {
        mobivis_bake::compress::decode_bc6h(blocks, width, height)
    }
}

/// Writes a cube in `format` (block formats through their codec).
fn write_cube(path: &Path, cube: &Cubemap, format: Ktx2Format) -> Result<u64> {
    Ok(if format == Ktx2Format::Bc6hUfloat {
        mobivis_io::write_ktx2_cubemap_with(path, cube, &Bc6h)?
    } else {
        mobivis_io::write_ktx2_cubemap(path, cube, format)?
    })
}

/// Reads a cube back, BC6H included.
pub(crate) fn read_cube(path: &Path) -> Result<Cubemap> {
    Ok(mobivis_io::read_ktx2_cubemap_with(path, Some(&Bc6h))?)
}

fn parse_layout(s: &str) -> Result<EnvLayout> {
    Ok(match s {
        "auto" => EnvLayout::Auto,
        "equirect" => EnvLayout::Equirect,
        "cross" => EnvLayout::CubeCross,
        "faces" => EnvLayout::Faces,
        _ => return Err(bad(format!("--layout '{s}': use auto, equirect, cross or faces"))),
    })
}

/// An environment ready to bake: its cube at the bake's side (with the full
/// area-preserving mip chain) and the SH9 of its radiance, projected from
/// the source itself so it does not depend on the side chosen.
pub(crate) struct EnvInput {
    /// The cube at the bake's side, full mips.
    pub(crate) cube: Cubemap,
    /// Radiance SH9 of the source.
    pub(crate) sh9: mobivis_data::env::Sh9,
}

/// Loads an environment for a bake at side `size`.
pub(crate) fn load_cube(path: &Path, layout: EnvLayout, size: u32) -> Result<EnvInput> {
    let src = mobivis_io::read_environment(path, &ReadOptions::default(), layout)?;
    Ok(cube_of(src, size))
}

/// The cube of side `size` and the source's SH9 ([`EnvInput`]).
pub(crate) fn cube_of(src: EnvSource, size: u32) -> EnvInput {
    let (cube, sh9) = match src {
        EnvSource::Equirect(img) => (cpu::equirect_to_cubemap(&img, size), cpu::project_sh9_equirect(&img)),
        EnvSource::Cube(c) => (cpu::cubemap_resample(&c, size), cpu::project_sh9(&c)),
    };
    EnvInput { cube: cpu::build_mips(&cube), sh9 }
}

/// A progress line on stderr (`indicatif`), hidden when stderr is not a terminal.
fn progress(steps: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(steps);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {msg}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix("baking");
    bar
}

/// Runs every step of the bake on the GPU (or the CPU reference).
pub(crate) fn bake(input: &EnvInput, p: &BakeParams, gpu: Option<&Gpu>) -> Result<Baked> {
    let cube = &input.cube;
    let steps = 1 + p.lambert as u64 + p.ggx as u64 * 2 + (!p.phong.is_empty()) as u64;
    let bar = progress(steps);
    let mut seconds = Vec::new();
    let mut timed = |name: &'static str, bar: &indicatif::ProgressBar, t: Instant| {
        seconds.push((name, t.elapsed().as_secs_f64()));
        bar.set_message(name);
        bar.inc(1);
    };
    let t = Instant::now();
    let radiance = input.sh9;
    let irradiance_sh = cpu::irradiance_sh9(&radiance);
    let (min_raw, _) = cpu::min_irradiance(&irradiance_sh, 4096);
    let (windowed, cutoff) = cpu::window_sh9(&irradiance_sh, cpu::ShWindow::Auto, 4096);
    let (min_win, _) = cpu::min_irradiance(&windowed, 4096);
    // The window is a per-band scale, so the radiance coefficients take the same one.
    let (sh9, sh_cutoff) = if p.sh_window && cutoff.is_finite() {
        (cpu::window_sh9(&radiance, cpu::ShWindow::Sinc4 { cutoff }, 0).0, Some(cutoff))
    } else {
        (radiance, None)
    };
    timed("sh9", &bar, t);
    let baked = match gpu {
        Some(gpu) => {
            let pre = EnvPrefilter::new(gpu)?;
            let (residual, lights) = cpu::split_lights(cube);
            let src = GpuEnvironment::upload(gpu, cube, &residual, &lights)?;
            let irradiance = if p.lambert {
                let t = Instant::now();
                let e = pre.lambert(gpu, &src, p.irradiance_size, p.samples)?;
                timed("lambert", &bar, t);
                Some(e)
            } else {
                None
            };
            let (ggx, dfg) = if p.ggx {
                let t = Instant::now();
                let g = pre.ggx(gpu, &src, p.size, p.mips, p.samples)?;
                timed("ggx", &bar, t);
                let t = Instant::now();
                let d = pre.dfg(gpu, &src, p.dfg_size, p.samples)?;
                timed("dfg", &bar, t);
                (Some(g), Some(d))
            } else {
                (None, None)
            };
            let phong = if p.phong.is_empty() {
                Vec::new()
            } else {
                let t = Instant::now();
                let lobes = pre.phong(gpu, &src, p.irradiance_size, &p.phong, p.samples)?;
                timed("phong", &bar, t);
                p.phong.iter().copied().zip(lobes).collect()
            };
            (irradiance, ggx, dfg, phong, "gpu")
        }
        None => {
            let irradiance = p.lambert.then(|| {
                let t = Instant::now();
                let e = cpu::lambert_irradiance(cube, p.irradiance_size);
                timed("lambert", &bar, t);
                e
            });
            let (ggx, dfg) = if p.ggx {
                let t = Instant::now();
                let g = cpu::ggx_prefilter(cube, p.size, p.mips as usize, p.samples);
                timed("ggx", &bar, t);
                let t = Instant::now();
                let d = cpu::dfg_lut(p.dfg_size, p.samples);
                timed("dfg", &bar, t);
                (Some(g), Some(d))
            } else {
                (None, None)
            };
            let phong = if p.phong.is_empty() {
                Vec::new()
            } else {
                let t = Instant::now();
                let lobes = cpu::phong_lobes(cube, p.irradiance_size, &p.phong);
                timed("phong", &bar, t);
                p.phong.iter().copied().zip(lobes).collect()
            };
            (irradiance, ggx, dfg, phong, "cpu")
        }
    };
    bar.finish_and_clear();
    let (irradiance, ggx, dfg, phong, path) = baked;
    Ok(Baked { sh9, sh_cutoff, min_irradiance: (min_raw, min_win), irradiance, ggx, dfg, phong, path, seconds })
}

fn ktx_format_name(f: Ktx2Format) -> &'static str {
    match f {
        Ktx2Format::Rgba16Float => "rgba16f",
        Ktx2Format::Rg11b10Ufloat => "rg11b10",
        Ktx2Format::Rgb9e5Ufloat => "rgb9e5",
        Ktx2Format::Bc6hUfloat => "bc6h",
        _ => "other",
    }
}

/// Writes the bake into `out` atomically ([`crate::outdir::write_folder`]).
pub(crate) fn write(out: &Path, b: &Baked, p: &BakeParams, format: Ktx2Format, source: &str) -> Result<()> {
    crate::outdir::write_folder(out, "manifest.json", "an environment bake", |tmp| {
        let fname = ktx_format_name(format);
        let mut outputs = Vec::new();
        if let Some(e) = &b.irradiance {
            write_cube(&tmp.join("irradiance.ktx2"), e, format)?;
            outputs.push(json!({"file": "irradiance.ktx2", "brdf": "lambert", "quantity": "irradiance E(n)",
                "size": e.size(), "mips": 1, "format": fname, "method": "exact sum over the source mip of side min(32, size)"}));
        }
        if let Some(g) = &b.ggx {
            write_cube(&tmp.join("ggx.ktx2"), g, format)?;
            let rough: Vec<f32> = (0..g.mip_count())
                .map(|m| if g.mip_count() > 1 { m as f32 / (g.mip_count() - 1) as f32 } else { 0.0 })
                .collect();
            outputs.push(json!({"file": "ggx.ktx2", "brdf": "ggx", "quantity": "split-sum prefiltered radiance (N = V = R)",
                "size": g.size(), "mips": g.mip_count(), "roughness_per_mip": rough, "roughness": "perceptual, alpha = roughness^2",
                "format": fname, "samples": p.samples, "filtered_importance_sampling": true}));
        }
        if let Some(d) = &b.dfg {
            mobivis_io::write_ktx2_2d(
                &tmp.join("dfg.ktx2"),
                p.dfg_size,
                p.dfg_size,
                mobivis_io::Texels2d::Rg(d),
                Ktx2Format::Rg16Float,
            )?;
            outputs.push(json!({"file": "dfg.ktx2", "brdf": "ggx-dfg", "format": "rg16f", "size": p.dfg_size, "samples": p.samples,
                "layout": "x = n.v ((i + 0.5) / size), y = perceptual roughness ((j + 0.5) / size, row 0 smoothest); (R, G) = (scale, bias) of F0",
                "visibility": "Smith GGX height-correlated"}));
        }
        for (e, cube) in &b.phong {
            let name = format!("phong_{e}.ktx2");
            write_cube(&tmp.join(&name), cube, format)?;
            outputs
                .push(json!({"file": name, "brdf": "phong", "exponent": e, "lobe": "(n + 1) / (2 pi) max(0, r.l)^n",
                "size": cube.size(), "mips": 1, "format": fname, "samples": p.samples}));
        }
        let manifest = json!({
            "mobivis_env": 1,
            "source": source,
            "path": b.path,
            "convention": CONVENTION,
            "sh9": b.sh9.coeffs,
            "sh_window": b.sh_cutoff.map(|c| json!({"kind": "sigma4-sinc", "cutoff_bands": c})),
            "min_irradiance": {"unwindowed": b.min_irradiance.0, "windowed": b.min_irradiance.1},
            "options": {"size": p.size, "mips": p.mips, "samples": p.samples, "phong": p.phong, "ggx": p.ggx,
                        "sh_window": p.sh_window, "irradiance_size": p.irradiance_size, "dfg_size": p.dfg_size, "format": fname},
            "outputs": outputs,
        });
        mobivis_io::atomic_write(&tmp.join("manifest.json"), serde_json::to_string_pretty(&manifest)?.as_bytes())?;
        Ok(())
    })
}

pub(crate) fn params(a: &BakeEnvArgs) -> Result<BakeParams> {
    check_size("--size", a.size, 4096)?;
    check_size("--irradiance-size", a.irradiance_size, 1024)?;
    check_size("--dfg-size", a.dfg_size, 1024)?;
    if a.samples == 0 || a.samples > 1 << 20 {
        return Err(bad(format!("--samples {}: expected 1 to 1048576", a.samples)));
    }
    if a.mips == 0 || a.mips > a.size.ilog2() + 1 {
        return Err(bad(format!("--mips {}: expected 1 to {} for --size {}", a.mips, a.size.ilog2() + 1, a.size)));
    }
    let phong = match &a.phong {
        Some(s) => {
            let v = parse_list("--phong", s, 1, 16)?;
            if v.iter().any(|&e| !(0.0..=100_000.0).contains(&e)) {
                return Err(bad(format!("--phong '{s}': exponents must be between 0 and 100000")));
            }
            v
        }
        None => Vec::new(),
    };
    Ok(BakeParams {
        size: a.size,
        mips: a.mips,
        samples: a.samples,
        phong,
        ggx: !a.no_ggx,
        lambert: true,
        sh_window: a.sh_window,
        irradiance_size: a.irradiance_size,
        dfg_size: a.dfg_size,
    })
}

pub(crate) fn run_bake(a: &BakeEnvArgs) -> Result<()> {
    let p = params(a)?;
    let format = parse_format(&a.format)?;
    let layout = parse_layout(&a.layout)?;
    let t = Instant::now();
    let input = load_cube(&a.input, layout, p.size)?;
    println!(
        "{}: {}² cube with {} mips ({:.2} s)",
        a.input.display(),
        input.cube.size(),
        input.cube.mip_count(),
        t.elapsed().as_secs_f64()
    );
    let gpu = if a.cpu { None } else { Some(Gpu::from_env()?) };
    if let Some(g) = &gpu {
        let c = g.capabilities();
        println!("gpu: {} ({}, tier {})", c.adapter, c.backend, c.tier);
    }
    let b = bake(&input, &p, gpu.as_ref())?;
    for (name, s) in &b.seconds {
        println!("{name:<10} {s:>8.3} s ({})", b.path);
    }
    println!("min irradiance: {:.4} unwindowed, {:.4} windowed", b.min_irradiance.0, b.min_irradiance.1);
    write(&a.output, &b, &p, format, &a.input.display().to_string())?;
    println!("wrote {}", a.output.display());
    Ok(())
}

/// The environment of the demo: a procedural sky.
pub(crate) fn demo_sky() -> HdrImage {
    mobivis_data::synthetic::sky(512)
}

/// Options of `mobivis bench env`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct BenchEnvArgs {
    /// Environment map (default: the procedural sky).
    pub(crate) input: Option<PathBuf>,
    /// Side of the GGX cube.
    #[arg(long, default_value_t = 256)]
    pub(crate) size: u32,
    /// GGX mip levels.
    #[arg(long, default_value_t = 5)]
    pub(crate) mips: u32,
    /// Samples per texel.
    #[arg(long, default_value_t = 1024)]
    pub(crate) samples: u32,
    /// Side of the DFG table.
    #[arg(long, default_value_t = 128)]
    pub(crate) dfg_size: u32,
    /// Skip the CPU path (it takes minutes at full size on two cores).
    #[arg(long)]
    pub(crate) no_cpu: bool,
    /// Write the bench JSON here.
    #[arg(long, value_name = "OUT.json")]
    pub(crate) json: Option<PathBuf>,
}

/// Taps of the benchmark job: SH9 over the source, GGX over every level
/// (one tap per mirror texel, `samples` per importance-sampled texel, the
/// source mip's texels where a level is an exact sum), the DFG table.
fn job_taps(p: &BakeParams, source_texels: u64) -> u64 {
    let ggx: u64 = (0..p.mips)
        .map(|m| {
            let s = (p.size >> m).max(1) as u64;
            let roughness = if p.mips > 1 { m as f32 / (p.mips - 1) as f32 } else { 0.0 };
            let per_texel = match mobivis_data::env::brute_force_side(roughness, p.samples, p.size) {
                _ if m == 0 => 1,
                Some(side) => 6 * (side as u64).pow(2),
                None => p.samples as u64,
            };
            6 * s * s * per_texel
        })
        .sum();
    source_texels + ggx + (p.dfg_size as u64).pow(2) * p.samples as u64
}

pub(crate) fn run_bench(a: &BenchEnvArgs) -> Result<()> {
    let p = BakeParams {
        size: a.size,
        mips: a.mips,
        samples: a.samples,
        phong: Vec::new(),
        ggx: true,
        lambert: false,
        sh_window: false,
        irradiance_size: 32,
        dfg_size: a.dfg_size,
    };
    check_size("--size", p.size, 4096)?;
    check_size("--dfg-size", p.dfg_size, 1024)?;
    if p.mips == 0 || p.mips > p.size.ilog2() + 1 || p.samples == 0 {
        return Err(bad("--mips and --samples must be positive (mips ≤ log2(size) + 1)"));
    }
    let cube = match &a.input {
        Some(path) => load_cube(path, EnvLayout::Auto, p.size)?,
        None => cube_of(EnvSource::Equirect(demo_sky()), p.size),
    };
    let source = a.input.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "procedural sky".into());
    let taps = job_taps(&p, 6 * (p.size as u64).pow(2));
    let gpu = Gpu::from_env()?;
    let caps = gpu.capabilities().clone();
    let mut runs = Vec::new();
    let mut measure = |name: &str, gpu: Option<&Gpu>| -> Result<f64> {
        let t = Instant::now();
        let b = bake(&cube, &p, gpu)?;
        let s = t.elapsed().as_secs_f64();
        let steps: Vec<String> = b.seconds.iter().map(|(n, s)| format!("{n} {s:.3} s")).collect();
        println!(
            "{name:<16} {s:>9.3} s  {taps:>12.3e} taps  {:>10.3e} taps/s  ({})",
            taps as f64 / s,
            steps.join(", ")
        );
        runs.push(json!({"name": name, "seconds": s, "ms_p50": s * 1e3, "ms_p95": s * 1e3, "frames": 1,
            "taps": taps, "taps_per_second": taps as f64 / s,
            "steps_seconds": b.seconds.iter().map(|(n, s)| json!({"step": n, "seconds": s})).collect::<Vec<_>>()}));
        Ok(s)
    };
    println!(
        "{source}: {}² × 6 cube, {} GGX mips at {} samples + SH9 + {}² DFG table; {} ({}, tier {})",
        p.size, p.mips, p.samples, p.dfg_size, caps.adapter, caps.backend, caps.tier
    );
    let g = measure("mobivis/env-gpu", Some(&gpu))?;
    if !a.no_cpu {
        let c = measure("mobivis/env-cpu", None)?;
        println!(
            "GPU path / CPU path: {:.3} (the ratio carries over to other machines better than the seconds)",
            g / c
        );
    }
    println!(
        "anchors: Filament's runtime GPU prefilter publishes 100–300 ms for this job on phone GPUs; cmft 6.0 s for one 256 Phong filter on 2012 hardware"
    );
    if let Some(path) = &a.json {
        let doc = json!({"bench": "env", "adapter": {"name": caps.adapter, "backend": caps.backend, "tier": caps.tier.to_string()},
            "source": source, "size": p.size, "mips": p.mips, "samples": p.samples, "dfg_size": p.dfg_size, "runs": runs});
        mobivis_io::atomic_write(path, serde_json::to_string_pretty(&doc)?.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// Options of `mobivis render env`.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct RenderEnvArgs {
    /// A folder written by `mobivis bake env`.
    pub(crate) bake: PathBuf,
    /// Output PNG.
    #[arg(short, long, value_name = "OUT.png")]
    pub(crate) output: PathBuf,
    /// Image width (height follows from the rows of spheres).
    #[arg(long, default_value_t = 768)]
    pub(crate) width: u32,
}

/// Reads a bake folder back and renders the sphere check image.
/// A folder written by `mobivis bake env`, its manifest read.
pub(crate) struct BakeDir {
    dir: PathBuf,
    manifest: PathBuf,
    /// The radiance SH9 of the manifest.
    pub(crate) sh9: Sh9,
    outputs: Vec<serde_json::Value>,
}

impl BakeDir {
    /// Reads `dir/manifest.json` (bad input when it is missing or broken).
    pub(crate) fn open(dir: &Path) -> Result<Self> {
        let manifest = dir.join("manifest.json");
        let text = std::fs::read_to_string(&manifest)
            .map_err(|e| bad(format!("{}: {e} (not a `mobivis bake env` folder?)", manifest.display())))?;
        let m: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("{}: {e}", manifest.display())))?;
        let sh: [[f32; 3]; 9] =
            serde_json::from_value(m["sh9"].clone()).map_err(|e| bad(format!("{}: sh9: {e}", manifest.display())))?;
        let outputs = m["outputs"].as_array().cloned().unwrap_or_default();
        Ok(BakeDir { dir: dir.to_path_buf(), manifest, sh9: Sh9 { coeffs: sh }, outputs })
    }

    /// The outputs of the manifest with this `brdf`.
    pub(crate) fn outputs<'a>(&'a self, brdf: &'a str) -> impl Iterator<Item = &'a serde_json::Value> + 'a {
        self.outputs.iter().filter(move |o| o["brdf"] == brdf)
    }

    /// The file of the first output with this `brdf`, if any.
    pub(crate) fn file(&self, brdf: &str) -> Option<PathBuf> {
        self.outputs(brdf).next().and_then(|o| o["file"].as_str()).map(|f| self.dir.join(f))
    }

    /// [`Self::file`], required: bad input naming the manifest when absent.
    pub(crate) fn required(&self, brdf: &str) -> Result<PathBuf> {
        self.file(brdf)
            .ok_or_else(|| bad(format!("{}: no {brdf} output (baked with --no-ggx?)", self.manifest.display())))
    }
}

pub(crate) fn render_bake_dir(dir: &Path, width: u32) -> Result<(u32, u32, Vec<u8>)> {
    let bake = BakeDir::open(dir)?;
    let sh9 = bake.sh9;
    let ggx = bake.file("ggx").map(|p| read_cube(&p)).transpose()?;
    let dfg = bake.file("ggx-dfg").map(|p| mobivis_io::read_ktx2_rg16f(&p)).transpose()?;
    let mut phong = Vec::new();
    for o in bake.outputs("phong") {
        if let (Some(f), Some(e)) = (o["file"].as_str(), o["exponent"].as_f64()) {
            phong.push((e as f32, read_cube(&dir.join(f))?));
        }
    }
    let background = match &ggx {
        Some(g) => g.level_cube(0),
        None => Cubemap::from_fn(4, |d| sh9.eval(d)),
    };
    let inputs = mobivis_bake::preview::PreviewInputs {
        sh9: &sh9,
        ggx: ggx.as_ref(),
        dfg: dfg.as_ref().map(|(w, _, t)| (*w, &t[..])),
        phong: &phong,
        background: &background,
    };
    let (h, px) = mobivis_bake::preview::render_spheres(&inputs, width);
    Ok((width.max(48), h, px))
}

pub(crate) fn run_render(a: &RenderEnvArgs) -> Result<()> {
    if a.output.extension().is_none_or(|e| !e.eq_ignore_ascii_case("png")) {
        return Err(bad(format!("{}: the output must be a .png file", a.output.display())));
    }
    if !(48..=8192).contains(&a.width) {
        return Err(bad(format!("--width {}: expected 48 to 8192", a.width)));
    }
    let (w, h, px) = render_bake_dir(&a.bake, a.width)?;
    mobivis_io::write_png(&a.output, w, h, &px)?;
    println!(
        "spheres: roughness 0…1 across; dielectric row, metal row, then the Phong lobes; wrote {}",
        a.output.display()
    );
    Ok(())
}
