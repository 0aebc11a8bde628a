//! Offline ambient occlusion for AR (Kán et al.: "add AO from an offline
//! rendering", for the virtual object and for a proxy of the real world):
//! per vertex, into a lightmap on UV1, and onto the ground plane the object
//! stands on.
//!
//! Every value is the cosine-weighted ambient access
//! `A(x) = 1/π ∫_Ω+ V(x, ω, R) (n·ω) dω` — 1 open, 0 fully occluded —
//! estimated with `rays` cosine-distributed directions (Hammersley points
//! lifted by Malley's method, rotated per point), rays of length `R`
//! (infinite by default) against the scene's triangles ([`Bvh`]), origins
//! offset along the normal against self-intersection.

use glam::Vec3;
use mobivis_data::mesh::Scene;
use rayon::prelude::*;

use crate::ao::{ambient_access, cosine_directions};
use crate::bvh::Bvh;
use crate::lightmap::{dilate, scene_bvh, uv1_surface};

/// Knobs of the AO bakes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AoBakeOptions {
    /// Rays per point.
    pub rays: u32,
    /// Ray length (occluders farther away do not count); infinite by default.
    pub radius: f32,
    /// Origin offset along the normal, as a fraction of the scene's
    /// bounding-box diagonal.
    pub bias: f32,
}

impl Default for AoBakeOptions {
    fn default() -> Self {
        AoBakeOptions { rays: 256, radius: f32::INFINITY, bias: 1e-4 }
    }
}

/// AO on the ground plane below an object: `size × size` texels covering
/// the square `[min.x, max.x] × [min.y, max.y]` of world (x, z) at height
/// `height`, row 0 at `min` z.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundAo {
    /// Texels per side.
    pub size: u32,
    /// The plane's height (world y).
    pub height: f32,
    /// Lower corner (x, z).
    pub min: glam::Vec2,
    /// Upper corner (x, z).
    pub max: glam::Vec2,
    /// Ambient access per texel, row-major.
    pub access: Vec<f32>,
}

impl GroundAo {
    /// Bilinear access at world (x, z); 1 outside the square.
    pub fn sample(&self, x: f32, z: f32) -> f32 {
        let s = self.size as f32;
        let u = (x - self.min.x) / (self.max.x - self.min.x) * s - 0.5;
        let v = (z - self.min.y) / (self.max.y - self.min.y) * s - 0.5;
        if !(-0.5..=s - 0.5).contains(&u) || !(-0.5..=s - 0.5).contains(&v) {
            return 1.0;
        }
        let (x0, y0) = (u.floor().max(0.0) as usize, v.floor().max(0.0) as usize);
        let (x1, y1) = ((x0 + 1).min(self.size as usize - 1), (y0 + 1).min(self.size as usize - 1));
        let (ax, ay) = ((u - x0 as f32).clamp(0.0, 1.0), (v - y0 as f32).clamp(0.0, 1.0));
        let n = self.size as usize;
        let at = |x: usize, y: usize| self.access[y * n + x];
        let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * ax;
        let bot = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * ax;
        top + (bot - top) * ay
    }
}

fn bias_of(bvh_scene: &Scene, opts: &AoBakeOptions) -> f32 {
    opts.bias * bvh_scene.bounds().size().length().max(1e-6)
}

/// A fixed per-point rotation (golden-ratio sequence) decorrelating
/// neighbours.
fn rotation(i: usize) -> f32 {
    (i as f32 * 0.618_034).fract() * std::f32::consts::TAU
}

/// The ambient access of points `(p, n)` against `bvh`.
pub fn access_at(bvh: &Bvh, points: &[(Vec3, Vec3)], opts: &AoBakeOptions, bias: f32) -> Vec<f32> {
    let dirs = cosine_directions(opts.rays.max(1));
    points
        .par_iter()
        .enumerate()
        .map(|(i, &(p, n))| ambient_access(bvh, p, n, opts.radius, &dirs, rotation(i), bias))
        .collect()
}

/// Per-vertex AO of every mesh (its vertex normals), against all of the
/// scene's triangles.
pub fn vertex_ao(scene: &Scene, opts: &AoBakeOptions) -> Vec<Vec<f32>> {
    let bvh = scene_bvh(scene);
    let bias = bias_of(scene, opts);
    scene
        .meshes
        .iter()
        .map(|m| {
            let pts: Vec<(Vec3, Vec3)> = m
                .positions
                .iter()
                .zip(&m.normals)
                .map(|(&p, &n)| (p, if n.length_squared() > 0.0 { n.normalize() } else { Vec3::Y }))
                .collect();
            access_at(&bvh, &pts, opts, bias)
        })
        .collect()
}

/// AO maps on UV1 (`size × size`, uncovered texels dilated from their
/// neighbours), `None` for meshes without UV1.
pub fn lightmap_ao(scene: &Scene, size: u32, opts: &AoBakeOptions) -> Vec<Option<Vec<f32>>> {
    let bvh = scene_bvh(scene);
    let bias = bias_of(scene, opts);
    let size = size.max(1);
    scene
        .meshes
        .iter()
        .map(|m| {
            let surface = uv1_surface(m, size)?;
            let covered: Vec<(usize, (Vec3, Vec3))> =
                surface.iter().enumerate().filter_map(|(i, s)| s.map(|s| (i, s))).collect();
            let pts: Vec<(Vec3, Vec3)> = covered.iter().map(|c| c.1).collect();
            let a = access_at(&bvh, &pts, opts, bias);
            let mut texels: Vec<Option<[f32; 3]>> = vec![None; (size * size) as usize];
            for ((i, _), v) in covered.iter().zip(a) {
                texels[*i] = Some([v; 3]);
            }
            Some(dilate(texels, size).into_iter().map(|t| t[0]).collect())
        })
        .collect()
}

/// The AO an object casts on the plane it stands on (its lowest point):
/// a square `extent` times the object's largest horizontal side, centred
/// under it, normal +Y; the plane itself occludes nothing.
pub fn ground_ao(scene: &Scene, size: u32, extent: f32, opts: &AoBakeOptions) -> GroundAo {
    let b = scene.bounds();
    let centre = glam::Vec2::new(0.5 * (b.min.x + b.max.x), 0.5 * (b.min.z + b.max.z));
    let half = 0.5 * extent.max(1.0) * (b.max.x - b.min.x).max(b.max.z - b.min.z).max(1e-6);
    ground_ao_in(scene, size, b.min.y, centre - glam::Vec2::splat(half), centre + glam::Vec2::splat(half), opts)
}

/// [`ground_ao`] over an explicit square of the plane `y = height`.
pub fn ground_ao_in(
    scene: &Scene,
    size: u32,
    height: f32,
    min: glam::Vec2,
    max: glam::Vec2,
    opts: &AoBakeOptions,
) -> GroundAo {
    let bvh = scene_bvh(scene);
    let bias = bias_of(scene, opts);
    let size = size.max(1);
    let pts: Vec<(Vec3, Vec3)> = (0..size * size)
        .map(|i| {
            let (x, y) = ((i % size) as f32 + 0.5, (i / size) as f32 + 0.5);
            let px = min.x + (max.x - min.x) * x / size as f32;
            let pz = min.y + (max.y - min.y) * y / size as f32;
            (Vec3::new(px, height, pz), Vec3::Y)
        })
        .collect();
    GroundAo { size, height, min, max, access: access_at(&bvh, &pts, opts, bias) }
}

/// The differential-rendering factor of the ground plane `y = height` over
/// the square `[min, max]` (world x, z): the irradiance a point of the plane
/// receives from `env` with the object there over the irradiance without it
/// — its AO and its shadows together. The environment's brightest texels
/// (a sun) are traced as lights with shadow rays, the rest with `rays`
/// cosine-distributed rays ([`crate::lightmap::Tracer`]).
pub fn ground_shadow(
    scene: &Scene,
    env: &mobivis_data::Cubemap,
    size: u32,
    height: f32,
    min: glam::Vec2,
    max: glam::Vec2,
    rays: u32,
) -> GroundAo {
    let (residual, lights) = mobivis_data::env::extract_lights(env, crate::lightmap::MAX_BAKED_ENV_LIGHTS);
    let suns: Vec<crate::lightmap::BakeSun> =
        lights.iter().map(|l| crate::lightmap::BakeSun { direction: l.dir, color: Vec3::from(l.power) }).collect();
    let dirs = cosine_directions(rays.max(1));
    let bvh = scene_bvh(scene);
    let empty = Bvh::new(Vec::new());
    let bias = 1e-4 * scene.bounds().size().length().max(1e-6);
    let with = crate::lightmap::Tracer { bvh: &bvh, env: &residual, suns: &suns, dirs: &dirs, bias };
    let without = crate::lightmap::Tracer { bvh: &empty, ..with };
    let size = size.max(1);
    let access = (0..size * size)
        .into_par_iter()
        .map(|i| {
            let (x, y) = ((i % size) as f32 + 0.5, (i / size) as f32 + 0.5);
            let p =
                Vec3::new(min.x + (max.x - min.x) * x / size as f32, height, min.y + (max.y - min.y) * y / size as f32);
            let rot = rotation(i as usize);
            let lum = |e: [f32; 3]| 0.2126 * e[0] + 0.7152 * e[1] + 0.0722 * e[2];
            let (a, b) = (lum(with.irradiance(p, Vec3::Y, rot)), lum(without.irradiance(p, Vec3::Y, rot)));
            if b > 0.0 { (a / b).clamp(0.0, 1.0) } else { 1.0 }
        })
        .collect();
    GroundAo { size, height, min, max, access }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mobivis_data::mesh::{Material, Mesh};

    fn scene(meshes: Vec<Mesh>) -> Scene {
        Scene { meshes, materials: vec![Material::default()], textures: Vec::new() }
    }

    /// A UV sphere of radius `r` at `c` (outward normals).
    fn sphere(c: Vec3, r: f32, n: u32) -> Mesh {
        let mut p = Vec::new();
        for j in 0..=n {
            let th = std::f32::consts::PI * j as f32 / n as f32;
            for i in 0..=2 * n {
                let ph = std::f32::consts::PI * i as f32 / n as f32;
                p.push(c + r * Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()));
            }
        }
        let row = 2 * n + 1;
        let mut idx = Vec::new();
        for j in 0..n {
            for i in 0..2 * n {
                let a = j * row + i;
                idx.extend_from_slice(&[a, a + row, a + 1, a + 1, a + row, a + row + 1]);
            }
        }
        let mut m = Mesh::new("sphere", p.clone(), idx);
        m.normals = p.iter().map(|q| (*q - c).normalize()).collect();
        m
    }

    fn quad(corners: [Vec3; 4], n: Vec3) -> Mesh {
        let mut m = Mesh::new("quad", corners.to_vec(), vec![0, 1, 2, 0, 2, 3]);
        m.normals = vec![n; 4];
        m
    }

    /// A point on a plane under a sphere: the sphere's form factor
    /// `cos θ · (r/d)²` is the occluded fraction.
    #[test]
    fn sphere_over_a_plane_occludes_its_form_factor() {
        let (r, d) = (1.0f32, 3.0f32);
        let s = scene(vec![sphere(Vec3::new(0.0, d, 0.0), r, 48)]);
        let opts = AoBakeOptions { rays: 16_384, ..Default::default() };
        // Directly below (θ = 0) and off to the side (θ = 45°: centre at
        // distance d from the point, so the point sits at x = −d·sin45°,
        // height d·cos45°).
        for theta in [0.0f32, 45f32.to_radians()] {
            let centre = Vec3::new(0.0, d, 0.0);
            let p = centre - d * Vec3::new(-theta.sin(), theta.cos(), 0.0);
            let g =
                ground_ao_in(&s, 1, p.y, glam::Vec2::new(p.x - 0.01, -0.01), glam::Vec2::new(p.x + 0.01, 0.01), &opts);
            let want = 1.0 - theta.cos() * (r / d).powi(2);
            assert!((g.access[0] - want).abs() < 0.006, "θ {theta}: {} vs {want}", g.access[0]);
        }
    }

    /// A mesh without UV1 gets one (uvunwrap): inside [0, 1]², no texel
    /// centre under two triangles, the triangles unchanged; and the AO baked
    /// on it is the closed form at every texel of a plane under a sphere
    /// (neither mesh has UV1): `1 − cos θ · (r/D)²` for the sphere's centre
    /// at distance `D`, angle `θ` from the normal.
    #[test]
    fn generated_uv1_bakes_the_closed_form() {
        let n = 12;
        let mut pos = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                pos.push(Vec3::new(-4.0 + 8.0 * i as f32 / n as f32, 0.0, -4.0 + 8.0 * j as f32 / n as f32));
            }
        }
        let mut idx = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let a = j * (n + 1) + i;
                idx.extend_from_slice(&[a, a + n + 1, a + 1, a + 1, a + n + 1, a + n + 2]);
            }
        }
        let mut plane = Mesh::new("plane", pos, idx);
        plane.normals = vec![Vec3::Y; plane.positions.len()];
        let (c, r) = (Vec3::new(0.5, 2.5, -0.3), 1.0);
        let s = scene(vec![plane, sphere(c, r, 24)]);
        let size = 64;
        let (u, generated) = crate::lightmap::with_generated_uv1(&s, size).unwrap().unwrap();
        assert_eq!(generated, vec![true, true]);
        for (m, orig) in u.meshes.iter().zip(&s.meshes) {
            let uv = m.uv1.as_ref().unwrap();
            assert!(uv.iter().all(|t| (0.0..=1.0).contains(&t.x) && (0.0..=1.0).contains(&t.y)), "{}", m.name);
            assert_eq!(m.indices.len(), orig.indices.len());
            for (t, o) in m.indices.chunks_exact(3).zip(orig.indices.chunks_exact(3)) {
                for k in 0..3 {
                    assert_eq!(
                        m.positions[t[k] as usize], orig.positions[o[k] as usize],
                        "{}: triangle changed",
                        m.name
                    );
                }
            }
            // No texel centre strictly inside two triangles.
            let mut hits = vec![0u8; (size * size) as usize];
            for t in m.indices.chunks_exact(3) {
                let q = [0, 1, 2].map(|k| uv[t[k] as usize] * size as f32);
                let area = (q[1] - q[0]).perp_dot(q[2] - q[0]);
                for y in 0..size {
                    for x in 0..size {
                        let p = glam::Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                        let w = [
                            (q[1] - p).perp_dot(q[2] - p),
                            (q[2] - p).perp_dot(q[0] - p),
                            (q[0] - p).perp_dot(q[1] - p),
                        ]
                        .map(|v| v / area);
                        if area.abs() > 1e-9 && w.iter().all(|&v| v > 1e-3) {
                            hits[(y * size + x) as usize] += 1;
                        }
                    }
                }
            }
            assert!(hits.iter().all(|&h| h <= 1), "{}: charts overlap", m.name);
        }
        let maps = lightmap_ao(&u, size, &AoBakeOptions { rays: 1024, ..Default::default() });
        let surface = crate::lightmap::uv1_surface(&u.meshes[0], size).unwrap();
        let mut errs = Vec::new();
        for (texel, s) in surface.iter().enumerate() {
            let Some((p, _)) = s else { continue };
            let v = c - *p;
            let want = 1.0 - (v.y / v.length()) * (r / v.length()).powi(2);
            errs.push((maps[0].as_ref().unwrap()[texel] - want).abs());
        }
        let mean = errs.iter().sum::<f32>() / errs.len() as f32;
        let max = errs.iter().copied().fold(0.0, f32::max);
        eprintln!("generated UV1: {} texels, AO error mean {mean:.4} max {max:.4}", errs.len());
        assert!(errs.len() > 1000 && mean < 0.01 && max < 0.06, "{} texels: mean {mean} max {max}", errs.len());
    }

    /// An open plane is not occluded at all; the inside corner of a box
    /// (floor point where two walls meet) keeps a quarter, one wall half.
    #[test]
    fn plane_wall_and_corner() {
        let big = 100.0;
        let floor = quad(
            [Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.0, 0.0, big), Vec3::new(big, 0.0, big), Vec3::new(big, 0.0, 0.0)],
            Vec3::Y,
        );
        let wall_x = quad(
            [Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.0, big, 0.0), Vec3::new(0.0, big, big), Vec3::new(0.0, 0.0, big)],
            Vec3::X,
        );
        let wall_z = quad(
            [Vec3::new(0.0, 0.0, 0.0), Vec3::new(big, 0.0, 0.0), Vec3::new(big, big, 0.0), Vec3::new(0.0, big, 0.0)],
            Vec3::Z,
        );
        let opts = AoBakeOptions { rays: 4096, ..Default::default() };
        let open = vertex_ao(&scene(vec![floor.clone()]), &opts);
        assert!(open[0].iter().all(|&a| (a - 1.0).abs() < 1e-6), "{:?}", open[0]);
        let probe = |walls: Vec<Mesh>| {
            let s = scene(walls);
            let bvh = scene_bvh(&s);
            access_at(&bvh, &[(Vec3::new(1e-3, 0.0, 1e-3), Vec3::Y)], &opts, 1e-4)[0]
        };
        // One wall, long in both directions along z.
        let long_wall = quad(
            [Vec3::new(0.0, 0.0, -big), Vec3::new(0.0, big, -big), Vec3::new(0.0, big, big), Vec3::new(0.0, 0.0, big)],
            Vec3::X,
        );
        let one = probe(vec![floor.clone(), long_wall]);
        assert!((one - 0.5).abs() < 0.01, "wall: {one}");
        let corner = probe(vec![floor, wall_x, wall_z]);
        assert!((corner - 0.25).abs() < 0.01, "corner: {corner}");
    }

    /// Under a sun straight overhead a sphere shadows the disc below it
    /// (ratio = the sky's share) and leaves the far ground lit.
    #[test]
    fn ground_shadow_falls_below_the_sun() {
        let s = scene(vec![sphere(Vec3::new(0.0, 2.0, 0.0), 1.0, 24)]);
        let env = mobivis_data::Cubemap::from_fn(16, |d| if d.y > 0.99 { [5000.0; 3] } else { [0.1; 3] });
        let g = ground_shadow(&s, &env, 16, 0.0, glam::Vec2::splat(-4.0), glam::Vec2::splat(4.0), 256);
        let centre = g.sample(0.0, 0.0);
        let far = g.sample(3.7, 3.7);
        assert!(centre < 0.2 && far > 0.95, "centre {centre}, far {far}");
    }

    /// The sphere's own vertices are unoccluded by it (convex).
    #[test]
    fn a_convex_object_does_not_occlude_itself() {
        let s = scene(vec![sphere(Vec3::ZERO, 1.0, 16)]);
        let ao = vertex_ao(&s, &AoBakeOptions { rays: 256, ..Default::default() });
        let mean = ao[0].iter().sum::<f32>() / ao[0].len() as f32;
        assert!(mean > 0.995, "{mean}");
    }
}
