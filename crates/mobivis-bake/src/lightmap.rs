//! HDR lightmaps: the static diffuse light of a scene baked per texel of
//! each mesh's second UV set (UV1), by Monte Carlo ray tracing against the
//! scene's triangles ([`Bvh`]).
//!
//! For the surface point `x` with normal `n` behind a texel, the lightmap
//! stores the irradiance
//!
//! ```text
//! E(x) = ∫_Ω+ L_env(ω) V(x, ω) (n·ω) dω  +  Σ_sun E_sun (n·l) V(x, l)
//! ```
//!
//! — the environment seen past the scene's own geometry (`V` = 1 where the
//! ray escapes; one bounce, no interreflection) plus the directional lights
//! with hard shadows. It is estimated with `samples` cosine-distributed
//! directions (Hammersley points rotated per texel, so `E = π/N Σ L V`),
//! which is exact for a constant, unoccluded environment. The
//! environment's brightest texels (at most [`MAX_BAKED_ENV_LIGHTS`], e.g. a
//! sun) are taken out of it and traced as lights with shadow rays, so they
//! cast shadows instead of noise. A surface then
//! reflects `diffuse / π · E`: its ambient occlusion and the shadows of the
//! scene are in the map. Texels that no triangle covers are filled from
//! their covered neighbours (dilation), so bilinear lookups at chart edges
//! never read black.

use glam::{Vec2, Vec3};
use mobivis_data::Cubemap;
use mobivis_data::mesh::Scene;
use rayon::prelude::*;

use crate::ao::{cosine_directions, hemisphere_rays};
use crate::bvh::Bvh;

pub use mobivis_data::mesh::Lightmap;

/// A directional light for the bake.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BakeSun {
    /// Unit direction towards the light.
    pub direction: Vec3,
    /// Irradiance on a surface facing it.
    pub color: Vec3,
}

/// At most this many of the environment's bright texels are baked as
/// lights with shadow rays ([`mobivis_data::env::extract_lights`]).
pub const MAX_BAKED_ENV_LIGHTS: usize = 16;

/// Knobs of [`bake_lightmaps`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LightmapOptions {
    /// Side of each mesh's lightmap. Default 128.
    pub size: u32,
    /// Rays per texel. Default 256.
    pub samples: u32,
    /// Ray origins are offset along the normal by this fraction of the
    /// scene's bounding-box diagonal (against self-intersection). Default 1e-4.
    pub bias: f32,
}

impl Default for LightmapOptions {
    fn default() -> Self {
        LightmapOptions { size: 128, samples: 256, bias: 1e-4 }
    }
}

/// The scene's triangles (all meshes) for ray casting.
pub fn scene_bvh(scene: &Scene) -> Bvh {
    Bvh::new(scene.meshes.iter().flat_map(crate::bvh::mesh_triangles).collect())
}

/// What the irradiance estimate of a point needs: the scene's triangles,
/// the environment (bright texels taken out), the lights, the cosine
/// directions and the self-intersection offset.
#[derive(Debug, Clone, Copy)]
pub struct Tracer<'a> {
    /// The scene's triangles.
    pub bvh: &'a Bvh,
    /// Environment radiance (level 0 is sampled).
    pub env: &'a Cubemap,
    /// Directional lights, traced with shadow rays.
    pub suns: &'a [BakeSun],
    /// Cosine-distributed directions around +Z.
    pub dirs: &'a [Vec3],
    /// Ray origins are offset along the normal by this distance.
    pub bias: f32,
}

impl Tracer<'_> {
    /// Irradiance at `p` with normal `n` (see the module docs), the
    /// directions rotated by `rotation` radians about the normal.
    pub fn irradiance(&self, p: Vec3, n: Vec3, rotation: f32) -> [f32; 3] {
        let origin = p + n * self.bias;
        let mut sum = Vec3::ZERO;
        for w in hemisphere_rays(n, self.dirs, rotation) {
            if !self.bvh.occluded(origin, w, f32::INFINITY) {
                sum += Vec3::from(self.env.sample(0, w));
            }
        }
        let mut e = sum * (std::f32::consts::PI / self.dirs.len().max(1) as f32);
        for s in self.suns {
            let l = s.direction.normalize();
            let nl = n.dot(l);
            if nl > 0.0 && !self.bvh.occluded(origin, l, f32::INFINITY) {
                e += s.color * nl;
            }
        }
        e.to_array()
    }
}

/// Bakes a lightmap for every mesh of `scene` that has UV1 (`None` for the
/// others) against the environment radiance `env` (level 0 is sampled) and
/// the directional lights `suns`. Deterministic: every texel uses its own
/// fixed rotation of the same point set.
pub fn bake_lightmaps(scene: &Scene, env: &Cubemap, suns: &[BakeSun], opts: &LightmapOptions) -> Vec<Option<Lightmap>> {
    // The environment's brightest texels (a sun) become lights with exact
    // shadow rays; sampled by the cosine rays they would be fireflies.
    let (residual, env_lights) = mobivis_data::env::extract_lights(env, MAX_BAKED_ENV_LIGHTS);
    let env = &residual;
    let mut all_suns = suns.to_vec();
    all_suns.extend(env_lights.iter().map(|l| BakeSun { direction: l.dir, color: Vec3::from(l.power) }));
    let suns = &all_suns[..];
    let bvh = scene_bvh(scene);
    let diag = scene.bounds().size().length().max(1e-6);
    let bias = opts.bias * diag;
    let dirs = cosine_directions(opts.samples.max(1));
    let tracer = Tracer { bvh: &bvh, env, suns, dirs: &dirs, bias };
    let size = opts.size.max(1);
    scene
        .meshes
        .iter()
        .map(|m| {
            let surface = uv1_surface(m, size)?;
            let texels: Vec<Option<[f32; 3]>> = surface
                .par_iter()
                .enumerate()
                .map(|(i, c)| {
                    let (p, nrm) = (*c)?;
                    // A fixed per-texel rotation (golden-ratio sequence) decorrelates neighbours.
                    let rot = (i as f32 * 0.618_034).fract() * std::f32::consts::TAU;
                    Some(tracer.irradiance(p, nrm, rot))
                })
                .collect();
            Some(Lightmap { width: size, height: size, texels: dilate(texels, size) })
        })
        .collect()
}

/// Generates a mesh's UV1 for a `size × size` lightmap with the `uvunwrap`
/// crate (charts grown within a normal cone, flattened by LSCM, packed with
/// `padding` empty texels around each): a copy of the mesh whose seam
/// vertices are duplicated (every attribute copied), with UV1 in `[0, 1]²`
/// (v down, the lightmap's rows; the atlas's square texels, its unused rows
/// left empty). Errors name what the unwrap refused.
pub fn generate_uv1(m: &mobivis_data::Mesh, size: u32, padding: u32) -> Result<mobivis_data::Mesh, String> {
    let positions: Vec<[f32; 3]> = m.positions.iter().map(|p| p.to_array()).collect();
    let input = uvunwrap::MeshInput::new(&positions, &m.indices);
    let opts = uvunwrap::Options {
        density: uvunwrap::Density::Auto { page_size: size },
        padding,
        ..uvunwrap::Options::default()
    };
    let atlas =
        uvunwrap::generate(&[input], &opts).map_err(|e| format!("mesh '{}': UV1 unwrap failed: {e}", m.name))?;
    if atlas.page_count > 1 {
        return Err(format!(
            "mesh '{}': its {} charts need {} pages of {size}²; use a larger lightmap or --per-vertex",
            m.name, atlas.chart_count, atlas.page_count
        ));
    }
    let out =
        atlas.meshes.into_iter().next().ok_or_else(|| format!("mesh '{}': the unwrap returned no mesh", m.name))?;
    // Every attribute of the new vertices, from the input vertex each came from.
    fn remap<T: Copy>(a: &[T], out: &uvunwrap::OutputMesh) -> Vec<T> {
        out.vertices.iter().map(|v| a[v.xref as usize]).collect()
    }
    let aspect = atlas.height as f32 / atlas.width.max(1) as f32;
    Ok(mobivis_data::Mesh {
        name: m.name.clone(),
        positions: remap(&m.positions, &out),
        normals: if m.normals.len() == m.positions.len() { remap(&m.normals, &out) } else { Vec::new() },
        tangents: m.tangents.as_deref().map(|t| remap(t, &out)),
        uv0: m.uv0.as_deref().map(|u| remap(u, &out)),
        uv1: Some(out.vertices.iter().map(|v| Vec2::new(v.uv[0], v.uv[1] * aspect)).collect()),
        colors: m.colors.as_deref().map(|c| remap(c, &out)),
        indices: out.indices,
        material: m.material,
    })
}

/// The scene with a generated UV1 ([`generate_uv1`], 2 texels of padding)
/// on every mesh that has none, and which meshes got one; `None` when every
/// mesh has its own.
pub fn with_generated_uv1(scene: &Scene, size: u32) -> Result<Option<(Scene, Vec<bool>)>, String> {
    if scene.meshes.iter().all(|m| m.uv1.is_some()) {
        return Ok(None);
    }
    let meshes: Vec<mobivis_data::Mesh> = scene
        .meshes
        .par_iter()
        .map(|m| if m.uv1.is_some() { Ok(m.clone()) } else { generate_uv1(m, size, 2) })
        .collect::<Result<_, _>>()?;
    let generated = scene.meshes.iter().map(|m| m.uv1.is_none()).collect();
    Ok(Some((Scene { meshes, ..scene.clone() }, generated)))
}

/// The surface point and unit normal behind each texel centre of a
/// `size × size` map on the mesh's UV1 (`None` for texels no triangle
/// covers; the last triangle wins), or `None` without UV1.
pub fn uv1_surface(m: &mobivis_data::Mesh, size: u32) -> Option<Vec<Option<(Vec3, Vec3)>>> {
    let uv1 = m.uv1.as_ref()?;
    let n = (size * size) as usize;
    let mut cover: Vec<Option<(usize, Vec3)>> = vec![None; n];
    for (ti, t) in m.indices.chunks_exact(3).enumerate() {
        let uv = [0, 1, 2].map(|k| uv1[t[k] as usize] * size as f32);
        let (lo, hi) = (uv[0].min(uv[1]).min(uv[2]), uv[0].max(uv[1]).max(uv[2]));
        let area = cross2(uv[1] - uv[0], uv[2] - uv[0]);
        if area.abs() < 1e-12 {
            continue;
        }
        let (x0, x1) = ((lo.x - 0.5).ceil().max(0.0) as u32, ((hi.x - 0.5).floor() as i64).min(size as i64 - 1));
        let (y0, y1) = ((lo.y - 0.5).ceil().max(0.0) as u32, ((hi.y - 0.5).floor() as i64).min(size as i64 - 1));
        for y in y0 as i64..=y1 {
            for x in x0 as i64..=x1 {
                let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let w0 = cross2(uv[1] - c, uv[2] - c) / area;
                let w1 = cross2(uv[2] - c, uv[0] - c) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 >= -1e-6 && w1 >= -1e-6 && w2 >= -1e-6 {
                    cover[(y as u32 * size + x as u32) as usize] = Some((ti, Vec3::new(w0, w1, w2)));
                }
            }
        }
    }
    Some(
        cover
            .iter()
            .map(|c| {
                let (ti, w) = (*c)?;
                let t = &m.indices[3 * ti..3 * ti + 3];
                let p = w.x * m.positions[t[0] as usize]
                    + w.y * m.positions[t[1] as usize]
                    + w.z * m.positions[t[2] as usize];
                let nrm =
                    (w.x * m.normals[t[0] as usize] + w.y * m.normals[t[1] as usize] + w.z * m.normals[t[2] as usize])
                        .normalize_or_zero();
                Some((p, if nrm == Vec3::ZERO { Vec3::Y } else { nrm }))
            })
            .collect(),
    )
}

fn cross2(a: Vec2, b: Vec2) -> f32 {
    a.x * b.y - a.y * b.x
}

/// Fills uncovered texels with the mean of their covered 8-neighbours, a
/// ring at a time (up to 8 rings), then whatever is left with the mean of
/// all covered texels.
pub fn dilate(mut t: Vec<Option<[f32; 3]>>, size: u32) -> Vec<[f32; 3]> {
    let s = size as i64;
    for _ in 0..8 {
        let prev = t.clone();
        let mut changed = false;
        for y in 0..s {
            for x in 0..s {
                if prev[(y * s + x) as usize].is_some() {
                    continue;
                }
                let (mut acc, mut k) = ([0.0f32; 3], 0);
                for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                    let (nx, ny) = (x + dx, y + dy);
                    if (0..s).contains(&nx)
                        && (0..s).contains(&ny)
                        && let Some(v) = prev[(ny * s + nx) as usize]
                    {
                        (0..3).for_each(|c| acc[c] += v[c]);
                        k += 1;
                    }
                }
                if k > 0 {
                    t[(y * s + x) as usize] = Some(acc.map(|a| a / k as f32));
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    let covered: Vec<[f32; 3]> = t.iter().flatten().copied().collect();
    let mean = if covered.is_empty() {
        [0.0; 3]
    } else {
        [0, 1, 2].map(|c| covered.iter().map(|v| v[c]).sum::<f32>() / covered.len() as f32)
    };
    t.into_iter().map(|v| v.unwrap_or(mean)).collect()
}

pub use mobivis_data::texel::{rgbm_decode, rgbm_encode};

#[cfg(test)]
mod tests {
    use super::*;
    use mobivis_data::mesh::{Material, Mesh};

    fn quad(y: f32, size: f32, up: bool) -> Mesh {
        let p = vec![
            Vec3::new(-size, y, -size),
            Vec3::new(size, y, -size),
            Vec3::new(size, y, size),
            Vec3::new(-size, y, size),
        ];
        let idx = if up { vec![0, 2, 1, 0, 3, 2] } else { vec![0, 1, 2, 0, 2, 3] };
        let mut m = Mesh::new("quad", p, idx);
        m.normals = vec![if up { Vec3::Y } else { -Vec3::Y }; 4];
        m.uv1 = Some(vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)]);
        m
    }

    fn scene(meshes: Vec<Mesh>) -> Scene {
        Scene { meshes, materials: vec![Material::default()], textures: Vec::new() }
    }

    #[test]
    fn open_sky_of_constant_radiance_gives_pi_l() {
        // White furnace: a floor under a constant sky L = 2 receives πL everywhere.
        let env = Cubemap::from_fn(4, |_| [2.0, 1.0, 0.5]);
        let maps = bake_lightmaps(
            &scene(vec![quad(0.0, 1.0, true)]),
            &env,
            &[],
            &LightmapOptions { size: 8, samples: 64, bias: 1e-4 },
        );
        let m = maps[0].as_ref().unwrap();
        for t in &m.texels {
            for (c, want) in t.iter().zip([2.0, 1.0, 0.5]) {
                assert!((c - std::f32::consts::PI * want).abs() < 1e-3 * want, "{t:?}");
            }
        }
    }

    #[test]
    fn a_roof_blocks_the_sky_and_the_sun() {
        // A floor under a much larger roof sees (almost) nothing of the sky:
        // a point at the centre under a roof of half-width a at height h
        // sees the sky only below the elevation atan(h / a): the unoccluded
        // fraction of E is sin²(atan(h/a)) = h²/(a² + h²) at the centre.
        let env = Cubemap::from_fn(4, |_| [1.0; 3]);
        let sun = [BakeSun { direction: Vec3::Y, color: Vec3::splat(5.0) }];
        let s = scene(vec![quad(0.0, 0.05, true), quad(0.1, 10.0, false)]);
        let maps = bake_lightmaps(&s, &env, &sun, &LightmapOptions { size: 4, samples: 4096, bias: 1e-5 });
        let m = maps[0].as_ref().unwrap();
        let want = std::f32::consts::PI * 0.01 / (100.0 + 0.01);
        for t in &m.texels {
            assert!((t[0] - want).abs() < 0.02, "{t:?} vs {want}");
        }
        // The roof faces down onto the sky below the horizon (the floor is
        // a speck): π L, and the sun above it does not reach it.
        for t in &maps[1].as_ref().unwrap().texels {
            assert!((t[0] - std::f32::consts::PI).abs() < 0.01 * std::f32::consts::PI, "{t:?}");
        }
    }

    #[test]
    fn rgbm_round_trips_within_a_step() {
        for e in [[0.0, 0.0, 0.0], [0.01, 0.02, 0.03], [1.0, 0.5, 0.25], [7.9, 3.0, 0.1], [20.0, 1.0, 1.0]] {
            let back = rgbm_decode(rgbm_encode(e, 8.0), 8.0);
            let m = e.iter().copied().fold(0.0f32, f32::max).min(8.0);
            for c in 0..3 {
                let want = e[c].min(8.0);
                assert!((back[c] - want).abs() <= m / 255.0 + 8.0 / 255.0 / 255.0 + 1e-6, "{e:?} → {back:?}");
            }
        }
    }
}
