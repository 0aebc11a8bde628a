//! Soft shadows from a static local cubemap (Bala & Lopez Mendez, ARM 2016):
//! the bake, the CPU twin of the run-time lookup, and the ray-traced
//! reference it is measured against.
//!
//! **Bake.** From a capture point `c` inside the static environment's
//! bounding box, each cube texel looks along its direction and stores the
//! colour of the first static surface met inside the box and its opacity
//! (alpha 1 for a wall, 0 where the ray leaves the box through an opening,
//! such as a window), averaged over 4 × 4 rays per texel, with a box-filtered
//! mip chain.
//!
//! **Lookup.** For a fragment `p` and a light at `L`, the fragment-to-light
//! ray `p + t·l` leaves the box at `H = p + t_H·l` (the box is the proxy of
//! the static geometry); the corrected lookup vector is `H − c`, so the
//! texel fetched is the one the bake saw at `H` — the equivalent of a shadow
//! ray from `p`. The shadow is the fetched alpha, the visibility `1 − α`.
//!
//! **Softening (the mip rule).** A spherical light of radius `R` seen from
//! `p` projects onto the occluder (at distance `t_H`) as a disc of radius
//! `r = t_H·R / |L − p|`: the penumbra is the mean transparency over that
//! disc. A bilinear fetch at a level spans two of its texels, so the level
//! whose two texels at `H` (seen from `c`, at distance `|H − c|`) span the
//! disc's diameter averages just that:
//!
//! ```text
//! lod = log2( 2r / (2 · θ_texel · |H − c|) ),   θ_texel = (2 / size) · m²
//! ```
//!
//! with `m` the largest component of the unit lookup vector (a texel's angle
//! shrinks towards a face's corners), clamped to the chain and sampled
//! trilinearly. The chain is a tent pyramid ([`tent_mips`]), whose texels
//! overlap, so an edge blurs about the same wherever it falls in a coarse
//! texel. Near the occluder the lookup is sharp, far from it soft, and the
//! penumbra's width grows linearly with `t_H` as a real one does. (On the
//! built-in room's floor, 60 × 60 points against the ray-traced light: this
//! rule on the tent chain gives a mean |visibility error| of 0.025; without
//! the bilinear ½, 0.107; a box chain 0.018 with the ½ and 0.068 without,
//! but its penumbra widths were off by 2× where an edge fell on a coarse
//! texel's border.)

use glam::Vec3;
use mobivis_data::Cubemap;
use mobivis_data::env::{Face, face_direction};
use mobivis_data::mesh::Scene;
use rayon::prelude::*;

use crate::bvh::Bvh;
pub use mobivis_data::local_cubemap::{LocalCubemap, Lookup, box_exit, sample_trilinear, shadow_lod};

/// The light a lit bake ([`bake_local_cubemap_lit`]) shades the cube's
/// colour with: the shading of [`render_room_cpu`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BakeLight {
    /// The spherical light's centre.
    pub light: Vec3,
    /// Its radius.
    pub radius: f32,
    /// Irradiance at distance 1, at normal incidence.
    pub intensity: f32,
    /// Constant fill irradiance.
    pub ambient: f32,
}

/// Bakes the local cubemap of the static `scene` seen from `position`, with
/// `bbox` as its proxy, `size²` texels per face (module docs); the colour is
/// the surfaces' base colour.
pub fn bake_local_cubemap(scene: &Scene, position: Vec3, bbox: (Vec3, Vec3), size: u32) -> LocalCubemap {
    bake_local_cubemap_lit(scene, position, bbox, size, None)
}

/// [`bake_local_cubemap`], with the colour the surfaces' radiance under
/// `light` where given (Lambertian, its visibility traced against the
/// static scene: one point of the light's disc per ray, stratified over the
/// texel's 16 rays): what local-corrected reflections show.
pub fn bake_local_cubemap_lit(
    scene: &Scene,
    position: Vec3,
    bbox: (Vec3, Vec3),
    size: u32,
    light: Option<&BakeLight>,
) -> LocalCubemap {
    let size = size.max(1);
    let tracer = SceneTracer::new(scene, &[]);
    let occ = light.map(|_| occluders(scene, &[]));
    let (lo, hi) = bbox;
    const SS: u32 = 4;
    // Per face: (colour, alpha) texels.
    type FaceTexels = (Vec<[f32; 3]>, Vec<[f32; 3]>);
    let faces: Vec<FaceTexels> = Face::ALL
        .par_iter()
        .map(|&face| {
            let texels: Vec<([f32; 3], [f32; 3])> = (0..size * size)
                .into_par_iter()
                .map(|i| {
                    let (x, y) = (i % size, i / size);
                    let mut colour = [0.0f32; 3];
                    let mut alpha = 0.0f32;
                    for j in 0..SS * SS {
                        let s = (x as f32 + ((j % SS) as f32 + 0.5) / SS as f32) / size as f32;
                        let t = (y as f32 + ((j / SS) as f32 + 0.5) / SS as f32) / size as f32;
                        let d = face_direction(face, s, t).normalize();
                        // Surfaces on the box itself count: a little beyond the exit.
                        let t_max = box_exit(position, d, lo, hi).map_or(f32::INFINITY, |t| t * 1.001 + 1e-4);
                        if let Some(h) = tracer.hit(position, d, t_max) {
                            let c = h.base_color.unwrap_or(glam::Vec4::ONE);
                            let e = match (light, &occ) {
                                (Some(l), Some(occ)) => {
                                    let p = position + h.t * d;
                                    let to = l.light - p;
                                    let nol = h.normal.dot(to.normalize());
                                    let direct = if nol > 0.0 {
                                        let q = disc_sample(l.light, l.radius, p, j, SS);
                                        let o = p + h.normal * 1e-3 * to.length().max(1.0);
                                        let (dq, len) = ((q - o).normalize(), (q - o).length());
                                        let seen = !occ.occluded(o, dq, len - 1e-4);
                                        l.intensity * nol / to.length_squared() * seen as u32 as f32
                                    } else {
                                        0.0
                                    };
                                    (direct + l.ambient) / std::f32::consts::PI
                                }
                                _ => 1.0,
                            };
                            for k in 0..3 {
                                colour[k] += c[k] * c.w * e;
                            }
                            alpha += c.w;
                        }
                    }
                    let n = (SS * SS) as f32;
                    (colour.map(|v| v / n), [alpha / n; 3])
                })
                .collect();
            texels.into_iter().unzip()
        })
        .collect();
    let mut colour: [Vec<[f32; 3]>; 6] = Default::default();
    let mut alpha: [Vec<[f32; 3]>; 6] = Default::default();
    for (i, (c, a)) in faces.into_iter().enumerate() {
        colour[i] = c;
        alpha[i] = a;
    }
    let cube = |faces| tent_mips(&Cubemap::from_levels(size, vec![faces]).expect("level 0 is sized"));
    LocalCubemap { position, bbox_min: lo, bbox_max: hi, colour: cube(colour), alpha: cube(alpha) }
}

/// Level 0 of `cube` with a mip chain down to 1×1 whose texels overlap:
/// each texel of level `m + 1` is its 4 × 4 neighbourhood in level `m`
/// weighted `[1, 3, 3, 1] / 8` per axis (a tent, clamped at the face's
/// edges; odd sides fall back to the 2 × 2 box). A box chain's texels tile
/// without overlap, so how wide an edge blurs at a level would depend on
/// where the edge falls in the coarser texel (up to 2×); the tent's
/// overlap makes it about the same everywhere.
pub fn tent_mips(cube: &Cubemap) -> Cubemap {
    let size = cube.size();
    let mut levels: Vec<[Vec<[f32; 3]>; 6]> = vec![Face::ALL.map(|f| cube.face(0, f).to_vec())];
    let mut s = size;
    while s > 1 {
        let d = (s / 2).max(1);
        let prev = levels.last().expect("level 0 exists");
        let next = Face::ALL.map(|face| {
            let src = &prev[face.index()];
            let at = |x: i64, y: i64| src[(y.clamp(0, s as i64 - 1) * s as i64 + x.clamp(0, s as i64 - 1)) as usize];
            (0..d * d)
                .map(|i| {
                    let (x, y) = ((i % d) as i64, (i / d) as i64);
                    let mut acc = [0.0f32; 3];
                    if s % 2 == 1 {
                        for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                            let t = at(2 * x + dx, 2 * y + dy);
                            (0..3).for_each(|k| acc[k] += 0.25 * t[k]);
                        }
                        return acc;
                    }
                    const W: [f32; 4] = [0.125, 0.375, 0.375, 0.125];
                    for (j, wy) in W.iter().enumerate() {
                        for (i, wx) in W.iter().enumerate() {
                            let t = at(2 * x - 1 + i as i64, 2 * y - 1 + j as i64);
                            (0..3).for_each(|k| acc[k] += wx * wy * t[k]);
                        }
                    }
                    acc
                })
                .collect()
        });
        levels.push(next);
        s = d;
    }
    Cubemap::from_levels(size, levels).expect("sizes are consistent")
}

/// The ray-traced reference: the fraction of a spherical light (centre
/// `light`, `radius`) that `p` (normal `n`) sees past `occluders`, over
/// `rays` stratified points of the light's disc as seen from `p`.
pub fn area_light_visibility(occluders: &Bvh, p: Vec3, n: Vec3, light: Vec3, radius: f32, rays: u32) -> f32 {
    let to = light - p;
    let dist = to.length();
    if dist <= radius {
        return 1.0;
    }
    let k = (rays.max(1) as f32).sqrt().ceil() as u32;
    let o = p + n * 1e-3 * dist.max(1.0);
    let mut seen = 0u32;
    for j in 0..k * k {
        let q = disc_sample(light, radius, p, j, k);
        let d = q - o;
        let len = d.length();
        if !occluders.occluded(o, d / len, len - 1e-4) {
            seen += 1;
        }
    }
    seen as f32 / (k * k) as f32
}

/// Point `j` of `k × k` stratified points of the disc of a spherical light
/// (centre `light`, `radius`) as seen from `p`: the strata of the unit
/// square through Shirley's concentric map.
fn disc_sample(light: Vec3, radius: f32, p: Vec3, j: u32, k: u32) -> Vec3 {
    let w = (light - p).normalize_or_zero();
    let u = if w.x.abs() < 0.9 { Vec3::X } else { Vec3::Y }.cross(w).normalize();
    let v = w.cross(u);
    let (a, b) = (2.0 * ((j % k) as f32 + 0.5) / k as f32 - 1.0, 2.0 * ((j / k) as f32 + 0.5) / k as f32 - 1.0);
    let (rr, phi) = if a.abs() > b.abs() {
        (a, std::f32::consts::FRAC_PI_4 * (b / a))
    } else if b != 0.0 {
        (b, std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (a / b))
    } else {
        (0.0, 0.0)
    };
    light + radius * rr * (phi.cos() * u + phi.sin() * v)
}

/// A BVH of every triangle of `scene` and of `extra` meshes.
pub fn occluders(scene: &Scene, extra: &[mobivis_data::Mesh]) -> Bvh {
    Bvh::new(scene.meshes.iter().chain(extra).flat_map(crate::bvh::mesh_triangles).collect())
}

/// Ray casting of a scene's meshes with their base colours (the bake, and
/// the CPU renders of `render room`): one BVH per mesh, so a hit knows its
/// material.
pub struct SceneTracer {
    bvhs: Vec<Bvh>,
    base_color: Vec<Option<glam::Vec4>>,
}

/// A [`SceneTracer`] hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceHit {
    /// Distance along the ray.
    pub t: f32,
    /// Unit face normal, facing the ray.
    pub normal: Vec3,
    /// The material's base colour (`None`: the mesh has no material).
    pub base_color: Option<glam::Vec4>,
}

impl SceneTracer {
    /// The meshes of `scene` and `extra` (which use `scene`'s materials).
    pub fn new(scene: &Scene, extra: &[mobivis_data::Mesh]) -> SceneTracer {
        let meshes: Vec<&mobivis_data::Mesh> = scene.meshes.iter().chain(extra).collect();
        SceneTracer {
            bvhs: meshes.iter().map(|m| Bvh::new(crate::bvh::mesh_triangles(m).collect())).collect(),
            base_color: meshes
                .iter()
                .map(|m| m.material.and_then(|k| scene.materials.get(k)).map(|mat| mat.base_color))
                .collect(),
        }
    }

    /// The nearest surface along unit `d` from `o` closer than `t_max`.
    pub fn hit(&self, o: Vec3, d: Vec3, t_max: f32) -> Option<SurfaceHit> {
        let mut best: Option<SurfaceHit> = None;
        for (i, b) in self.bvhs.iter().enumerate() {
            if let Some(h) = b.nearest(o, d, best.map_or(t_max, |h| h.t)) {
                let [a, b2, c] = b.triangle(h.triangle);
                let n = (b2 - a).cross(c - a).normalize_or_zero();
                let normal = if n.dot(d) > 0.0 { -n } else { n };
                best = Some(SurfaceHit { t: h.t, normal, base_color: self.base_color[i] });
            }
        }
        best
    }

    /// The nearest surface along unit `d` from `o`: distance, unit face
    /// normal (facing the ray) and base colour (0.8 grey without a material).
    pub fn nearest(&self, o: Vec3, d: Vec3) -> Option<(f32, Vec3, Vec3)> {
        let h = self.hit(o, d, f32::INFINITY)?;
        Some((h.t, h.normal, h.base_color.map_or(Vec3::splat(0.8), |c| c.truncate())))
    }
}

/// How a CPU render of a room shadows its light.
pub enum CpuShadows<'a> {
    /// The reference: `rays` stratified rays per pixel towards the light's
    /// disc, against every mesh.
    RayTraced {
        /// Everything that casts shadows.
        occluders: &'a Bvh,
        /// Rays per pixel.
        rays: u32,
    },
    /// The CPU twin of the local-cubemap lookup (static geometry only).
    Cubemap(&'a LocalCubemap),
}

/// A CPU render's camera and light.
#[derive(Debug, Clone, Copy)]
pub struct RoomView {
    /// Eye.
    pub eye: Vec3,
    /// Point looked at.
    pub target: Vec3,
    /// Vertical field of view, degrees.
    pub fov_y_deg: f32,
    /// The spherical light's centre.
    pub light: Vec3,
    /// Its radius.
    pub light_radius: f32,
    /// Its intensity: irradiance at distance 1, at normal incidence.
    pub intensity: f32,
    /// Constant fill light (irradiance) so shadowed surfaces are not black.
    pub ambient: f32,
}

impl RoomView {
    /// The unit view ray through the centre of every pixel of a `w × h`
    /// image, rows top to bottom (a pinhole with `fov_y_deg` and +Y up).
    pub fn pixel_rays(&self, w: u32, h: u32) -> Vec<Vec3> {
        let fwd = (self.target - self.eye).normalize();
        let right = fwd.cross(Vec3::Y).normalize();
        let up = right.cross(fwd);
        let tan = (self.fov_y_deg.to_radians() * 0.5).tan();
        let aspect = w as f32 / h.max(1) as f32;
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 + 0.5, (i / w) as f32 + 0.5);
                let ndc = (2.0 * x / w as f32 - 1.0, 1.0 - 2.0 * y / h as f32);
                (fwd + right * (ndc.0 * tan * aspect) + up * (ndc.1 * tan)).normalize()
            })
            .collect()
    }
}

/// Renders `w × h` pixels on the CPU: Lambertian surfaces lit by the
/// spherical light (inverse-square, `n·l`) times its visibility under
/// `shadows`, plus the fill light; sRGB-encoded RGBA8 rows (clamped; a
/// plain sky where no surface is met), and the light's visibility per pixel
/// (1 where no surface or facing away).
pub fn render_room_cpu(
    tracer: &SceneTracer,
    view: &RoomView,
    shadows: &CpuShadows<'_>,
    w: u32,
    h: u32,
) -> (Vec<u8>, Vec<f32>) {
    let px: Vec<([u8; 4], f32)> = view
        .pixel_rays(w, h)
        .into_par_iter()
        .map(|d| {
            // Through a window: a plain sky.
            let Some((t, n, albedo)) = tracer.nearest(view.eye, d) else { return ([150, 190, 235, 255], 1.0) };
            let p = view.eye + t * d;
            let to = view.light - p;
            let dist2 = to.length_squared();
            let nol = n.dot(to / dist2.sqrt());
            let vis = if nol <= 0.0 {
                1.0
            } else {
                match shadows {
                    CpuShadows::RayTraced { occluders, rays } => {
                        area_light_visibility(occluders, p, n, view.light, view.light_radius, *rays)
                    }
                    CpuShadows::Cubemap(c) => c.visibility(p, view.light, view.light_radius),
                }
            };
            let e = view.intensity * nol.max(0.0) / dist2 * vis + view.ambient;
            let c = albedo * e / std::f32::consts::PI;
            let enc = |v: f32| {
                let v = v.clamp(0.0, 1.0);
                let s = if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
                (s * 255.0).round() as u8
            };
            ([enc(c.x), enc(c.y), enc(c.z), 255], if nol <= 0.0 { 1.0 } else { vis })
        })
        .collect();
    (px.iter().flat_map(|p| p.0).collect(), px.iter().map(|p| p.1).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use mobivis_data::env::direction_face;
    use mobivis_data::synthetic::shadow_room;

    /// The texel (face, x, y) of direction `d` at mip 0.
    fn texel(d: Vec3, size: u32) -> (Face, u32, u32) {
        let (f, s, t) = direction_face(d);
        (f, ((s * size as f32) as u32).min(size - 1), ((t * size as f32) as u32).min(size - 1))
    }

    /// Local-corrected reflections off the floor against reflected rays
    /// traced through the room: where the traced ray meets a wall (on the
    /// box) the lookup sees the same opacity and colour, and where it leaves
    /// through a window the lookup sees the opening.
    #[test]
    fn corrected_reflections_see_what_a_traced_reflection_sees() {
        let room = shadow_room(true, false);
        let cube = bake_local_cubemap(&room.statics, room.capture, room.bbox, 128);
        let tracer = SceneTracer::new(&room.statics, &[]);
        let (lo, hi) = room.bbox;
        let mut rng = crate::capture::Rng::new(11);
        let (mut alpha_ok, mut colour_ok, mut walls, mut windows, n) = (0, 0, 0, 0, 6000);
        for _ in 0..n {
            // Eyes towards +Z, floor points towards the windowed −Z wall.
            let p = Vec3::new(rng.uniform(lo.x + 0.1, hi.x - 0.1), 0.0, rng.uniform(lo.z + 0.1, 0.0));
            let eye = Vec3::new(rng.uniform(-3.0, 3.0), rng.uniform(0.5, 2.8), rng.uniform(0.0, 3.9));
            let d = (p - eye).normalize();
            let r = Vec3::new(d.x, -d.y, d.z);
            let t_box = box_exit(p, r, lo, hi).unwrap();
            let traced = tracer.hit(p + r * 1e-4, r, t_box * 1.001 + 1e-3);
            let (want_c, want_a) = match traced {
                Some(h) => (h.base_color.unwrap().y, 1.0),
                None => (0.0, 0.0),
            };
            if want_a > 0.5 {
                walls += 1
            } else {
                windows += 1
            }
            let (c, a) = cube.reflection(p, r, 0.0).unwrap();
            alpha_ok += ((a - want_a).abs() < 0.5) as u32;
            colour_ok += ((c[1] - want_c).abs() < 0.05) as u32;
        }
        let (fa, fc) = (alpha_ok as f32 / n as f32, colour_ok as f32 / n as f32);
        eprintln!("{walls} reflections of walls, {windows} of windows: opacity agrees {fa:.3}, colour {fc:.3}");
        assert!(walls > 1000 && windows > 250, "the sample must see walls and windows");
        assert!(fa > 0.98 && fc > 0.95, "opacity agrees for {fa}, colour for {fc}");
    }

    /// The corrected vector names the texel that a ray traced from the
    /// fragment against the box's own geometry (its twelve triangles)
    /// reaches, seen from the capture point.
    #[test]
    fn the_corrected_vector_hits_the_texel_of_the_traced_ray() {
        let (lo, hi) = (Vec3::new(-4.0, 0.0, -3.0), Vec3::new(5.0, 3.0, 4.0));
        let c = Vec3::new(0.5, 1.2, -0.4);
        let corner = |i: u32| {
            Vec3::new(
                [lo.x, hi.x][i as usize & 1],
                [lo.y, hi.y][(i >> 1) as usize & 1],
                [lo.z, hi.z][(i >> 2) as usize & 1],
            )
        };
        let quads = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]];
        let tris: Vec<[Vec3; 3]> = quads
            .iter()
            .flat_map(|q| [[corner(q[0]), corner(q[1]), corner(q[2])], [corner(q[0]), corner(q[2]), corner(q[3])]])
            .collect();
        let walls = Bvh::new(tris);
        let size = 256;
        let mut rng = crate::capture::Rng::new(7);
        let mut same = 0;
        let n = 2000;
        for _ in 0..n {
            let p = Vec3::new(rng.uniform(lo.x, hi.x), rng.uniform(lo.y, hi.y), rng.uniform(lo.z, hi.z)) * 0.98;
            let l = Vec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            let t_box = box_exit(p, l, lo, hi).unwrap();
            let h = walls.nearest(p, l, 1e3).expect("inside the box every ray meets a wall");
            assert!((h.t - t_box).abs() < 1e-3 * h.t.max(1.0), "exit {t_box} vs traced {}", h.t);
            if texel(p + t_box * l - c, size) == texel(p + h.t * l - c, size) {
                same += 1;
            }
        }
        // Different texels only where the traced hit sits on a texel edge.
        assert!(same >= n * 995 / 1000, "{same} of {n}");
    }

    /// Through a fully open wall the floor sees the whole light; behind a
    /// solid wall none of it; and with windows the cubemap's visibility is
    /// the ray-traced one's within 0.05 on average along the floor.
    #[test]
    fn open_and_solid_walls_and_windows() {
        let floor: Vec<Vec3> =
            (0..40).map(|i| Vec3::new(-3.5 + 0.175 * i as f32, 0.0, -3.0 + 0.14 * i as f32)).collect();
        for (windows, open, want) in [(false, true, Some(1.0)), (false, false, Some(0.0)), (true, false, None)] {
            let room = shadow_room(windows, open);
            let cube = bake_local_cubemap(&room.statics, room.capture, room.bbox, 128);
            let bvh = occluders(&room.statics, &[]);
            let mut err = 0.0;
            for &p in &floor {
                let v = cube.visibility(p, room.light, room.light_radius);
                let r = area_light_visibility(&bvh, p, Vec3::Y, room.light, room.light_radius, 256);
                if let Some(w) = want {
                    // The traced rays exactly; the cubemap to 8 % at any
                    // point and 1 % on average (below): the filter's tails
                    // (tent pyramid, bilinear, trilinear) are wider than the
                    // light's disc and reach past the opening into the
                    // ceiling's band of the face (a 0.34 m disc 0.49 m below
                    // the opening's edge at lod 2.65 of a 128² face leaks 5.6 %).
                    assert!((v - w).abs() < 0.08 && (r - w).abs() < 1e-6, "{p}: cubemap {v}, traced {r}, want {w}");
                }
                err += (v - r).abs() / floor.len() as f32;
            }
            eprintln!("windows {windows}, open {open}: mean |cubemap − traced| {err:.4}");
            let bound = if want.is_some() { 0.01 } else { 0.05 };
            assert!(err < bound, "windows {windows}, open {open}: mean |cubemap − traced| {err}");
        }
    }

    /// The penumbra on the floor behind a window's edge widens with the
    /// distance from the occluder, as the mip rule says: its 10–90 % width
    /// in the cubemap's visibility is the traced one's within 25 %, at a
    /// near and a far edge of the lit patch.
    #[test]
    fn the_penumbra_widens_with_distance() {
        let room = shadow_room(true, false);
        let cube = bake_local_cubemap(&room.statics, room.capture, room.bbox, 256);
        let bvh = occluders(&room.statics, &[]);
        // Along z on the floor under the right window (x = 1.6): the patch's
        // near edge (the lintel's shadow... the sill's) and far edge.
        let width = |vis: &dyn Fn(Vec3) -> f32, z0: f32, z1: f32| {
            let n = 400;
            let zs: Vec<f32> = (0..=n).map(|i| z0 + (z1 - z0) * i as f32 / n as f32).collect();
            let v: Vec<f32> = zs.iter().map(|&z| vis(Vec3::new(1.6, 0.0, z))).collect();
            let (vmin, vmax) = (v.iter().copied().fold(1.0, f32::min), v.iter().copied().fold(0.0, f32::max));
            let at = |frac: f32| zs[v.iter().position(|&x| (x - vmin) >= frac * (vmax - vmin)).unwrap()];
            let at_rev = |frac: f32| zs[v.iter().rposition(|&x| (x - vmin) >= frac * (vmax - vmin)).unwrap()];
            // Rising edge if the patch starts inside the range, else falling.
            if v[0] < v[n] { (at(0.9) - at(0.1)).abs() } else { (at_rev(0.1) - at_rev(0.9)).abs() }
        };
        let cubemap = |p: Vec3| cube.visibility(p, room.light, room.light_radius);
        let traced = |p: Vec3| area_light_visibility(&bvh, p, Vec3::Y, room.light, room.light_radius, 1024);
        // The sill's edge (near the wall) and the lintel's (far).
        let (near_c, near_t) = (width(&cubemap, -3.6, -1.6), width(&traced, -3.6, -1.6));
        let (far_c, far_t) = (width(&cubemap, 0.0, 3.0), width(&traced, 0.0, 3.0));
        eprintln!("penumbra widths: near {near_c:.3} (traced {near_t:.3}), far {far_c:.3} (traced {far_t:.3})");
        assert!(far_t > 1.5 * near_t, "the traced penumbra widens: {near_t} → {far_t}");
        for (c, t) in [(near_c, near_t), (far_c, far_t)] {
            assert!((c / t - 1.0).abs() < 0.25, "cubemap {c} vs traced {t}");
        }
        // And the level grows by one per doubling of the occluder distance.
        let dir = Vec3::new(1.5, 0.9, -4.0);
        let (l1, l2) = (shadow_lod(1.0, 10.0, 0.6, dir, 256, 9), shadow_lod(2.0, 10.0, 0.6, dir, 256, 9));
        assert!((l2 - l1 - 1.0).abs() < 1e-4, "{l1} → {l2}");
    }
}
