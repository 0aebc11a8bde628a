//! Orientation refinement by feature matching: FAST-9 corners and BRIEF
//! descriptors (the `imageproc` crate), mutual nearest neighbours within a
//! search window, then RANSAC on a rotation (two-ray TRIAD samples, Kabsch
//! refinement on the inliers).
//!
//! The frame is matched against a view of what is already accumulated,
//! rendered in the frame's reported camera: a rotation `C` of the camera
//! frame that carries the frame's rays `a` onto the view's rays `b`
//! (`b ≈ C·a`) corrects the orientation to `q · C`.

use glam::{Mat3, Quat, Vec3};
use imageproc::binary_descriptors::BinaryDescriptor;
use imageproc::binary_descriptors::brief::{BriefDescriptor, TestPair, brief};
use imageproc::corners::{Corner, corners_fast9};
use imageproc::image::GrayImage;
use imageproc::point::Point;
use mobivis_data::capture::Pinhole;

use super::Rng;

/// BRIEF patches are 31 × 31: keypoints keep this far from any edge or
/// uncovered pixel.
const PATCH_MARGIN: u32 = 17;

/// Parameters of the matcher.
#[derive(Debug, Clone)]
pub struct AlignOptions {
    /// FAST threshold (8-bit intensity difference).
    pub fast_threshold: u8,
    /// Most keypoints kept per image (the best scores, spread over a grid).
    pub max_keypoints: usize,
    /// Largest correction searched, degrees (the matcher's search window).
    pub max_correction_deg: f32,
    /// Largest Hamming distance of a match (of 256 bits).
    pub max_hamming: u32,
    /// RANSAC inlier threshold, pixels.
    pub inlier_px: f32,
    /// Fewest inliers for a correction to be accepted.
    pub min_inliers: usize,
    /// RANSAC iterations.
    pub iterations: usize,
}

impl Default for AlignOptions {
    fn default() -> Self {
        AlignOptions {
            fast_threshold: 12,
            max_keypoints: 600,
            max_correction_deg: 10.0,
            max_hamming: 70,
            inlier_px: 2.0,
            min_inliers: 12,
            iterations: 400,
        }
    }
}

/// The result of matching one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alignment {
    /// Camera-frame correction `C` (`q_refined = q_reported · C`).
    pub correction: Quat,
    /// Descriptor matches before RANSAC.
    pub matches: usize,
    /// RANSAC inliers.
    pub inliers: usize,
    /// RMS distance of the inliers after the correction, pixels (NaN for
    /// a photometric alignment, which has no point pairs).
    pub residual_px: f32,
    /// Found by [`align_photometric`] (no features), not by matching.
    pub photometric: bool,
}

/// Keypoints and their descriptors of one image.
pub struct Features {
    descriptors: Vec<BriefDescriptor>,
}

impl Features {
    /// How many keypoints were described.
    pub fn len(&self) -> usize {
        self.descriptors.len()
    }

    /// True when nothing was found.
    pub fn is_empty(&self) -> bool {
        self.descriptors.is_empty()
    }
}

/// The fixed BRIEF test pairs (an isotropic Gaussian, σ = 6.6, inside the
/// 31 × 31 patch), from a fixed seed so the result never depends on the run.
fn test_pairs() -> Vec<TestPair> {
    let mut rng = Rng::new(0xB41E_F00D);
    let mut pairs = Vec::with_capacity(256);
    let coord = |rng: &mut Rng| {
        let v = 16.0 + 6.6 * rng.normal();
        (0.0..31.0).contains(&v).then_some(v as u32)
    };
    while pairs.len() < 256 {
        if let (Some(x0), Some(y0), Some(x1), Some(y1)) =
            (coord(&mut rng), coord(&mut rng), coord(&mut rng), coord(&mut rng))
        {
            pairs.push(TestPair { p0: Point::new(x0, y0), p1: Point::new(x1, y1) });
        }
    }
    pairs
}

/// FAST-9 corners of `img` whose whole patch lies where `usable` is true,
/// thinned to local maxima and to the best `max` spread over an 8 × 6 grid,
/// with their BRIEF descriptors.
pub fn features(img: &GrayImage, usable: &[bool], opts: &AlignOptions) -> Features {
    let (w, h) = img.dimensions();
    if w <= 2 * PATCH_MARGIN || h <= 2 * PATCH_MARGIN {
        return Features { descriptors: Vec::new() };
    }
    // Summed-area table of unusable pixels: a patch is usable if it holds none.
    let (w_us, h_us) = (w as usize, h as usize);
    let mut sat = vec![0u32; (w_us + 1) * (h_us + 1)];
    for y in 0..h_us {
        let mut row = 0u32;
        for x in 0..w_us {
            row += u32::from(!usable[y * w_us + x]);
            sat[(y + 1) * (w_us + 1) + x + 1] = sat[y * (w_us + 1) + x + 1] + row;
        }
    }
    let bad_in = |x: u32, y: u32| {
        let r = PATCH_MARGIN as usize;
        let (x0, y0, x1, y1) = (x as usize - r, y as usize - r, x as usize + r + 1, y as usize + r + 1);
        sat[y1 * (w_us + 1) + x1] + sat[y0 * (w_us + 1) + x0] - sat[y0 * (w_us + 1) + x1] - sat[y1 * (w_us + 1) + x0]
    };
    // Low-contrast images (fog, a dim room) get a lower threshold.
    let mut t = opts.fast_threshold.max(1);
    let corners: Vec<Corner> = loop {
        let corners: Vec<Corner> = corners_fast9(img, t)
            .into_iter()
            .filter(|c| {
                c.x >= PATCH_MARGIN
                    && c.y >= PATCH_MARGIN
                    && c.x < w - PATCH_MARGIN
                    && c.y < h - PATCH_MARGIN
                    && bad_in(c.x, c.y) == 0
            })
            .collect();
        if corners.len() >= opts.max_keypoints / 2 || t <= 3 {
            break corners;
        }
        t = (t / 2).max(3);
    };
    let mut corners = imageproc::suppress::local_maxima(&corners, 3);
    // Spread: the best corners of each grid cell in turn.
    let (gx, gy) = (8u32, 6u32);
    let mut cells: Vec<Vec<Corner>> = vec![Vec::new(); (gx * gy) as usize];
    corners.sort_by(|a, b| b.score.total_cmp(&a.score).then((a.y, a.x).cmp(&(b.y, b.x))));
    for c in corners {
        let cell = (c.y * gy / h) * gx + c.x * gx / w;
        cells[cell as usize].push(c);
    }
    let mut kept: Vec<Point<u32>> = Vec::new();
    let mut rank = 0;
    while kept.len() < opts.max_keypoints {
        let mut any = false;
        for cell in &cells {
            if let Some(c) = cell.get(rank) {
                any = true;
                if kept.len() < opts.max_keypoints {
                    kept.push(Point::new(c.x, c.y));
                }
            }
        }
        if !any {
            break;
        }
        rank += 1;
    }
    let pairs = test_pairs();
    let descriptors = match brief(img, &kept, 256, Some(&pairs)) {
        Ok((d, _)) => d,
        Err(_) => Vec::new(),
    };
    Features { descriptors }
}

/// Mutual nearest neighbours (Hamming) between `a` and `b` whose positions
/// are at most `radius` pixels apart, with a 0.85 ratio test.
fn match_features(a: &Features, b: &Features, radius: f32, max_hamming: u32) -> Vec<(usize, usize)> {
    let near = |da: &BriefDescriptor, db: &BriefDescriptor| {
        let dx = da.corner.x as f32 - db.corner.x as f32;
        let dy = da.corner.y as f32 - db.corner.y as f32;
        dx * dx + dy * dy <= radius * radius
    };
    let best = |from: &[BriefDescriptor], to: &[BriefDescriptor], i: usize| -> Option<(usize, u32, u32)> {
        let mut best: Option<(usize, u32)> = None;
        let mut second = u32::MAX;
        for (j, d) in to.iter().enumerate() {
            if !near(&from[i], d) {
                continue;
            }
            let h = from[i].hamming_distance(d);
            match best {
                Some((_, bh)) if h >= bh => second = second.min(h),
                _ => {
                    if let Some((_, bh)) = best {
                        second = second.min(bh);
                    }
                    best = Some((j, h));
                }
            }
        }
        best.map(|(j, h)| (j, h, second))
    };
    let mut out = Vec::new();
    for i in 0..a.descriptors.len() {
        let Some((j, h, second)) = best(&a.descriptors, &b.descriptors, i) else { continue };
        if h > max_hamming || (second != u32::MAX && h as f32 > 0.85 * second as f32) {
            continue;
        }
        if best(&b.descriptors, &a.descriptors, j).is_some_and(|(back, _, _)| back == i) {
            out.push((i, j));
        }
    }
    out
}

/// The rotation carrying `a1 → b1` exactly and `a2` into the plane of
/// `b1, b2` (TRIAD).
fn triad(a1: Vec3, a2: Vec3, b1: Vec3, b2: Vec3) -> Option<Mat3> {
    let frame = |u: Vec3, v: Vec3| {
        let t1 = u.normalize();
        let t2 = t1.cross(v);
        if t2.length_squared() < 1e-10 {
            return None;
        }
        let t2 = t2.normalize();
        Some(Mat3::from_cols(t1, t2, t1.cross(t2)))
    };
    let fa = frame(a1, a2)?;
    let fb = frame(b1, b2)?;
    Some(fb * fa.transpose())
}

/// The least-squares rotation `C` minimizing `Σ |b − C·a|²` (Kabsch, SVD).
pub fn kabsch(pairs: &[(Vec3, Vec3)]) -> Mat3 {
    let mut h = nalgebra::Matrix3::<f64>::zeros();
    for (a, b) in pairs {
        let av = nalgebra::Vector3::new(a.x as f64, a.y as f64, a.z as f64);
        let bv = nalgebra::Vector3::new(b.x as f64, b.y as f64, b.z as f64);
        h += av * bv.transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return Mat3::IDENTITY };
    let v = vt.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, 1.0, d)) * u.transpose();
    Mat3::from_cols_array(&std::array::from_fn(|i| r[(i % 3, i / 3)] as f32))
}

/// Matches the frame (`frame`, all pixels usable) against the rendered
/// view (`view`, usable where `view_mask`) of the same camera and returns
/// the correction, or `None` when too few matches agree. Tried at full
/// resolution, then at ½ and ¼ (box-filtered, the intrinsics scaled):
/// frames blurrier than their pixels (a panorama coarser than the camera,
/// motion blur) have their corners at a coarser scale.
pub fn align_frame(
    frame: &GrayImage,
    view: &GrayImage,
    view_mask: &[bool],
    pinhole: &Pinhole,
    opts: &AlignOptions,
    seed: u64,
) -> Option<Alignment> {
    if let Some(a) = align_at_scale(frame, view, view_mask, pinhole, opts, seed) {
        return Some(a);
    }
    let mut level = Level { frame: frame.clone(), view: view.clone(), mask: view_mask.to_vec(), pinhole: *pinhole };
    for _ in 0..2 {
        level = level.half(4 * PATCH_MARGIN)?;
        let Level { frame: f, view: v, mask: m, pinhole: p } = &level;
        if let Some(a) = align_at_scale(f, v, m, p, opts, seed) {
            // Residuals in full-resolution pixels.
            let scale = pinhole.fx / p.fx;
            return Some(Alignment { residual_px: a.residual_px * scale, ..a });
        }
    }
    None
}

/// A frame, its rendered view, the view's usable mask and the intrinsics
/// at one resolution.
struct Level {
    frame: GrayImage,
    view: GrayImage,
    mask: Vec<bool>,
    pinhole: Pinhole,
}

impl Level {
    /// The level at half the resolution (box filter; pixel centres:
    /// `u' + ½ = (u + ½) / 2`), or `None` when a side is below `min`.
    fn half(&self, min: u32) -> Option<Level> {
        let (w, h) = self.frame.dimensions();
        if w < min || h < min {
            return None;
        }
        let p = self.pinhole;
        Some(Level {
            frame: half(&self.frame),
            view: half(&self.view),
            mask: half_mask(&self.mask, w, h),
            pinhole: Pinhole { fx: p.fx * 0.5, fy: p.fy * 0.5, cx: p.cx * 0.5, cy: p.cy * 0.5 },
        })
    }
}

/// 2 × 2 box downsampling (odd edges dropped).
fn half(img: &GrayImage) -> GrayImage {
    let (w, h) = (img.width() / 2, img.height() / 2);
    GrayImage::from_fn(w, h, |x, y| {
        let s: u32 = [(0, 0), (1, 0), (0, 1), (1, 1)]
            .iter()
            .map(|(dx, dy)| img.get_pixel(2 * x + dx, 2 * y + dy)[0] as u32)
            .sum();
        imageproc::image::Luma([((s + 2) / 4) as u8])
    })
}

/// A mask downsampled with [`half`]: usable only where all four are.
fn half_mask(m: &[bool], w: u32, h: u32) -> Vec<bool> {
    let (hw, hh) = (w / 2, h / 2);
    (0..hw * hh)
        .map(|i| {
            let (x, y) = (2 * (i % hw), 2 * (i / hw));
            [(0, 0), (1, 0), (0, 1), (1, 1)].iter().all(|(dx, dy)| m[((y + dy) * w + x + dx) as usize])
        })
        .collect()
}

fn align_at_scale(
    frame: &GrayImage,
    view: &GrayImage,
    view_mask: &[bool],
    pinhole: &Pinhole,
    opts: &AlignOptions,
    seed: u64,
) -> Option<Alignment> {
    let all = vec![true; view_mask.len()];
    let fa = features(frame, &all, opts);
    let fb = features(view, view_mask, opts);
    let radius = opts.max_correction_deg.to_radians().tan() * pinhole.fx.max(pinhole.fy);
    let m = match_features(&fa, &fb, radius, opts.max_hamming);
    if m.len() < opts.min_inliers {
        return None;
    }
    let ray = |d: &BriefDescriptor| pinhole.ray(d.corner.x as f32, d.corner.y as f32);
    let pairs: Vec<(Vec3, Vec3)> = m.iter().map(|&(i, j)| (ray(&fa.descriptors[i]), ray(&fb.descriptors[j]))).collect();
    let f = pinhole.fx.max(pinhole.fy);
    let thresh = (opts.inlier_px / f).powi(2);
    let count = |c: &Mat3| -> Vec<usize> {
        pairs
            .iter()
            .enumerate()
            .filter(|(_, (a, b))| (*c * *a - *b).length_squared() <= thresh)
            .map(|(k, _)| k)
            .collect()
    };
    let mut rng = Rng::new(seed);
    let mut best: Vec<usize> = Vec::new();
    for _ in 0..opts.iterations {
        let i = rng.below(pairs.len());
        let j = rng.below(pairs.len());
        if i == j {
            continue;
        }
        let Some(c) = triad(pairs[i].0, pairs[j].0, pairs[i].1, pairs[j].1) else { continue };
        let inl = count(&c);
        if inl.len() > best.len() {
            best = inl;
        }
    }
    if best.len() < opts.min_inliers {
        return None;
    }
    // Refine on the inliers twice (the set may grow after a refit).
    let mut c = Mat3::IDENTITY;
    for _ in 0..2 {
        let sel: Vec<(Vec3, Vec3)> = best.iter().map(|&k| pairs[k]).collect();
        c = kabsch(&sel);
        let again = count(&c);
        if again.len() < opts.min_inliers {
            return None;
        }
        best = again;
    }
    let correction = Quat::from_mat3(&c).normalize();
    if mobivis_data::capture::rotation_angle_deg(correction) > opts.max_correction_deg {
        return None;
    }
    let sq: f32 = best.iter().map(|&k| (c * pairs[k].0 - pairs[k].1).length_squared()).sum();
    let residual_px = (sq / best.len() as f32).sqrt() * f;
    Some(Alignment { correction, matches: pairs.len(), inliers: best.len(), residual_px, photometric: false })
}

/// Photometric alignment for frames without features (clear sky, a blank
/// wall): Gauss–Newton on the rotation vector `ω` of the camera-frame
/// correction, minimizing `Σ (F(x) − V(π(exp(ω)·ray(x))) − b)²` over the
/// frame's pixels at ¼ resolution (box-filtered; `b` the mean offset, for a
/// residual exposure error), with a prior pulling `ω` to zero (the IMU) so
/// directions the image does not constrain — the roll about a uniform
/// gradient — stay where the IMU put them. Accepted when the RMS residual
/// drops by 10 % and the correction stays within `max_correction_deg`.
pub fn align_photometric(
    frame: &GrayImage,
    view: &GrayImage,
    view_mask: &[bool],
    pinhole: &Pinhole,
    opts: &AlignOptions,
) -> Option<Alignment> {
    let mut level = Level { frame: frame.clone(), view: view.clone(), mask: view_mask.to_vec(), pinhole: *pinhole };
    for _ in 0..2 {
        level = level.half(16)?;
    }
    let Level { frame: f, view: v, mask: m, pinhole: p } = level;
    let (w, h) = v.dimensions();
    let samples: Vec<(Vec3, f32)> = f
        .enumerate_pixels()
        .filter(|(_, _, px)| (6..=249).contains(&px[0]))
        .map(|(x, y, px)| (p.ray(x as f32, y as f32), px[0] as f32))
        .collect();
    let view_at = |q: glam::Vec2| -> Option<f32> {
        if q.x < 0.0 || q.y < 0.0 || q.x > (w - 1) as f32 || q.y > (h - 1) as f32 {
            return None;
        }
        let (x0, y0) = (q.x.floor() as u32, q.y.floor() as u32);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let ok = |x: u32, y: u32| m[(y * w + x) as usize];
        if !(ok(x0, y0) && ok(x1, y0) && ok(x0, y1) && ok(x1, y1)) {
            return None;
        }
        let g = |x: u32, y: u32| v.get_pixel(x, y)[0] as f32;
        let (ax, ay) = (q.x - x0 as f32, q.y - y0 as f32);
        let top = g(x0, y0) + (g(x1, y0) - g(x0, y0)) * ax;
        let bot = g(x0, y1) + (g(x1, y1) - g(x0, y1)) * ax;
        let val = top + (bot - top) * ay;
        (6.0..=249.0).contains(&val).then_some(val)
    };
    // Residuals at ω over the samples the view covers at ω and at `base`.
    let residuals = |omega: Vec3| -> Vec<Option<f32>> {
        let c = Quat::from_scaled_axis(omega);
        samples.iter().map(|(a, fv)| p.project(c * *a).and_then(view_at).map(|vv| fv - vv)).collect()
    };
    let rms = |r: &[Option<f32>]| -> Option<(f32, f32, usize)> {
        let vals: Vec<f32> = r.iter().flatten().copied().collect();
        if vals.len() < 200 {
            return None;
        }
        let mean = vals.iter().sum::<f32>() / vals.len() as f32;
        let sq = vals.iter().map(|x| (x - mean) * (x - mean)).sum::<f32>() / vals.len() as f32;
        Some((sq.sqrt(), mean, vals.len()))
    };
    let (rms0, _, _) = rms(&residuals(Vec3::ZERO))?;
    let prior = (opts.max_correction_deg * 0.25).to_radians();
    let hstep = 0.05f32.to_radians();
    let mut omega = Vec3::ZERO;
    let mut current = rms0;
    for _ in 0..12 {
        let r0 = residuals(omega);
        let (_, mean0, _) = rms(&r0)?;
        let plus: Vec<Vec<Option<f32>>> = (0..3)
            .map(|k| residuals(omega + Vec3::from_array(std::array::from_fn(|i| if i == k { hstep } else { 0.0 }))))
            .collect();
        let mut jtj = Mat3::ZERO;
        let mut jtr = Vec3::ZERO;
        let mut n = 0f32;
        for (i, r) in r0.iter().enumerate() {
            let Some(r) = r else { continue };
            let (Some(a), Some(b), Some(c)) = (plus[0][i], plus[1][i], plus[2][i]) else { continue };
            let j = Vec3::new(a - r, b - r, c - r) / hstep;
            jtj += Mat3::from_cols(j * j.x, j * j.y, j * j.z);
            jtr += j * (r - mean0);
            n += 1.0;
        }
        if n < 200.0 {
            return None;
        }
        // The IMU prior: residual variance per sample / prior variance.
        let lambda = n * (current * current).max(1.0) / (prior * prior) * 1e-3;
        let hmat = jtj + Mat3::from_diagonal(Vec3::splat(lambda));
        if hmat.determinant().abs() < 1e-12 {
            return None;
        }
        let step = -(hmat.inverse() * (jtr + lambda * omega));
        let next = omega + step;
        let Some((r_next, _, _)) = rms(&residuals(next)) else { break };
        if r_next >= current {
            break;
        }
        omega = next;
        current = r_next;
        if step.length() < 0.005f32.to_radians() {
            break;
        }
    }
    let deg = omega.length().to_degrees();
    if current > 0.9 * rms0 || deg > opts.max_correction_deg || deg == 0.0 {
        return None;
    }
    let n = samples.len();
    Some(Alignment {
        correction: Quat::from_scaled_axis(omega),
        matches: n,
        inliers: n,
        residual_px: f32::NAN,
        photometric: true,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kabsch_and_triad_recover_a_rotation() {
        let r = Quat::from_euler(glam::EulerRot::YXZ, 0.03, -0.02, 0.01);
        let m = Mat3::from_quat(r);
        let a: Vec<Vec3> = (0..20)
            .map(|i| Vec3::new((i as f32 * 0.37).sin() * 0.4, (i as f32 * 0.71).cos() * 0.3, -1.0).normalize())
            .collect();
        let pairs: Vec<(Vec3, Vec3)> = a.iter().map(|&v| (v, m * v)).collect();
        let k = kabsch(&pairs);
        assert!((Quat::from_mat3(&k).dot(r)).abs() > 1.0 - 1e-6);
        let t = triad(pairs[0].0, pairs[5].0, pairs[0].1, pairs[5].1).unwrap();
        assert!((Quat::from_mat3(&t).dot(r)).abs() > 1.0 - 1e-6);
    }
}
