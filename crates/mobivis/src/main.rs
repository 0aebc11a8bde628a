//! `mobivis` — the command-line tool. Thin: parsing and printing only; the
//! work lives in the libraries.

mod ao;
mod ar;
mod bake_ao;
mod bake_volume;
mod bench;
mod capture;
mod demo;
mod drag;
mod env;
mod errors;
mod info;
mod mpr;
mod outdir;
mod render;
mod room;
mod scene;
mod serve;
mod view;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// High-quality volume rendering for weak GPUs, headless servers and browsers.
#[derive(Debug, Parser)]
#[command(name = "mobivis", version, about, long_about = None)]
#[command(
    after_help = "Environment: MOBIVIS_BACKEND=auto|vulkan|gl|metal|dx12, MOBIVIS_TIER=auto|full|mobile|minimal, \
MOBIVIS_DATA=folder of the real datasets (default: the nearest shared/data in the working folder or a parent).\nExit codes: 0 ok, 2 bad input or usage, 1 other failure."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the GPU capability report (adapter, backend, tier, limits, formats) and the datasets folder.
    Info {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Offline precompute: image-based lighting from an HDR environment.
    Bake {
        #[command(subcommand)]
        what: BakeWhat,
    },
    /// Render something to a PNG.
    Render {
        #[command(subcommand)]
        what: RenderWhat,
    },
    /// HDR environment capture with a phone: `capture MANIFEST -o ENV.exr` merges frames (LDR → HDR, exposure
    /// and alignment correction); `capture synth ENV -o DIR` renders virtual frames from a panorama.
    Capture(Box<capture::CaptureArgs>),
    /// Render the built-in datasets in every mode and print what it took.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "mobivis-demo")]
        out: PathBuf,
        /// Image size WxH.
        #[arg(long, default_value = "384x384")]
        size: String,
    },
    /// The render server: streams volumes to phone browsers over HTTP + WebSocket (prints the URL to open).
    Serve(Box<serve::ServeArgs>),
    /// Benchmarks: a table for people and JSON for machines.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Debug, Subcommand)]
enum BakeWhat {
    /// SH9 irradiance, Lambert / Phong / GGX prefiltered cubes and the DFG table, as KTX2 + manifest.json.
    Env(env::BakeEnvArgs),
    /// A GPU-ready volume (NAME.mvol: KTX2 texels + manifest.json) for a target device: layout, bits, block
    /// compression and resolution chosen under its memory budget.
    Volume(Box<bake_volume::BakeVolumeArgs>),
    /// Ray-traced ambient occlusion of a model per vertex or on UV1, and on the ground plane it stands on.
    Ao(Box<bake_ao::BakeAoArgs>),
    /// A static local cubemap of a scene (colour and opacity, tent mip chain) for soft shadows: KTX2 + manifest.json.
    Cubemap(Box<room::BakeCubemapArgs>),
}

#[derive(Debug, Subcommand)]
enum RenderWhat {
    /// Ray cast a volume (NRRD, NIfTI, MetaImage, DICOM folder, VTK, VTI, raw).
    Volume(Box<render::RenderVolumeArgs>),
    /// The check image of an environment bake: spheres (roughness × metallic, Phong lobes) lit by the baked maps.
    Env(env::RenderEnvArgs),
    /// A mesh (glTF, OBJ, PLY, OFF, Bézier teapot) with physically based deferred shading and image-based light.
    Scene(Box<scene::RenderSceneArgs>),
    /// A multiplanar reformat: one axis or oblique plane through a volume with a grey window.
    Mpr(Box<mpr::RenderMprArgs>),
    /// Screen-space ambient occlusion of a mesh (Crytek, Alchemy, HBAO, StarCraft II, GTAO), or its ray-traced reference.
    Ao(Box<ao::RenderAoArgs>),
    /// AR compositing: a model lit by a captured environment (SH9 + GGX, times its baked AO) over a photograph,
    /// the ground proxy's AO and shadow multiplied onto it (differential rendering).
    Ar(Box<ar::RenderArArgs>),
    /// A room (the built-in one with windows, or a scene) with its light's soft shadows: from the static local
    /// cubemap, shadow maps (PCF, PCSS), the hybrid of the two, or ray traced.
    Room(Box<room::RenderRoomArgs>),
}

#[derive(Debug, Subcommand)]
enum BenchWhat {
    /// Frame times of the volume ray caster.
    Volume(Box<bench::BenchVolumeArgs>),
    /// Seconds and taps per second of the environment bake, GPU path and CPU path.
    Env(env::BenchEnvArgs),
    /// Frame times and bytes read / written per frame of every G-buffer layout, transient and forward variants.
    Scene(Box<scene::BenchSceneArgs>),
    /// Every AO algorithm naive, optimized and progressive: frame time, speed-up and error against ray-traced AO.
    Ao(Box<ao::BenchAoArgs>),
    /// The render server on loopback: render + encode ms and KB per frame while dragging and when still,
    /// input-to-frame latency, and how many sessions each keep ≥ 10 fps (on 1 … N processes with --servers N).
    Remote(Box<serve::BenchRemoteArgs>),
    /// The seed's AR table: frame times of the AR composite for a cup (25.6K), the teapot (15.7K) and the dragon
    /// (200K triangles), AO bake times, and the capture's time per frame.
    Ar(Box<ar::BenchArArgs>),
    /// Soft shadows in a room: frame time of the local cubemap, PCF 5×5, PCSS and the hybrid, and each one's
    /// PSNR against the ray-traced area light (all pixels, the penumbra, the static scene alone).
    Shadows(Box<room::BenchShadowsArgs>),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info { json } => info::run(json),
        Command::Bake { what: BakeWhat::Env(a) } => env::run_bake(&a),
        Command::Bake { what: BakeWhat::Volume(a) } => bake_volume::run(&a),
        Command::Bake { what: BakeWhat::Ao(a) } => bake_ao::run(&a),
        Command::Bake { what: BakeWhat::Cubemap(a) } => room::run_bake(&a),
        Command::Render { what: RenderWhat::Volume(a) } => render::run(&a),
        Command::Render { what: RenderWhat::Env(a) } => env::run_render(&a),
        Command::Render { what: RenderWhat::Scene(a) } => scene::run_render(&a),
        Command::Render { what: RenderWhat::Ao(a) } => ao::run_render(&a),
        Command::Render { what: RenderWhat::Mpr(a) } => mpr::run(&a),
        Command::Render { what: RenderWhat::Ar(a) } => ar::run(&a),
        Command::Render { what: RenderWhat::Room(a) } => room::run_render(&a),
        Command::Capture(a) => capture::run(&a),
        Command::Demo { out, size } => demo::run(&out, &size),
        Command::Serve(a) => serve::run(&a),
        Command::Bench { what: BenchWhat::Volume(a) } => bench::run(&a),
        Command::Bench { what: BenchWhat::Env(a) } => env::run_bench(&a),
        Command::Bench { what: BenchWhat::Scene(a) } => scene::run_bench(&a),
        Command::Bench { what: BenchWhat::Ao(a) } => ao::run_bench(&a),
        Command::Bench { what: BenchWhat::Remote(a) } => serve::run_bench(&a),
        Command::Bench { what: BenchWhat::Ar(a) } => ar::run_bench(&a),
        Command::Bench { what: BenchWhat::Shadows(a) } => room::run_bench(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mobivis: error: {}", errors::one_line(&e));
            ExitCode::from(errors::exit_code(&e) as u8)
        }
    }
}
