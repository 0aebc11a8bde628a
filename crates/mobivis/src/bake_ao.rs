//! `mobivis bake ao MODEL -o OUT`: ray-traced ambient occlusion per vertex
//! or on UV1, and on the ground plane under the object.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use mobivis_bake::ao_bake::{AoBakeOptions, ground_ao, lightmap_ao, vertex_ao};
use serde_json::json;

use crate::errors::bad;

/// `mobivis bake ao`.
#[derive(Debug, Args)]
pub(crate) struct BakeAoArgs {
    /// Model (glTF, OBJ, PLY, OFF, Bézier teapot), y-up as `render scene` reads it.
    pub(crate) model: PathBuf,
    /// Output folder: manifest.json, vertex_ao.bin (f32 LE, every mesh's vertices in order) or
    /// lightmap_N.png, and ground.png with --ground (written through a sibling folder, atomically).
    #[arg(short, long, value_name = "OUT")]
    pub(crate) output: PathBuf,
    /// Rays per vertex / texel (cosine-distributed).
    #[arg(long, default_value_t = 256)]
    pub(crate) rays: u32,
    /// Per-vertex AO (the default).
    #[arg(long, conflicts_with = "lightmap")]
    pub(crate) per_vertex: bool,
    /// AO into a SIZE×SIZE lightmap per mesh on its UV1; meshes without one get a generated UV1 (uvunwrap), and
    /// the model with it is written as OUT/model.glb.
    #[arg(long, value_name = "SIZE")]
    pub(crate) lightmap: Option<u32>,
    /// Also bake the AO the object casts on the plane it stands on (the real-world proxy), ground.png.
    #[arg(long)]
    pub(crate) ground: bool,
    /// Side of the ground texture.
    #[arg(long, default_value_t = 256)]
    pub(crate) ground_size: u32,
    /// Side of the ground square, in object widths.
    #[arg(long, default_value_t = 3.0)]
    pub(crate) ground_extent: f32,
    /// Ray length in model units (occluders farther away do not count); default infinite.
    #[arg(long)]
    pub(crate) radius: Option<f32>,
    /// Tessellation of Bézier patches per side.
    #[arg(long, default_value_t = 16)]
    pub(crate) subdivisions: u32,
    /// Up axis of the model: y, z or auto.
    #[arg(long, default_value = "auto")]
    pub(crate) up: String,
}

fn grey_png(path: &Path, size: u32, access: &[f32]) -> Result<()> {
    let rgba: Vec<u8> = access
        .iter()
        .flat_map(|a| {
            let v = (a.clamp(0.0, 1.0) * 255.0).round() as u8;
            [v, v, v, 255]
        })
        .collect();
    mobivis_io::write_png(path, size, size, &rgba)?;
    Ok(())
}

/// Runs `mobivis bake ao`.
pub(crate) fn run(a: &BakeAoArgs) -> Result<()> {
    if !(1..=65_536).contains(&a.rays) {
        return Err(bad(format!("--rays {}: expected 1 to 65536", a.rays)));
    }
    if a.lightmap.is_some_and(|s| !(4..=4096).contains(&s)) || !(4..=4096).contains(&a.ground_size) {
        return Err(bad("--lightmap and --ground-size: expected 4 to 4096 texels"));
    }
    if !(1.0..=100.0).contains(&a.ground_extent) {
        return Err(bad(format!("--ground-extent {}: expected 1 to 100 object widths", a.ground_extent)));
    }
    if a.radius.is_some_and(|r| !(r.is_finite() && r > 0.0)) {
        return Err(bad("--radius: expected a positive length"));
    }
    let model = a.model.to_string_lossy().into_owned();
    let scene = crate::scene::load_model_file(&model, a.subdivisions, &a.up)?;
    let opts = AoBakeOptions { rays: a.rays, radius: a.radius.unwrap_or(f32::INFINITY), ..AoBakeOptions::default() };
    // Meshes without a UV1 (second UV set) get one for --lightmap; the
    // unwrapped model is written beside the maps, since they only fit it.
    let mut generated = vec![false; scene.meshes.len()];
    let scene = match a.lightmap {
        Some(size) => match mobivis_bake::lightmap::with_generated_uv1(&scene, size)
            .map_err(|e| bad(format!("{}: {e}", a.model.display())))?
        {
            Some((s, g)) => {
                generated = g;
                s
            }
            None => scene,
        },
        None => scene,
    };
    let t0 = Instant::now();
    let out = &a.output;
    let manifest = crate::outdir::write_folder(out, "manifest.json", "an AO bake", |tmp| {
        let mut meshes = Vec::new();
        let mut sum = 0f64;
        let mut count = 0usize;
        let mode;
        if let Some(size) = a.lightmap {
            mode = "lightmap";
            for (i, (m, map)) in scene.meshes.iter().zip(lightmap_ao(&scene, size, &opts)).enumerate() {
                let map = map.unwrap_or_default();
                let file = format!("lightmap_{i}.png");
                grey_png(&tmp.join(&file), size, &map)?;
                sum += map.iter().map(|&v| f64::from(v)).sum::<f64>();
                count += map.len();
                meshes.push(json!({"name": m.name, "vertices": m.positions.len(), "triangles": m.indices.len() / 3,
                                   "file": file, "size": size, "uv": 1,
                                   "uv1": if generated[i] { "generated" } else { "model" }}));
            }
            if generated.contains(&true) {
                mobivis_io::write_glb(&tmp.join("model.glb"), &scene)?;
            }
        } else {
            mode = "per-vertex";
            let ao = vertex_ao(&scene, &opts);
            let mut bytes = Vec::new();
            let mut offset = 0usize;
            for (m, v) in scene.meshes.iter().zip(&ao) {
                bytes.extend(v.iter().flat_map(|x| x.to_le_bytes()));
                sum += v.iter().map(|&x| f64::from(x)).sum::<f64>();
                count += v.len();
                meshes.push(json!({"name": m.name, "vertices": m.positions.len(), "triangles": m.indices.len() / 3,
                                   "offset": offset, "count": v.len()}));
                offset += v.len();
            }
            mobivis_io::atomic_write(&tmp.join("vertex_ao.bin"), &bytes)?;
        }
        let ground = if a.ground {
            let g = ground_ao(&scene, a.ground_size, a.ground_extent, &opts);
            grey_png(&tmp.join("ground.png"), g.size, &g.access)?;
            let min = g.access.iter().copied().fold(1f32, f32::min);
            Some(json!({"file": "ground.png", "size": g.size, "height": g.height, "min": [g.min.x, g.min.y],
                        "max": [g.max.x, g.max.y], "layout": "x → world x, rows → world z from min", "darkest": min}))
        } else {
            None
        };
        let manifest = json!({
            "mobivis_ao": 1,
            "model": a.model.display().to_string(),
            "mode": mode,
            "file": if mode == "per-vertex" { Some("vertex_ao.bin") } else { None },
            "quantity": "cosine-weighted ambient access, 1 = open",
            "rays": a.rays,
            "radius": a.radius,
            "up": "y",
            "meshes": meshes,
            "model_with_uv1": generated.contains(&true).then_some("model.glb"),
            "ground": ground,
            "mean_access": if count > 0 { sum / count as f64 } else { 1.0 },
            "seconds": t0.elapsed().as_secs_f64(),
        });
        mobivis_io::atomic_write(&tmp.join("manifest.json"), serde_json::to_string_pretty(&manifest)?.as_bytes())?;
        Ok(manifest)
    })?;
    println!(
        "{}: {} AO of {} triangles with {} rays in {:.2} s (mean access {:.3}){} → {}",
        a.model.display(),
        manifest["mode"].as_str().unwrap_or(""),
        scene.triangle_count(),
        a.rays,
        t0.elapsed().as_secs_f64(),
        manifest["mean_access"].as_f64().unwrap_or(1.0),
        if a.ground { ", ground" } else { "" },
        out.display()
    );
    Ok(())
}
