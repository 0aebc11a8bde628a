//! Ambient occlusion on the CPU: the sampling kernels the screen-space
//! passes read as data, and the ray-traced reference they are judged
//! against.
//!
//! Convention: the *ambient access* of a point `p` with normal `n` within
//! radius `R` is
//!
//! ```text
//! A(p) = 1 − (1/π) ∫_Ω+ H_R(p, ω) (n·ω) dω
//! ```
//!
//! where `H_R` is 1 when the ray from `p` along `ω` hits geometry closer
//! than `R`: 1 = open sky, 0 = fully enclosed. [`ambient_access`] estimates
//! it with cosine-distributed rays (`A = 1 − hits / N`), exact for the
//! closed forms the tests use (a plane: 1; the foot of a wall: ½; an inside
//! corner of three walls: ¼).

use glam::{Mat4, Vec2, Vec3, Vec4};
use rayon::prelude::*;

use crate::bvh::Bvh;

pub use mobivis_data::ao::{AoKernels, KernelKind};

/// A small deterministic generator (PCG-style hash of a counter).
fn hash01(i: u32, seed: u32) -> f32 {
    let mut x = i.wrapping_mul(747_796_405).wrapping_add(2_891_336_453).wrapping_add(seed.wrapping_mul(0x9E37_79B9));
    x = ((x >> ((x >> 28) + 4)) ^ x).wrapping_mul(277_803_737);
    x = (x >> 22) ^ x;
    (x >> 8) as f32 / (1u32 << 24) as f32
}

/// A uniform point in the unit disc from two numbers in [0, 1).
fn disc_point(u: f32, v: f32) -> Vec2 {
    let r = u.sqrt();
    let phi = std::f32::consts::TAU * v;
    Vec2::new(r * phi.cos(), r * phi.sin())
}

/// `n` points in the unit disc with a minimum distance between them and an
/// even coverage of its area (a Poisson-disc set fit for Malley's method):
/// Mitchell's best candidate places them, then 64 Lloyd iterations over
/// 4,096 stratified points of the disc move each to the centroid of its
/// Voronoi cell, so the cells cover the area evenly (best candidate alone
/// crowds the rim); last, each point's radius is set
/// so that its height on the hemisphere is its cell's mean height (the
/// cosine moments then hold). Deterministic.
pub fn poisson_disc(n: usize) -> Vec<Vec2> {
    let mut pts = poisson_disc_area(n);
    if n < 2 {
        return pts;
    }
    let samples = stratified_disc();
    // Lifted by Malley's method, a point should carry its cell's mean
    // height z = √(1 − r²), not the height at the cell's centroid (higher:
    // z is concave): keep each direction, set the radius so.
    let mut zsum = vec![0.0f32; n];
    let mut count = vec![0u32; n];
    for s in &samples {
        let k = nearest(&pts, *s);
        zsum[k] += (1.0 - s.length_squared()).max(0.0).sqrt();
        count[k] += 1;
    }
    for k in 0..n {
        if count[k] > 0 {
            let z = zsum[k] / count[k] as f32;
            pts[k] = pts[k].normalize_or_zero() * (1.0 - z * z).max(0.0).sqrt();
        }
    }
    pts
}

/// `n` points of the unit disc covering its area evenly: Mitchell's best
/// candidate places them, then 64 Lloyd iterations over 4,096 stratified
/// points move each to the centroid of its Voronoi cell (a centroidal
/// Voronoi set: cells near equal shares of the area, each point at its
/// cell's centroid). The kernel for sampling the disc itself (Alchemy's
/// screen-space disc); [`poisson_disc`] adjusts the radii for Malley's lift.
pub fn poisson_disc_area(n: usize) -> Vec<Vec2> {
    let mut pts = best_candidate(n);
    if n < 2 {
        return pts;
    }
    let samples = stratified_disc();
    for _ in 0..64 {
        let mut sum = vec![Vec2::ZERO; n];
        let mut count = vec![0u32; n];
        for s in &samples {
            let k = nearest(&pts, *s);
            sum[k] += *s;
            count[k] += 1;
        }
        for k in 0..n {
            if count[k] > 0 {
                pts[k] = sum[k] / count[k] as f32;
            }
        }
    }
    pts
}

/// 4,096 stratified points of the unit disc (Hammersley, uniform in area).
fn stratified_disc() -> Vec<Vec2> {
    (0..4096u32).map(|i| disc_point((i as f32 + 0.5) / 4096.0, i.reverse_bits() as f32 / 4_294_967_296.0)).collect()
}

/// The index of the point of `pts` nearest to `s`.
fn nearest(pts: &[Vec2], s: Vec2) -> usize {
    (0..pts.len()).min_by(|&a, &b| pts[a].distance_squared(s).total_cmp(&pts[b].distance_squared(s))).unwrap_or(0)
}

/// Mitchell's best candidate: each new point the farthest of `16 · k`
/// uniform candidates from the points so far.
fn best_candidate(n: usize) -> Vec<Vec2> {
    let mut pts: Vec<Vec2> = Vec::with_capacity(n);
    let mut counter = 0u32;
    for k in 0..n {
        let candidates = 16 * (k + 1);
        let mut best = Vec2::ZERO;
        let mut best_d = -1.0f32;
        for _ in 0..candidates {
            let c = disc_point(hash01(counter, 1), hash01(counter, 2));
            counter += 1;
            let d = pts.iter().map(|p| p.distance(c)).fold(f32::INFINITY, f32::min);
            if d > best_d {
                best_d = d;
                best = c;
            }
        }
        pts.push(best);
    }
    pts
}

/// The smallest distance between two of `pts` (∞ for fewer than two).
pub fn min_distance(pts: &[Vec2]) -> f32 {
    let mut m = f32::INFINITY;
    for (i, a) in pts.iter().enumerate() {
        for b in &pts[i + 1..] {
            m = m.min(a.distance(*b));
        }
    }
    m
}

/// `n` points of the unit disc of the given kind.
pub fn disc_kernel(kind: KernelKind, n: usize) -> Vec<Vec2> {
    match kind {
        KernelKind::Poisson => poisson_disc(n),
        KernelKind::Random => (0..n as u32).map(|i| disc_point(hash01(i, 7), hash01(i, 8))).collect(),
        KernelKind::Fixed => (0..n)
            .map(|i| {
                let r = ((i as f32 + 0.5) / n as f32).sqrt();
                let phi = i as f32 * std::f32::consts::PI * (3.0 - 5f32.sqrt());
                Vec2::new(r * phi.cos(), r * phi.sin())
            })
            .collect(),
    }
}

/// Malley's method: points uniform in the unit disc lifted onto the
/// hemisphere, `(x, y, √(1 − x² − y²))`, are cosine-distributed around +Z.
pub fn malley_hemisphere(disc: &[Vec2]) -> Vec<Vec3> {
    disc.iter().map(|p| Vec3::new(p.x, p.y, (1.0 - p.length_squared()).max(0.0).sqrt())).collect()
}

/// A `size × size` tile of per-pixel kernel rotations (radians), an
/// interleaved pattern so that neighbouring pixels use well-separated
/// angles: angle = 2π · (bit-reversed-order rank) / size².
pub fn rotation_tile(size: u32) -> Vec<f32> {
    let n = (size * size).max(1);
    let bits = n.next_power_of_two().trailing_zeros();
    (0..n)
        .map(|i| {
            let (x, y) = (i % size, i / size);
            // A Bayer-style index: interleave x ^ y and y.
            let mut rank = 0u32;
            for b in 0..bits.div_ceil(2) {
                rank |= (((x ^ y) >> b) & 1) << (2 * b + 1);
                rank |= ((y >> b) & 1) << (2 * b);
            }
            std::f32::consts::TAU * (rank % n) as f32 / n as f32
        })
        .collect()
}

/// An orthonormal frame `(t, b)` around the unit vector `n` (Duff et al. 2017).
pub fn orthonormal_frame(n: Vec3) -> (Vec3, Vec3) {
    let s = if n.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (Vec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x), Vec3::new(b, s + n.y * n.y * a, -n.y))
}

/// The ambient access of `p` (normal `n`) within `radius`, with the
/// cosine-distributed directions `dirs` (around +Z) rotated by `rotation`
/// about the normal; origins are offset by `bias` along the normal.
pub fn ambient_access(bvh: &Bvh, p: Vec3, n: Vec3, radius: f32, dirs: &[Vec3], rotation: f32, bias: f32) -> f32 {
    let origin = p + n * bias;
    let hits = hemisphere_rays(n, dirs, rotation).filter(|w| bvh.occluded(origin, *w, radius)).count();
    1.0 - hits as f32 / dirs.len().max(1) as f32
}

/// The directions `dirs` (around +Z) rotated by `rotation` radians about
/// +Z and carried into the frame of the unit normal `n`.
pub fn hemisphere_rays(n: Vec3, dirs: &[Vec3], rotation: f32) -> impl Iterator<Item = Vec3> + '_ {
    let (t, b) = orthonormal_frame(n);
    let (sin, cos) = rotation.sin_cos();
    dirs.iter().map(move |d| {
        let (x, y) = (d.x * cos - d.y * sin, d.x * sin + d.y * cos);
        (t * x + b * y + n * d.z).normalize()
    })
}

/// `n` cosine-distributed directions around +Z (for the AO reference and
/// the lightmap bake): Hammersley points `((i + ½)/n, radical inverse)` on
/// the disc (uniform in area), lifted by Malley's method.
pub fn cosine_directions(n: u32) -> Vec<Vec3> {
    let disc: Vec<Vec2> = (0..n.max(1))
        .map(|i| disc_point((i as f32 + 0.5) / n.max(1) as f32, i.reverse_bits() as f32 / 4_294_967_296.0))
        .collect();
    malley_hemisphere(&disc)
}

/// The ray-traced AO image of a view: for the pixel centres of a `w × h`
/// frame seen through `view_proj` (WebGPU clip space, depth 0…1) from
/// `eye`, the ambient access at the first surface hit (the face normal,
/// turned towards the eye), with `rays` cosine-distributed rays of length
/// `radius`; `None` where the pixel sees no geometry. Rows top to bottom.
pub fn ray_traced_ao(
    bvh: &Bvh,
    eye: Vec3,
    view_proj: Mat4,
    w: u32,
    h: u32,
    radius: f32,
    rays: u32,
) -> Vec<Option<f32>> {
    let inv = view_proj.inverse();
    let dirs = cosine_directions(rays);
    let bias = radius * 1e-4;
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let ndc = Vec2::new((x as f32 + 0.5) / w as f32 * 2.0 - 1.0, 1.0 - (y as f32 + 0.5) / h as f32 * 2.0);
            let far = inv * Vec4::new(ndc.x, ndc.y, 1.0, 1.0);
            let d = (far.truncate() / far.w - eye).normalize();
            let hit = bvh.nearest(eye, d, f32::INFINITY)?;
            let tri = bvh.triangle(hit.triangle);
            let mut n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize_or_zero();
            if n.dot(d) > 0.0 {
                n = -n;
            }
            let p = eye + d * hit.t;
            let rot = hash01(i, 99) * std::f32::consts::TAU;
            Some(ambient_access(bvh, p, n, radius, &dirs, rot, bias))
        })
        .collect()
}

/// How far an AO image is from the reference, over the pixels the
/// reference sees geometry at (access in [0, 1]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccessError {
    /// Mean squared error.
    pub mse: f64,
    /// Mean absolute error.
    pub mae: f64,
    /// Peak signal-to-noise ratio, dB (peak 1; 99 when equal).
    pub psnr: f64,
    /// Pixels compared.
    pub pixels: usize,
}

/// Compares `img` (access per pixel, as `reference`) with `reference`.
pub fn access_error(img: &[f32], reference: &[Option<f32>]) -> AccessError {
    let (mut se, mut ae, mut n) = (0.0f64, 0.0f64, 0usize);
    for (a, r) in img.iter().zip(reference) {
        if let Some(r) = r {
            let d = (*a as f64) - (*r as f64);
            se += d * d;
            ae += d.abs();
            n += 1;
        }
    }
    let mse = se / n.max(1) as f64;
    let psnr = if mse > 0.0 { (10.0 * (1.0 / mse).log10()).min(99.0) } else { 99.0 };
    AccessError { mse, mae: ae / n.max(1) as f64, psnr, pixels: n }
}

/// The kernel data of the screen-space passes for `kind` and `n` points:
/// points of the disc (area-even: [`poisson_disc_area`] for Poisson),
/// directions of the hemisphere (Malley's lift of [`disc_kernel`], whose
/// Poisson radii carry their cells' mean heights) and the 4 × 4 rotation tile.
pub fn kernel(kind: KernelKind, n: usize) -> AoKernels {
    let disc = if kind == KernelKind::Poisson { poisson_disc_area(n) } else { disc_kernel(kind, n) };
    AoKernels { hemisphere: malley_hemisphere(&disc_kernel(kind, n)), disc, rotations: rotation_tile(4) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisson_points_keep_their_distance_and_fill_the_disc() {
        let p = poisson_disc(8);
        assert_eq!(p.len(), 8);
        assert!(p.iter().all(|v| v.length() <= 1.0));
        // Eight points in the unit disc can be 0.868 apart at best (circle
        // packing, points on the rim); an area-even set reaches over half of
        // that, and far more than independent random points.
        let (mp, mr) = (min_distance(&p), min_distance(&disc_kernel(KernelKind::Random, 8)));
        assert!(mp >= 0.5, "Poisson min distance {mp}");
        assert!(mp > 1.5 * mr, "Poisson {mp} vs random {mr}");
        assert_eq!(poisson_disc(8), p, "deterministic");
        for n in [4, 16, 32] {
            assert_eq!(disc_kernel(KernelKind::Poisson, n).len(), n);
        }
    }

    #[test]
    fn area_even_disc_points_cover_the_disc_evenly() {
        // The Voronoi cells' shares of the disc (counted on 65,536 points
        // uniform in area, not those the relaxation used): a centroidal set
        // keeps every cell near an equal share (measured worst 9.5 %, 10.0 %
        // and 20.6 % off for 8, 16 and 32 points), random points do not.
        let worst = |p: &[Vec2]| {
            let mut count = vec![0u32; p.len()];
            let m = 65_536u32;
            for i in 0..m {
                count[nearest(p, disc_point(hash01(i, 31), hash01(i, 32)))] += 1;
            }
            let share = m as f32 / p.len() as f32;
            count.iter().map(|&c| (c as f32 / share - 1.0).abs()).fold(0.0f32, f32::max)
        };
        for n in [8usize, 16, 32] {
            let p = poisson_disc_area(n);
            let random = disc_kernel(KernelKind::Random, n);
            let (wp, wr) = (worst(&p), worst(&random));
            assert!(
                wp < 0.25 && wp < 0.5 * wr,
                "n = {n}: worst cell {:.1} % off (random {:.1} %)",
                wp * 100.0,
                wr * 100.0
            );
            assert!(min_distance(&p) > 1.5 * min_distance(&random), "n = {n}");
        }
    }

    #[test]
    fn malley_kernels_have_cosine_moments() {
        // For cosine-distributed directions E[z] = 2/3 and E[x] = E[y] = 0.
        for (n, tol) in [(4usize, 0.06f32), (8, 0.05), (16, 0.03), (32, 0.02)] {
            let h = malley_hemisphere(&poisson_disc(n));
            assert!(h.iter().all(|d| (d.length() - 1.0).abs() < 1e-5 && d.z >= 0.0));
            let mean = h.iter().copied().sum::<Vec3>() / n as f32;
            assert!((mean.z - 2.0 / 3.0).abs() < tol, "n = {n}: E[z] = {}", mean.z);
            assert!(mean.x.abs() < 2.0 * tol && mean.y.abs() < 2.0 * tol, "n = {n}: {mean}");
        }
        let r = cosine_directions(4096);
        let mean = r.iter().copied().sum::<Vec3>() / r.len() as f32;
        assert!((mean.z - 2.0 / 3.0).abs() < 1e-3 && mean.x.abs() < 1e-3 && mean.y.abs() < 1e-3, "{mean}");
    }

    #[test]
    fn access_error_of_known_images() {
        let r = [Some(1.0), Some(0.5), None];
        let e = access_error(&[1.0, 0.4, 0.0], &r);
        assert_eq!(e.pixels, 2);
        assert!((e.mse - 0.005).abs() < 1e-6 && (e.mae - 0.05).abs() < 1e-6);
        assert!((e.psnr - 10.0 * 200f64.log10()).abs() < 1e-3);
        assert_eq!(access_error(&[1.0, 0.5, 0.3], &r).psnr, 99.0);
    }

    #[test]
    fn rotation_tile_uses_every_angle_once() {
        let t = rotation_tile(4);
        let mut steps: Vec<u32> = t.iter().map(|a| (a / std::f32::consts::TAU * 16.0).round() as u32).collect();
        steps.sort_unstable();
        assert_eq!(steps, (0..16).collect::<Vec<_>>());
    }

    /// Square of half-size `s` in the plane through `c` with normal axis `axis` (0 = x, 1 = y, 2 = z).
    fn square(c: Vec3, axis: usize, s: f32) -> Vec<[Vec3; 3]> {
        let (u, v) = match axis {
            0 => (Vec3::Y, Vec3::Z),
            1 => (Vec3::X, Vec3::Z),
            _ => (Vec3::X, Vec3::Y),
        };
        let q = [c - u * s - v * s, c + u * s - v * s, c + u * s + v * s, c - u * s + v * s];
        vec![[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    }

    #[test]
    fn closed_forms_plane_wall_and_corner() {
        let dirs = cosine_directions(4096);
        let big = 1000.0;
        // A floor alone: nothing above, access 1.
        let floor = square(Vec3::ZERO, 1, big);
        let bvh = Bvh::new(floor.clone());
        assert_eq!(ambient_access(&bvh, Vec3::new(0.3, 0.0, 0.2), Vec3::Y, 10.0, &dirs, 0.4, 1e-4), 1.0);
        // At the foot of a wall (the plane x = 0), the wall hides the half
        // hemisphere x < 0: access ½.
        let mut tris = floor.clone();
        tris.extend(square(Vec3::new(0.0, 0.0, 0.0), 0, big));
        let bvh = Bvh::new(tris.clone());
        let a = ambient_access(&bvh, Vec3::new(1e-3, 0.0, 0.0), Vec3::Y, big, &dirs, 0.0, 1e-5);
        assert!((a - 0.5).abs() < 0.01, "foot of a wall: {a}");
        // In an inside corner of three planes only a quarter stays open.
        tris.extend(square(Vec3::ZERO, 2, big));
        let bvh = Bvh::new(tris);
        let a = ambient_access(&bvh, Vec3::new(1e-3, 0.0, 1e-3), Vec3::Y, big, &dirs, 0.0, 1e-5);
        assert!((a - 0.25).abs() < 0.01, "corner: {a}");
        // Far from the walls compared with the radius: open again.
        let a = ambient_access(&bvh, Vec3::new(5.0, 0.0, 5.0), Vec3::Y, 1.0, &dirs, 0.0, 1e-5);
        assert_eq!(a, 1.0);
    }

    #[test]
    fn reference_image_sees_the_corner() {
        // A camera looking into the corner: every pixel hits a wall, the
        // pixels near the corner are darker than those far from it.
        let big = 10.0;
        let mut tris = square(Vec3::ZERO, 1, big);
        tris.extend(square(Vec3::ZERO, 0, big));
        tris.extend(square(Vec3::ZERO, 2, big));
        let bvh = Bvh::new(tris);
        let eye = Vec3::new(3.0, 3.0, 3.0);
        let view = mobivis_data::camera::look_at_rh(eye, Vec3::ZERO, Vec3::Y);
        let proj = mobivis_data::camera::perspective_rh_zo(60f32.to_radians(), 1.0, 0.1, 100.0);
        let img = ray_traced_ao(&bvh, eye, proj * view, 16, 16, 2.0, 256);
        assert!(img.iter().all(|v| v.is_some()));
        let centre = img[8 * 16 + 8].unwrap();
        let edge = img[0].unwrap().max(img[15].unwrap());
        assert!(centre < 0.5 && edge > centre, "centre {centre}, edge {edge}");
    }
}
