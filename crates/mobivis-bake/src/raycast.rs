//! The CPU reference ray caster: the same math as the GPU shader
//! (`mobivis-render/src/volume/raycast.wgsl`), one pixel at a time.

use glam::Vec3;
use mobivis_data::bricks::BrickGrid;
use mobivis_data::raycast::{
    Backdrop, LUT_SIZE, ShadowGrid, gradient_epsilon, intersect_box, sample_count, sample_offset, samples_in,
};
use mobivis_data::transfer::{AnalyticTf, lut_lookup};
use mobivis_data::transfer2d::Table2d;
use mobivis_data::{RaycastSettings, RenderMode, Volume};
use rayon::prelude::*;

/// Trilinear sample at texture coordinate `tc` with clamp-to-edge, voxel
/// centres at `(i + 0.5) / dims` — what a linear-filtered 3D texture does.
pub fn sample(vol: &Volume, tc: Vec3) -> f32 {
    let d = vol.dims();
    let f = |c: f32, n: u32| {
        let x = c * n as f32 - 0.5;
        let x0 = x.floor();
        let i0 = (x0 as i64).clamp(0, n as i64 - 1);
        let i1 = (x0 as i64 + 1).clamp(0, n as i64 - 1);
        (i0, i1, x - x0)
    };
    let (x0, x1, fx) = f(tc.x, d[0]);
    let (y0, y1, fy) = f(tc.y, d[1]);
    let (z0, z1, fz) = f(tc.z, d[2]);
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let c00 = lerp(vol.voxel(x0, y0, z0), vol.voxel(x1, y0, z0), fx);
    let c10 = lerp(vol.voxel(x0, y1, z0), vol.voxel(x1, y1, z0), fx);
    let c01 = lerp(vol.voxel(x0, y0, z1), vol.voxel(x1, y0, z1), fx);
    let c11 = lerp(vol.voxel(x0, y1, z1), vol.voxel(x1, y1, z1), fx);
    lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz)
}

/// Everything per volume that the inner loop needs.
struct Ctx<'a> {
    vol: &'a Volume,
    s: &'a RaycastSettings,
    extent: Vec3,
    texel: Vec3,
    lut: Vec<[f32; 4]>,
    lut_lo: f32,
    lut_inv: f32,
    grad_eps: f32,
    skip: Option<Skip<'a>>,
    backdrop: Option<&'a Backdrop>,
    /// The gradient-opacity table and its largest magnitude.
    gradient_table: Option<(Vec<f32>, f32)>,
    /// The 2D transfer function's table (it replaces `lut` in composite).
    table2d: Option<Table2d>,
    /// The transfer function in closed form (it replaces `lut` in composite).
    analytic: Option<AnalyticTf>,
    /// Volume shadows: composite shading lit from the grid's light.
    shadow: Option<&'a ShadowGrid>,
}

/// Empty-space skipping for [`render_skipping`]: a brick grid and the
/// occupancy of the settings' transfer function (or iso value).
#[derive(Debug, Clone, Copy)]
pub struct Skip<'a> {
    /// The grid.
    pub grid: &'a BrickGrid,
    /// 1 where rays sample the brick, 0 where they jump over it.
    pub occupancy: &'a [u8],
}

impl Ctx<'_> {
    fn tc(&self, p: Vec3) -> Vec3 {
        p / self.extent + 0.5
    }

    /// Where the ray `o + t·dir` leaves the brick holding `p`, when that
    /// brick is empty (the shader's `brick_at`, same formulas; the shader reads
    /// the occupancy once per brick, which takes the same samples).
    fn empty_brick_exit(&self, o: Vec3, dir: Vec3, p: Vec3) -> Option<f32> {
        let sk = self.skip?;
        let g = sk.grid;
        let vd = Vec3::new(g.volume_dims[0] as f32, g.volume_dims[1] as f32, g.volume_dims[2] as f32);
        let bd = Vec3::new(g.dims[0] as f32, g.dims[1] as f32, g.dims[2] as f32);
        let bs = g.brick as f32;
        let b = (self.tc(p) * vd / bs).floor().clamp(Vec3::ZERO, bd - 1.0);
        let i = ((b.z * bd.y + b.y) * bd.x + b.x) as usize;
        if sk.occupancy[i] != 0 {
            return None;
        }
        let lo = (b * bs / vd - 0.5) * self.extent;
        let hi = (((b + 1.0) * bs).min(vd) / vd - 0.5) * self.extent;
        let d = dir.to_array().map(|c| if c.abs() < 1e-8 { if c < 0.0 { -1e-8 } else { 1e-8 } } else { c });
        let d = Vec3::from_array(d);
        let t = (Vec3::select(d.cmpgt(Vec3::ZERO), hi, lo) - o) / d;
        Some(t.min_element())
    }

    fn value(&self, p: Vec3) -> f32 {
        sample(self.vol, self.tc(p))
    }

    fn gradient(&self, p: Vec3) -> Vec3 {
        let tc = self.tc(p);
        let sp = self.vol.spacing();
        let g = |axis: Vec3| sample(self.vol, tc + axis) - sample(self.vol, tc - axis);
        Vec3::new(
            g(Vec3::new(self.texel.x, 0.0, 0.0)) / (2.0 * sp.x),
            g(Vec3::new(0.0, self.texel.y, 0.0)) / (2.0 * sp.y),
            g(Vec3::new(0.0, 0.0, self.texel.z)) / (2.0 * sp.z),
        )
    }

    /// Two-sided Blinn–Phong from a headlight (`L = V = −dir`).
    fn shade(&self, rgb: Vec3, p: Vec3, dir: Vec3) -> Vec3 {
        self.shade_with(rgb, self.gradient(p), dir)
    }

    /// Composite shading at `p` with gradient `g`: [`Self::shade_with`], or
    /// with volume shadows two-sided Blinn–Phong from the grid's light, its
    /// diffuse and specular terms times the transmittance at `p` (a sample
    /// without a gradient, unshaded without shadows, keeps its ambient part
    /// and the rest times the transmittance).
    fn shade_lit(&self, rgb: Vec3, g: Vec3, dir: Vec3, p: Vec3) -> Vec3 {
        let Some(sh) = self.shadow else {
            return self.shade_with(rgb, g, dir);
        };
        let l = self.s.lighting;
        let t = sh.sample(p, self.extent);
        let len = g.length();
        if len <= self.grad_eps {
            return rgb * (l.ambient + (1.0 - l.ambient) * t);
        }
        let n = g / len;
        let h = (sh.light - dir).normalize_or_zero();
        let ndl = n.dot(sh.light).abs();
        let ndh = n.dot(h).abs();
        rgb * (l.ambient + t * l.diffuse * ndl) + Vec3::splat(t * l.specular * ndh.powf(l.shininess))
    }

    /// [`Self::shade`] with the gradient at the sample given.
    fn shade_with(&self, rgb: Vec3, g: Vec3, dir: Vec3) -> Vec3 {
        let len = g.length();
        if len <= self.grad_eps {
            return rgb;
        }
        let l = self.s.lighting;
        let ndl = (g / len).dot(-dir).abs();
        rgb * (l.ambient + l.diffuse * ndl) + Vec3::splat(l.specular * ndl.powf(l.shininess))
    }

    /// The gradient-opacity factor at `p` (the shader's `gradient_opacity`:
    /// the table read with a lerp).
    fn gradient_opacity(&self, p: Vec3) -> f32 {
        let Some((table, g_max)) = &self.gradient_table else {
            return 1.0;
        };
        let n = table.len() as f32;
        let x = (self.gradient(p).length() / g_max).clamp(0.0, 1.0) * (n - 1.0);
        let i = x.floor().min(n - 2.0);
        let (a, b) = (table[i as usize], table[i as usize + 1]);
        a + (b - a) * (x - i)
    }

    fn window(&self, v: f32) -> f32 {
        let (lo, hi) = self.s.window;
        ((v - lo) / (hi - lo).max(1e-20)).clamp(0.0, 1.0)
    }

    /// The pixel's colour and the samples its ray took.
    fn pixel(&self, px: u32, py: u32) -> ([f32; 3], u64) {
        let s = self.s;
        let (o, dir) = s.camera.ray(px as f32, py as f32, s.width, s.height);
        // Opaque geometry: its colour behind the volume, its depth ends the ray.
        let (bg, t_geom) = match self.backdrop {
            Some(b) => {
                let i = b.texel(px, py, s.width, s.height);
                let c = b.color[i];
                let bg = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) / 255.0;
                (bg, b.ray_t(i, dir, s.camera.ray_params(s.width, s.height).forward))
            }
            None => (Vec3::ZERO, f32::INFINITY),
        };
        let (tn, tf) = intersect_box(o, dir, self.extent * 0.5);
        let t0 = tn.max(0.0);
        if tf <= t0 {
            return (bg.to_array(), 0);
        }
        let n = sample_count(t0, tf, s.step);
        if n == 0 {
            return (bg.to_array(), 0);
        }
        let j = sample_offset(s, px, py);
        let (a, b) = s.clip.interval(o, dir, t0, tf.min(t_geom));
        let (k0, k1) = samples_in(t0, s.step, j, n, a, b);
        let at = |k: f32| o + dir * (t0 + (k + j) * s.step);
        // The next sample index: k + 1, or past the empty brick holding sample k.
        let next = |k: u32, p: Vec3| -> Option<u32> {
            let te = self.empty_brick_exit(o, dir, p)?;
            Some((((te - t0) / s.step - j).ceil().max(0.0) as u32).max(k + 1))
        };
        let mut taken = 0u64;
        match s.mode {
            RenderMode::Composite => {
                let mut c = Vec3::ZERO;
                let mut a = 0.0f32;
                let mut k = k0;
                while k < k1 {
                    let p = at(k as f32);
                    if let Some(kn) = next(k, p) {
                        k = kn;
                        continue;
                    }
                    k += 1;
                    taken += 1;
                    let u = (self.value(p) - self.lut_lo) * self.lut_inv;
                    // A 2D function reads its table at the gradient magnitude
                    // (the gradient then also shades).
                    let (mut e, grad) = match &self.table2d {
                        Some(t) => {
                            let g = self.gradient(p);
                            (t.lookup(u, g.length()), Some(g))
                        }
                        None => match &self.analytic {
                            Some(a) => (a.eval(u), None),
                            None => (lut_lookup(&self.lut, u), None),
                        },
                    };
                    if self.gradient_table.is_some() {
                        e[3] *= self.gradient_opacity(p);
                    }
                    if e[3] > 0.0 {
                        let mut rgb = Vec3::new(e[0], e[1], e[2]);
                        if s.tf.shade {
                            rgb = self.shade_lit(rgb, grad.unwrap_or_else(|| self.gradient(p)), dir, p);
                        }
                        c += (1.0 - a) * e[3] * rgb;
                        a += (1.0 - a) * e[3];
                        if a >= 0.99 {
                            break;
                        }
                    }
                }
                ((c + (1.0 - a) * bg).min(Vec3::ONE).to_array(), taken)
            }
            RenderMode::Mip | RenderMode::MinIp | RenderMode::Average => {
                if k1 <= k0 {
                    return (bg.to_array(), 0);
                }
                let mut acc = match s.mode {
                    RenderMode::Mip => f32::NEG_INFINITY,
                    RenderMode::MinIp => f32::INFINITY,
                    _ => 0.0,
                };
                // MinIP: the minimum between the first and the last sample
                // inside the object (at or above `iso`); `run` holds the
                // samples since the last one inside.
                let (mut run, mut inside) = (f32::INFINITY, false);
                for k in k0..k1 {
                    let v = self.value(at(k as f32));
                    match s.mode {
                        RenderMode::Mip => acc = acc.max(v),
                        RenderMode::MinIp if v >= s.iso => {
                            acc = acc.min(run.min(v));
                            run = f32::INFINITY;
                            inside = true;
                        }
                        RenderMode::MinIp if inside => run = run.min(v),
                        RenderMode::MinIp => {}
                        _ => acc += v,
                    }
                }
                if s.mode == RenderMode::MinIp && !inside {
                    return (bg.to_array(), (k1 - k0) as u64);
                }
                if s.mode == RenderMode::Average {
                    acc /= (k1 - k0) as f32;
                }
                ([self.window(acc); 3], (k1 - k0) as u64)
            }
            RenderMode::Iso => {
                let mut k = k0;
                while k < k1 {
                    let t = t0 + (k as f32 + j) * s.step;
                    if let Some(kn) = next(k, o + dir * t) {
                        k = kn;
                        continue;
                    }
                    taken += 1;
                    if self.value(o + dir * t) >= s.iso {
                        let mut b = t;
                        if k > k0 {
                            let mut a = t - s.step;
                            for _ in 0..8 {
                                let m = 0.5 * (a + b);
                                if self.value(o + dir * m) >= s.iso {
                                    b = m;
                                } else {
                                    a = m;
                                }
                            }
                        }
                        let rgb = self.shade(Vec3::from_array(s.iso_color), o + dir * b, dir);
                        return (rgb.min(Vec3::ONE).to_array(), taken + 8);
                    }
                    k += 1;
                }
                (bg.to_array(), taken)
            }
        }
    }
}

/// Renders `vol` with `settings` on the CPU: RGBA8, rows top to bottom.
pub fn render(vol: &Volume, settings: &RaycastSettings) -> Vec<u8> {
    render_in_range(vol, settings, vol.range())
}

/// [`render`] with the transfer function spread over `range` instead of
/// the volume's own (a decoded compressed volume keeps its source's range).
pub fn render_in_range(vol: &Volume, settings: &RaycastSettings, range: (f32, f32)) -> Vec<u8> {
    render_skipping(vol, settings, range, None).0
}

/// [`render_in_range`] with empty-space skipping where `skip` is given
/// (composite and iso; the projections sample everything), and the samples
/// the rays took — the CPU twin of the ray caster's skipping.
pub fn render_skipping(
    vol: &Volume,
    settings: &RaycastSettings,
    range: (f32, f32),
    skip: Option<Skip<'_>>,
) -> (Vec<u8>, u64) {
    render_with(vol, settings, range, skip, None)
}

/// [`render_skipping`] composited with opaque geometry where `backdrop` is
/// given: rays stop at its depth and the volume goes over its colour.
pub fn render_with(
    vol: &Volume,
    settings: &RaycastSettings,
    range: (f32, f32),
    skip: Option<Skip<'_>>,
    backdrop: Option<&Backdrop>,
) -> (Vec<u8>, u64) {
    render_lit(vol, settings, range, skip, backdrop, None)
}

/// [`render_with`] with volume shadows where `shadow` is given (composite
/// with shading: lit from the grid's light, attenuated by its
/// transmittance; [`ShadowGrid`]).
pub fn render_lit(
    vol: &Volume,
    settings: &RaycastSettings,
    range: (f32, f32),
    skip: Option<Skip<'_>>,
    backdrop: Option<&Backdrop>,
    shadow: Option<&ShadowGrid>,
) -> (Vec<u8>, u64) {
    let span = (range.1 - range.0).max(1e-20);
    let d = vol.dims();
    let ctx = Ctx {
        vol,
        s: settings,
        extent: vol.extent(),
        texel: Vec3::new(1.0 / d[0] as f32, 1.0 / d[1] as f32, 1.0 / d[2] as f32),
        lut: settings.lut(range),
        lut_lo: range.0,
        lut_inv: 1.0 / span,
        grad_eps: gradient_epsilon(range, vol.spacing().min_element()),
        skip,
        backdrop,
        gradient_table: settings.tf.gradient_table(),
        table2d: settings.table2d(range),
        analytic: settings.analytic(range),
        shadow,
    };
    debug_assert_eq!(ctx.lut.len(), LUT_SIZE);
    let (w, h) = (settings.width, settings.height);
    let rows: Vec<(Vec<u8>, u64)> = (0..h)
        .into_par_iter()
        .map(|py| {
            let mut row = Vec::with_capacity(w as usize * 4);
            let mut taken = 0;
            for px in 0..w {
                let (c, n) = ctx.pixel(px, py);
                taken += n;
                row.extend(c.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8));
                row.push(255);
            }
            (row, taken)
        })
        .collect();
    let samples = rows.iter().map(|r| r.1).sum();
    (rows.into_iter().flat_map(|r| r.0).collect(), samples)
}

/// The CPU twin of the MPR pass: pixel `(px, py)` of `plane` is the
/// windowed trilinear value at its point (grey, RGBA8), black outside the
/// volume box.
pub fn mpr(vol: &Volume, plane: &mobivis_data::slices::MprPlane, window: (f32, f32)) -> Vec<u8> {
    let ext = vol.extent();
    let half = ext * 0.5 + Vec3::splat(1e-4);
    let inv = 1.0 / (window.1 - window.0).max(1e-20);
    let mut out = Vec::with_capacity((plane.width * plane.height * 4) as usize);
    for py in 0..plane.height {
        for px in 0..plane.width {
            let pos = plane.position(px, py);
            let g = if pos.abs().cmpgt(half).any() {
                0
            } else {
                let v = sample(vol, pos / ext + Vec3::splat(0.5));
                (((v - window.0) * inv).clamp(0.0, 1.0) * 255.0).round() as u8
            };
            out.extend([g, g, g, 255]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use mobivis_data::{Camera, Lighting, TransferFunction, ViewAxis, VoxelData, synthetic};

    fn settings(vol: &Volume, mode: RenderMode, view: ViewAxis) -> RaycastSettings {
        let d = vol.dims();
        let (ca, ra) = view.image_axes();
        let axis = view.axis();
        RaycastSettings {
            mode,
            camera: Camera::exact_view(view, vol.extent()),
            width: d[ca],
            height: d[ra],
            step: vol.spacing()[axis],
            step_voxels: 1.0,
            jitter: false,
            window: vol.range(),
            iso: 0.5,
            iso_color: [1.0; 3],
            tf: TransferFunction::window_ramp(vol.range().0, vol.range().1),
            lighting: Lighting::default(),
            clip: Default::default(),
            sampling: Default::default(),
        }
    }

    #[test]
    fn constant_volume_projections_are_that_constant() {
        let vol = Volume::new([6, 5, 4], Vec3::ONE, VoxelData::F32(vec![0.25; 120])).unwrap();
        for mode in [RenderMode::Mip, RenderMode::MinIp, RenderMode::Average] {
            let mut s = settings(&vol, mode, ViewAxis::PosZ);
            s.window = (0.0, 1.0);
            s.iso = 0.25; // MinIP: every sample is inside the object
            let img = render(&vol, &s);
            assert_eq!(img.len(), 6 * 5 * 4);
            for p in img.chunks(4) {
                assert_eq!(p[0], 64, "{mode:?}"); // 0.25 · 255 = 63.75
            }
        }
    }

    #[test]
    fn minip_takes_the_minimum_inside_the_object() {
        // Air (0) around a box of tissue (1) with a cavity (0.3) at its
        // centre, symmetric in x and y so the image's orientation is moot.
        let n = 8usize;
        let mut v = vec![0.0f32; n * n * n];
        for z in 1..=6 {
            for y in 2..=5 {
                for x in 2..=5 {
                    let cavity = (3..=4).contains(&x) && (3..=4).contains(&y) && (3..=4).contains(&z);
                    v[x + n * (y + n * z)] = if cavity { 0.3 } else { 1.0 };
                }
            }
        }
        let vol = Volume::new([8, 8, 8], Vec3::ONE, VoxelData::F32(v)).unwrap();
        let mut s = settings(&vol, RenderMode::MinIp, ViewAxis::PosZ);
        s.window = (0.0, 1.0);
        let at = |img: &[u8], x: usize, y: usize| img[(x + n * y) * 4];
        for thr in [0.5, 0.3] {
            s.iso = thr;
            let img = render(&vol, &s);
            // Through the cavity: its value, not the air's 0.
            assert_eq!(at(&img, 3, 3), 77, "threshold {thr}"); // 0.3f32 · 255 = 76.500003 → 77
            // Through tissue only: 1.
            assert_eq!(at(&img, 2, 2), 255, "threshold {thr}");
            // Missing the object: the background.
            assert_eq!(at(&img, 0, 0), 0, "threshold {thr}");
        }
        // No threshold: the plain minimum, the air's 0 everywhere.
        s.iso = f32::MIN;
        assert!(render(&vol, &s).chunks(4).all(|p| p[0] == 0));
        // A threshold above the cavity but below the tissue still spans it:
        // the cavity lies between the tissue's first and last samples.
        s.iso = 0.9;
        assert_eq!(at(&render(&vol, &s), 4, 4), 77);
    }

    #[test]
    fn exact_mip_equals_voxel_maximum() {
        let vol = synthetic::shepp_logan(24);
        for view in [ViewAxis::PosZ, ViewAxis::NegX, ViewAxis::PosY] {
            let s = settings(&vol, RenderMode::Mip, view);
            let img = render(&vol, &s);
            let (ca, ra) = view.image_axes();
            let d = vol.dims();
            let (_, up, right) = view.basis();
            for py in 0..d[ra] {
                for px in 0..d[ca] {
                    // Column index along `right`, row 0 at the top of `up`.
                    let mut idx = [0i64; 3];
                    let ci = if right[ca] > 0.0 { px as i64 } else { (d[ca] - 1 - px) as i64 };
                    let ri = if up[ra] > 0.0 { (d[ra] - 1 - py) as i64 } else { py as i64 };
                    idx[ca] = ci;
                    idx[ra] = ri;
                    let mut m = f32::NEG_INFINITY;
                    for k in 0..d[view.axis()] as i64 {
                        idx[view.axis()] = k;
                        m = m.max(vol.voxel(idx[0], idx[1], idx[2]));
                    }
                    // Equal up to output rounding (ties like 76.5 may go either way).
                    let expect = m / 1000.0 * 255.0;
                    let got = img[((py * d[ca] + px) * 4) as usize] as f32;
                    assert!((got - expect).abs() <= 0.5 + 1e-3, "{view:?} pixel {px},{py}: {got} vs {expect}");
                }
            }
        }
    }

    #[test]
    fn opaque_composite_of_a_ball_shows_its_colour_where_it_hits() {
        // A ball of 200 in 0, TF: fully opaque white above 100, transparent below.
        let vol = synthetic::sphere(32, 0.6, 200, 0);
        let mut s = settings(&vol, RenderMode::Composite, ViewAxis::PosZ);
        s.tf = TransferFunction::from_json(
            r#"{"name":"t","color":[[0,1,1,1],[255,1,1,1]],"opacity":[[0,0],[99,0],[101,1],[255,1]],"shade":false}"#,
        )
        .unwrap();
        let img = render(&vol, &s);
        let centre = img[((16 * 32 + 16) * 4) as usize];
        let corner = img[0];
        assert_eq!(centre, 255);
        assert_eq!(corner, 0);
    }

    #[test]
    fn iso_hits_a_sphere_at_its_radius() {
        // f = |p| over a 33³ grid; the 0.5 iso surface is the sphere of radius 0.5.
        let n = 33u32;
        let mut data = Vec::new();
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let p = (Vec3::new(i as f32, j as f32, k as f32) + 0.5) / n as f32 * 2.0 - 1.0;
                    data.push(1.0 - p.length());
                }
            }
        }
        let vol = Volume::new([n; 3], Vec3::splat(2.0 / n as f32), VoxelData::F32(data)).unwrap();
        let mut s = settings(&vol, RenderMode::Iso, ViewAxis::PosZ);
        s.step = 0.05;
        // Pixels whose centre lies within radius 0.5 - margin are hit; beyond 0.5 + margin are not.
        let img = render(&vol, &s);
        for py in 0..n {
            for px in 0..n {
                let (o, _) = s.camera.ray(px as f32, py as f32, n, n);
                let r = (o.x * o.x + o.y * o.y).sqrt();
                let hit = img[((py * n + px) * 4) as usize] > 0;
                if r < 0.45 {
                    assert!(hit, "{px},{py} r={r}");
                }
                if r > 0.55 {
                    assert!(!hit, "{px},{py} r={r}");
                }
            }
        }
    }
}
