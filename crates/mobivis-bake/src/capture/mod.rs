//! (One file of about 1,000 lines: registration, exposure, merging and the
//! response fit share the per-frame state of one pass over the scan; the
//! matchers live in `align.rs`, the joint exposure solve in `exposure.rs`,
//! the gauge and the rejected alignments in `gauge.rs`, the errors against
//! a truth in `metrics.rs`, the response model in `response.rs`, the
//! synthetic scans in `synth.rs`.)
//!
//! HDR environment capture from a turning phone (after Kán,
//! Unterguggenberger & Kaufmann 2015): 8-bit frames with orientations →
//! one spherical HDR map.
//!
//! [`capture_environment`] runs, frame by frame in capture order:
//!
//! 1. **render what is accumulated** in the frame's reported camera: each
//!    pixel's world ray looked up in the already registered frames (the
//!    one that sees it farthest from its border), bilinear, linearized with
//!    the camera response and divided by that frame's exposure — at the
//!    frames' own resolution, because the output map is too coarse for
//!    pixel-accurate features;
//! 2. **exposure** (when the manifest has none): the median ratio of the
//!    frame's linear luminance to the view's over pixels well exposed in
//!    both (LDR → HDR); the first frame defines exposure 1;
//! 3. **alignment** (`align`): FAST-9 + BRIEF features of the frame and
//!    of the view (rendered with the estimated exposure and the response),
//!    matched and fitted with RANSAC on a rotation ([`align`]); the view and
//!    the exposure are then redone at the refined orientation.
//!
//! Registered frames agree with each other but share the first frame's
//! orientation error; the IMU's errors are zero-mean, so the mean of
//! `q_reported · q_refined⁻¹` over the aligned frames is the gauge
//! rotation, applied to them all — less the frames whose disagreement with
//! it the IMU's noise cannot explain, which fall back to their IMU pose
//! ([`FrameReport::rejected`]). The exposures are then **solved jointly**
//! from every overlapping pair at the final poses. Then every frame is **merged** into the
//! equirectangular map (`2 × 2` or more taps per map pixel) with a per
//! channel weight that trusts mid-tones (zero within `clip` codes of black
//! and white, [`code_weight`]) and feathers frame borders; directions seen
//! only clipped keep the largest clipped value (a lower bound); directions
//! never seen are **filled** by push-pull from coarser levels and left out
//! of the **coverage** mask.
//!
//! With [`ResponseMode::Recover`] the response is solved à la
//! Debevec–Malik ([`response`]) from points seen by several frames: with
//! the manifest's exposures when every frame has one, else with exposures
//! estimated under an sRGB first guess (then the frames are registered
//! again under the recovered curve).

pub mod align;
mod exposure;
mod gauge;
mod metrics;
pub mod response;
pub mod synth;

use glam::{Quat, Vec3};
use mobivis_data::HdrImage;
use mobivis_data::capture::{FrameCamera, Pinhole, Response, code_weight, luminance};
use mobivis_data::env::equirect_direction;
use rayon::prelude::*;

use imageproc::image::GrayImage;

pub use align::{AlignOptions, Alignment};
pub use metrics::{highlight_ratio, irradiance_error, median_log2_error, resample_equirect, scaled, sh9_band_energy};

/// A small deterministic random generator (SplitMix64).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f32 {
        let u1 = self.unit().max(1e-7);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
    }
}

/// One 8-bit frame with its reported camera.
#[derive(Debug, Clone)]
pub struct CaptureFrame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width × height` codes, rows top to bottom.
    pub rgb: Vec<[u8; 3]>,
    /// Reported orientation and intrinsics.
    pub camera: FrameCamera,
    /// Reported relative exposure, if any.
    pub exposure: Option<f32>,
}

/// How the camera response is known.
#[derive(Debug, Clone, PartialEq)]
pub enum ResponseMode {
    /// A known curve (sRGB by default).
    Known(Response),
    /// Solve for it (Debevec–Malik).
    Recover,
}

/// Options of [`capture_environment`].
#[derive(Debug, Clone)]
pub struct CaptureOptions {
    /// Output map width (2:1 equirect).
    pub width: u32,
    /// Output map height.
    pub height: u32,
    /// The response.
    pub response: ResponseMode,
    /// Refine orientations by feature matching.
    pub align: bool,
    /// Whether and when frames that features could not place are aligned
    /// photometrically ([`align::align_photometric`]).
    pub photometric: Photometric,
    /// Matcher parameters.
    pub align_options: AlignOptions,
    /// Codes within this distance of 0 or 255 get zero merge weight.
    pub clip: f32,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        CaptureOptions {
            width: 1024,
            height: 512,
            response: ResponseMode::Known(Response::Srgb),
            align: true,
            photometric: Photometric::After,
            align_options: AlignOptions::default(),
            clip: 4.0,
        }
    }
}

/// When [`CaptureOptions::photometric`] aligns photometrically.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Photometric {
    /// Never: frames without features keep their IMU orientation.
    Off,
    /// After all the feature-aligned frames (the default): in waves outwards
    /// from them, each frame of a wave against the frames placed before it,
    /// then once more against all. The feature-aligned frames never align
    /// against a photometric one, so a fit that settles in a wrong minimum
    /// (a blank wall) misleads none of them. For scans of some featureless
    /// sky.
    After,
    /// In capture order, as the fallback of each frame's feature alignment:
    /// later frames align against photometric ones too. For scans with
    /// next to no features (a clear sky all round), where `After` has
    /// nothing to start from; on a blank wall one wrong fit spreads.
    InOrder,
}

/// What happened to one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameReport {
    /// Refined (or reported) camera-to-world orientation.
    pub orientation: Quat,
    /// Relative exposure used (estimated, or the manifest's).
    pub exposure: f32,
    /// Whether the exposure was estimated from the overlap.
    pub exposure_estimated: bool,
    /// RMS inlier distance of the feature alignment, pixels (`None`: not
    /// aligned by features).
    pub residual_px: Option<f32>,
    /// How the orientation was found: `features`, `photometric` (no
    /// features: the image itself matched), `burst` (a burst member, its
    /// first frame's pose) or `imu` (as reported, only the gauge applied).
    pub method: &'static str,
    /// Angle between the reported and the final orientation, degrees.
    pub correction_deg: f32,
    /// Descriptor matches and RANSAC inliers (0 when not aligned).
    pub matches: usize,
    /// RANSAC inliers.
    pub inliers: usize,
    /// Why the frame's alignment was not believed (it then keeps its IMU
    /// pose, `method` `imu`), if it was not.
    pub rejected: Option<String>,
}

/// The captured environment.
#[derive(Debug, Clone)]
pub struct CaptureResult {
    /// The equirectangular HDR map (relative radiance: frame 0 at exposure 1
    /// unless the manifest gives exposures), unseen directions filled.
    pub map: HdrImage,
    /// Per map pixel: 1 where some frame saw the direction, 0 where filled.
    pub coverage: Vec<u8>,
    /// Solid-angle fraction of the sphere seen.
    pub coverage_fraction: f32,
    /// Per frame, in manifest order.
    pub frames: Vec<FrameReport>,
    /// The response used (the recovered table under `Recover`).
    pub response: Response,
}

/// A registered frame: codes, final camera and exposure.
struct Registered<'a> {
    frame: &'a CaptureFrame,
    camera: FrameCamera,
    exposure: f32,
    axis: Vec3,
    cos_reach: f32,
}

/// Half the diagonal field of view of a frame, radians.
fn half_diagonal(p: &Pinhole, w: u32, h: u32) -> f32 {
    let x = (w as f32 * 0.5) / p.fx;
    let y = (h as f32 * 0.5) / p.fy;
    (x * x + y * y).sqrt().atan()
}

impl<'a> Registered<'a> {
    fn new(frame: &'a CaptureFrame, camera: FrameCamera, exposure: f32) -> Self {
        let reach = half_diagonal(&camera.pinhole, frame.width, frame.height);
        Registered { frame, camera, exposure, axis: camera.orientation * Vec3::NEG_Z, cos_reach: reach.cos() }
    }

    /// Pixel position and its distance to the nearest border (pixels), or
    /// `None` outside the frame.
    fn locate(&self, d: Vec3) -> Option<(f32, f32, f32)> {
        if d.dot(self.axis) < self.cos_reach - 1e-3 {
            return None;
        }
        let p = self.camera.project_world(d)?;
        let (w, h) = (self.frame.width as f32, self.frame.height as f32);
        if p.x < 0.0 || p.y < 0.0 || p.x > w - 1.0 || p.y > h - 1.0 {
            return None;
        }
        let border = p.x.min(p.y).min(w - 1.0 - p.x).min(h - 1.0 - p.y);
        Some((p.x, p.y, border))
    }

    /// Bilinear linear RGB (÷ exposure) at a pixel position, and per
    /// channel the largest code of the four taps (a tap at white makes the
    /// interpolated value a lower bound only).
    fn sample(&self, x: f32, y: f32, table: &[f32; 256]) -> ([f32; 3], [f32; 3]) {
        let w = self.frame.width as usize;
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(self.frame.height as usize - 1));
        let (ax, ay) = (x - x0 as f32, y - y0 as f32);
        let px = &self.frame.rgb;
        let taps = [
            (x0, y0, (1.0 - ax) * (1.0 - ay)),
            (x1, y0, ax * (1.0 - ay)),
            (x0, y1, (1.0 - ax) * ay),
            (x1, y1, ax * ay),
        ];
        let mut lin = [0f32; 3];
        let mut code = [0f32; 3];
        for (tx, ty, wt) in taps {
            let c = px[ty * w + tx];
            for k in 0..3 {
                lin[k] += wt * table[c[k] as usize];
                code[k] = code[k].max(c[k] as f32);
            }
        }
        (lin.map(|v| v / self.exposure), code)
    }
}

/// The radiance already accumulated, seen from `camera` (`w × h`): per
/// pixel the registered frame that sees the ray best — the largest
/// [`code_weight`] of its brightest channel times a feather of the
/// distance to its border —; `None` where no frame sees it unclipped.
fn render_registered(
    regs: &[Registered<'_>],
    camera: &FrameCamera,
    w: u32,
    h: u32,
    table: &[f32; 256],
    clip: f32,
) -> Vec<Option<[f32; 3]>> {
    let reach = half_diagonal(&camera.pinhole, w, h);
    let axis = camera.orientation * Vec3::NEG_Z;
    let near: Vec<&Registered<'_>> = regs
        .iter()
        .filter(|r| axis.dot(r.axis) > (reach + r.cos_reach.acos()).min(std::f32::consts::PI).cos())
        .collect();
    let feather = (w.min(h) as f32 * 0.08).max(1.0);
    (0..w * h)
        .into_par_iter()
        .map(|p| {
            let d = camera.world_ray((p % w) as f32, (p / w) as f32);
            let mut best: Option<(f32, [f32; 3])> = None;
            for r in &near {
                let Some((x, y, b)) = r.locate(d) else { continue };
                let (lin, code) = r.sample(x, y, table);
                let hi = code[0].max(code[1]).max(code[2]);
                if hi >= 255.0 - clip {
                    continue;
                }
                let score = (code_weight(hi, clip) + 1e-3) * (b / feather).min(1.0);
                if best.is_none_or(|(s, _)| score > s) {
                    best = Some((score, lin));
                }
            }
            best.map(|(_, lin)| lin)
        })
        .collect()
}

/// The exposure of a frame from its overlap with the rendered view: the
/// median ratio of the frame's linear luminance to the view's. A first
/// estimate uses the pixels the frame shows well exposed; then the pixels
/// are chosen by what the view *predicts* (luminance 0.05…0.8 of white at
/// that exposure), twice, so that sensor noise near black and clipping near
/// white do not bias the selection. `None` with fewer than 64 pixels.
fn estimate_exposure(frame: &CaptureFrame, view: &[Option<[f32; 3]>], table: &[f32; 256], clip: f32) -> Option<f32> {
    let ok = exposure::WellExposed::new(table, clip);
    let pairs: Vec<(f32, f32, bool)> = frame
        .rgb
        .iter()
        .zip(view)
        .filter_map(|(c, v)| {
            let v = (*v)?;
            let lv = luminance(v);
            let lf = luminance([table[c[0] as usize], table[c[1] as usize], table[c[2] as usize]]);
            (lv > 0.0).then_some((lf, lv, ok.unclipped(f32::from(c[0].max(c[1]).max(c[2])))))
        })
        .collect();
    let median =
        |mut r: Vec<f32>, min: usize| -> Option<f32> { if r.len() < min { None } else { exposure::median(&mut r) } };
    let mut e = median(pairs.iter().filter(|p| p.2 && ok.bright_enough(p.0)).map(|p| p.0 / p.1).collect(), 64)?;
    let by_prediction = |e: f32, lo: f32, hi: f32| -> Vec<f32> {
        pairs.iter().filter(|p| p.2 && (lo..=hi).contains(&(p.1 * e))).map(|p| p.0 / p.1).collect()
    };
    for _ in 0..3 {
        // Mid-tones when there are enough of them, else a wider range (a
        // dark bracket shows little but its lights).
        let next = median(by_prediction(e, 0.05, 0.8), 32).or_else(|| median(by_prediction(e, 0.01, 0.9), 16));
        match next {
            Some(n) => e = n,
            None => break,
        }
    }
    Some(e)
}

/// Grey codes (Rec. 601 luma) of an 8-bit frame.
fn grey_of_codes(frame: &CaptureFrame) -> GrayImage {
    let px = frame.rgb.iter().map(|c| ((299 * c[0] as u32 + 587 * c[1] as u32 + 114 * c[2] as u32 + 500) / 1000) as u8);
    GrayImage::from_raw(frame.width, frame.height, px.collect()).expect("sizes agree")
}

/// Grey codes of a rendered view at `exposure` through `response`, and
/// where it is usable.
fn grey_of_view(
    view: &[Option<[f32; 3]>],
    w: u32,
    h: u32,
    exposure: f32,
    response: &Response,
) -> (GrayImage, Vec<bool>) {
    let enc = |v: f32| (response.encode(v * exposure) * 255.0).round().clamp(0.0, 255.0) as u32;
    let px: Vec<u8> = view
        .iter()
        .map(|v| match v {
            Some(c) => ((299 * enc(c[0]) + 587 * enc(c[1]) + 114 * enc(c[2]) + 500) / 1000) as u8,
            None => 0,
        })
        .collect();
    (GrayImage::from_raw(w, h, px).expect("sizes agree"), view.iter().map(Option::is_some).collect())
}

/// The registration state of one frame.
#[derive(Clone, Copy)]
struct State {
    orientation: Quat,
    exposure: f32,
    /// Usable as a reference (frame 0, aligned or inheriting a burst).
    anchored: bool,
    alignment: Option<Alignment>,
}

/// The burst members measured against the previous member: the steps seen
/// (the fallback of a member with too little in common) and per member
/// `(previous member, exposure ratio to it)`.
struct Bursts {
    steps: Vec<f32>,
    links: Vec<Option<(usize, f32)>>,
}

/// What every registration step reads.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    response: &'a Response,
    table: &'a [f32; 256],
    opts: &'a CaptureOptions,
}

/// How [`align_one`] aligns.
#[derive(Clone, Copy, PartialEq)]
enum Method {
    /// Not at all: the exposure only.
    None,
    /// Features.
    Features,
    /// Features, else photometrically.
    Either,
    /// Photometrically.
    Photometric,
}

/// Aligns frame `j` (from `start`) against the anchored frames other than
/// itself and re-estimates its exposure: `(orientation, exposure,
/// alignment)`; the alignment is `None` when matching failed (the
/// orientation is then `start`).
fn align_one(
    j: usize,
    start: Quat,
    frames: &[CaptureFrame],
    states: &[State],
    ctx: &Ctx<'_>,
    method: Method,
) -> (Quat, f32, Option<Alignment>) {
    let Ctx { response, table, opts } = *ctx;
    let f = &frames[j];
    let registered = |anchored_only: bool| -> Vec<Registered<'_>> {
        (0..states.len())
            .filter(|&i| i != j && (states[i].anchored || !anchored_only))
            .map(|i| {
                Registered::new(
                    &frames[i],
                    FrameCamera { orientation: states[i].orientation, ..frames[i].camera },
                    states[i].exposure,
                )
            })
            .collect()
    };
    let regs = registered(true);
    let keep_exposure = f.exposure.is_some() || j == 0;
    let mut exposure = states[j].exposure;
    let camera = FrameCamera { orientation: start, ..f.camera };
    let view = render_registered(&regs, &camera, f.width, f.height, table, opts.clip);
    if !keep_exposure {
        match estimate_exposure(f, &view, table, opts.clip) {
            Some(e) => exposure = e,
            // Nothing anchored overlaps (the zenith above a ring of clear
            // sky that features could not place): the frames as placed by
            // the IMU, which is close enough for a smooth sky's exposure.
            None => {
                let view = render_registered(&registered(false), &camera, f.width, f.height, table, opts.clip);
                if let Some(e) = estimate_exposure(f, &view, table, opts.clip) {
                    exposure = e;
                }
            }
        }
    }
    if method == Method::None {
        return (start, exposure, None);
    }
    let (grey_view, mask) = grey_of_view(&view, f.width, f.height, exposure, response);
    let grey = grey_of_codes(f);
    let photometric = || align::align_photometric(&grey, &grey_view, &mask, &f.camera.pinhole, &opts.align_options);
    let features = || align::align_frame(&grey, &grey_view, &mask, &f.camera.pinhole, &opts.align_options, j as u64);
    let found = match method {
        Method::Photometric => photometric(),
        Method::Either => features().or_else(photometric),
        _ => features(),
    };
    let Some(a) = found else {
        return (start, exposure, None);
    };
    let refined = FrameCamera { orientation: (start * a.correction).normalize(), ..camera };
    if !keep_exposure {
        let view = render_registered(&regs, &refined, f.width, f.height, table, opts.clip);
        if let Some(e) = estimate_exposure(f, &view, table, opts.clip) {
            exposure = e;
        }
    }
    (refined.orientation, exposure, Some(a))
}

/// The first frame of `j`'s burst: an earlier frame whose reported
/// orientation equals `j`'s (a bracketed burst has one IMU reading and one
/// pose, so its members share the first frame's registration).
/// A burst member takes its base's pose (one pose, one pixel grid).
fn follow_base(states: &mut [State], j: usize, base: usize) {
    states[j].orientation = states[base].orientation;
    states[j].anchored = states[base].anchored;
}

fn burst_base(j: usize, frames: &[CaptureFrame]) -> Option<usize> {
    let q = frames[j].camera.orientation;
    (0..j).find(|&i| mobivis_data::capture::orientation_error_deg(frames[i].camera.orientation, q) < 1e-3)
}

/// Every photometrically aligned frame once more, against all the others
/// (in parallel: each against the others' poses of before).
fn realign_photometric(frames: &[CaptureFrame], states: &mut [State], ctx: &Ctx<'_>) {
    let again: Vec<(usize, Quat, f32, Alignment)> = (1..frames.len())
        .into_par_iter()
        .filter(|&j| states[j].alignment.is_some_and(|a| a.photometric))
        .filter_map(|j| {
            let (q, e, a) = align_one(j, states[j].orientation, frames, states, ctx, Method::Photometric);
            a.map(|a| (j, q, e, a))
        })
        .collect();
    for (j, q, e, a) in again {
        states[j].orientation = q;
        states[j].exposure = e;
        states[j].alignment = Some(a);
    }
}

/// Registration of every frame (orientation, exposure): a sequential pass
/// in capture order, retries of the frames that failed against everything
/// anchored since, one refinement pass of every frame against all the
/// others, the photometric pass over what features could not place, then
/// the gauge.
fn register(frames: &[CaptureFrame], response: &Response, opts: &CaptureOptions) -> Vec<FrameReport> {
    let table = response.decode_table();
    let n = frames.len();
    let mut states: Vec<State> = frames
        .iter()
        .enumerate()
        .map(|(j, f)| State {
            orientation: f.camera.orientation,
            exposure: f.exposure.unwrap_or(1.0),
            anchored: j == 0,
            alignment: None,
        })
        .collect();
    let mut estimated = vec![false; n];
    let mut rejected: Vec<Option<String>> = vec![None; n];
    let reject = |j: usize, d: f32, b: f32, states: &mut Vec<State>, why: &mut Vec<Option<String>>| {
        states[j].orientation = frames[j].camera.orientation;
        states[j].anchored = false;
        states[j].alignment = None;
        why[j] = Some(format!("disagrees with the IMU by {d:.2}° (more than the scan's noise explains: {b:.2}°)"));
    };
    let mut bursts = Bursts { steps: Vec::new(), links: vec![None; n] };
    let bases: Vec<Option<usize>> = (0..n).map(|j| burst_base(j, frames)).collect();
    let ctx = Ctx { response, table: &table, opts };
    let by_features = if opts.photometric == Photometric::InOrder { Method::Either } else { Method::Features };
    let step = |j: usize, states: &mut Vec<State>, visible: usize, estimated: &mut Vec<bool>, bursts: &mut Bursts| {
        if frames[j].exposure.is_none() && j > 0 {
            estimated[j] = true;
        }
        if let Some(b) = bases[j] {
            // A burst member: the base's pose; its exposure from the
            // previous member, pixel to pixel (one pose, one pixel grid).
            follow_base(states, j, b);
            if frames[j].exposure.is_none() {
                let prev = if bases[j - 1] == Some(b) || j - 1 == b { j - 1 } else { b };
                let p = &frames[prev];
                let e_prev = states[prev].exposure;
                let view: Vec<Option<[f32; 3]>> = p
                    .rgb
                    .iter()
                    .map(|c| {
                        (f32::from(c[0].max(c[1]).max(c[2])) < 255.0 - opts.clip)
                            .then(|| c.map(|k| table[k as usize] / e_prev))
                    })
                    .collect();
                if p.rgb.len() == frames[j].rgb.len()
                    && let Some(e) = estimate_exposure(&frames[j], &view, &table, opts.clip)
                {
                    states[j].exposure = e;
                    bursts.steps.push(e / e_prev);
                    bursts.links[j] = Some((prev, e / e_prev));
                } else if !bursts.steps.is_empty() {
                    // Too little in common (a sun alone in a dark bracket):
                    // a burst steps by one EV bias, the median step seen.
                    let m = exposure::median(&mut bursts.steps.clone()).unwrap_or(1.0);
                    states[j].exposure = e_prev * m;
                    bursts.links[j] = Some((prev, m));
                } else {
                    let (_, e, _) =
                        align_one(j, states[b].orientation, &frames[..visible], &states[..visible], &ctx, Method::None);
                    states[j].exposure = e;
                }
            }
            return;
        }
        let start = states[j].orientation;
        let method = if opts.align { by_features } else { Method::None };
        let (q, e, a) = align_one(j, start, &frames[..visible], &states[..visible], &ctx, method);
        states[j].exposure = e;
        if a.is_some() || !opts.align {
            states[j].orientation = q;
            states[j].alignment = a;
            states[j].anchored = true;
        }
    };
    // 1. In capture order, against what came before.
    for j in 1..n {
        if frames[j].exposure.is_none() {
            states[j].exposure = states[j - 1].exposure;
        }
        step(j, &mut states, j + 1, &mut estimated, &mut bursts);
    }
    if opts.align {
        // 2. Frames that failed, against everything anchored since.
        for _ in 0..2 {
            for j in 1..n {
                if !states[j].anchored {
                    step(j, &mut states, n, &mut estimated, &mut bursts);
                }
            }
        }
        // 3. Every aligned frame once more against all the others.
        for j in 0..n {
            if (states[j].alignment.is_some() || j == 0) && bases[j].is_none() {
                let start = states[j].orientation;
                let (q, e, a) = align_one(j, start, frames, &states, &ctx, by_features);
                if let Some(a) = a {
                    states[j].orientation = q;
                    states[j].alignment = Some(a);
                    if j > 0 {
                        states[j].exposure = e;
                    }
                }
            }
        }
        // 4. What features could not place (sky), photometrically: in
        // waves, each frame of a wave against the frames placed before it
        // (features, earlier waves), never against its own wave's. The
        // feature-aligned frames are final by now, so a photometric fit
        // that settles wrongly (a blank wall) misleads no one of them.
        let mut waves = 0;
        while opts.photometric == Photometric::After && waves < 8 {
            waves += 1;
            let placed: Vec<(usize, Quat, f32, Alignment)> = (1..n)
                .into_par_iter()
                .filter(|&j| !states[j].anchored && bases[j].is_none())
                .filter_map(|j| {
                    let (q, e, a) = align_one(j, states[j].orientation, frames, &states, &ctx, Method::Photometric);
                    a.map(|a| (j, q, e, a))
                })
                .collect();
            if placed.is_empty() {
                break;
            }
            for (j, q, e, a) in placed {
                states[j].orientation = q;
                states[j].exposure = e;
                states[j].alignment = Some(a);
                states[j].anchored = true;
            }
        }
        // Then each photometric frame once more, against all the others.
        if waves > 0 {
            realign_photometric(frames, &mut states, &ctx);
        }
        // 5. The gauge, without the alignments the IMU cannot explain
        // (`gauge.rs`): those fall back to their IMU pose; the photometric
        // frames, which may have leant on them, are aligned once more.
        for round in 0..2 {
            let members: Vec<usize> = (0..n)
                .filter(|&j| states[j].anchored && bases[j].is_none() && (j == 0 || states[j].alignment.is_some()))
                .collect();
            let reported: Vec<Quat> = frames.iter().map(|f| f.camera.orientation).collect();
            let refined: Vec<Quat> = states.iter().map(|s| s.orientation).collect();
            let precise: Vec<bool> = states.iter().map(|s| s.alignment.is_some_and(|a| !a.photometric)).collect();
            let Some(verdict) = gauge::check(&reported, &refined, &members, &precise) else { break };
            for &(j, d, b) in &verdict.rejected {
                reject(j, d, b, &mut states, &mut rejected);
            }
            if verdict.rejected.is_empty() || round == 1 {
                for (j, b) in bases.iter().enumerate() {
                    if let Some(b) = *b {
                        follow_base(&mut states, j, b);
                    }
                }
                for s in states.iter_mut().filter(|s| s.anchored) {
                    s.orientation = (verdict.gauge * s.orientation).normalize();
                }
                break;
            }
            realign_photometric(frames, &mut states, &ctx);
        }
    }
    // 6. The exposures, jointly from every overlap at the final poses
    // (`exposure.rs`), of every frame but the burst members measured
    // against their previous member; those then follow their chain from
    // the solved base (one at a time they kept the base's exposure of the
    // moment, and lost the highlights when it was re-estimated).
    let all_given = frames.iter().all(|f| f.exposure.is_some());
    let linked: Vec<bool> = bursts.links.iter().map(Option::is_some).collect();
    let fixed: Vec<bool> = (0..n).map(|j| j == 0 || all_given || linked[j]).collect();
    let orientations: Vec<Quat> = states.iter().map(|s| s.orientation).collect();
    let start: Vec<f32> = states.iter().map(|s| s.exposure).collect();
    let solved = exposure::solve_exposures(frames, &orientations, &start, &fixed, &linked, &table, opts.clip);
    for (s, e) in states.iter_mut().zip(solved) {
        s.exposure = e;
    }
    for j in 0..n {
        if let Some((prev, ratio)) = bursts.links[j] {
            states[j].exposure = states[prev].exposure * ratio;
        }
    }
    states
        .iter()
        .zip(frames)
        .enumerate()
        .map(|(j, (s, f))| FrameReport {
            orientation: s.orientation,
            exposure: s.exposure,
            exposure_estimated: estimated[j],
            residual_px: s.alignment.and_then(|a| (!a.photometric).then_some(a.residual_px)),
            method: match (s.alignment, bases[j]) {
                (Some(a), _) if a.photometric => "photometric",
                (Some(_), _) => "features",
                (None, Some(_)) if s.anchored => "burst",
                _ => "imu",
            },
            correction_deg: mobivis_data::capture::orientation_error_deg(s.orientation, f.camera.orientation),
            matches: s.alignment.map_or(0, |a| a.matches),
            inliers: s.alignment.map_or(0, |a| a.inliers),
            rejected: rejected[j].clone(),
        })
        .collect()
}

/// Merges registered frames into a `w × h` equirect: weighted radiance,
/// coverage, filled.
fn merge(
    frames: &[CaptureFrame],
    reports: &[FrameReport],
    table: &[f32; 256],
    opts: &CaptureOptions,
) -> (HdrImage, Vec<u8>, f32) {
    let (w, h) = (opts.width.max(2), opts.height.max(1));
    let regs: Vec<Registered<'_>> = frames
        .iter()
        .zip(reports)
        .map(|(f, r)| Registered::new(f, FrameCamera { orientation: r.orientation, ..f.camera }, r.exposure))
        .collect();
    // Taps per map pixel: enough to cover the frame pixels it spans.
    let frame_px_per_rad = frames.iter().map(|f| f.camera.pinhole.fx).fold(0.0f32, f32::max);
    let map_px_per_rad = w as f32 / std::f32::consts::TAU;
    let k = ((frame_px_per_rad / map_px_per_rad).ceil() as u32).clamp(2, 4);
    let feather = frames.iter().map(|f| f.width.min(f.height) as f32 * 0.08).fold(1.0f32, f32::max);
    let clip = opts.clip;
    // Each tap direction is merged over the frames on its own (weights
    // differ by orders of magnitude between exposures, so pooling the taps
    // would let the well-exposed dark taps outvote a bright light's), then
    // the taps are averaged.
    let merge_direction = |d: Vec3| -> Option<[f32; 3]> {
        let mut sum = [0f64; 3];
        let mut wsum = [0f64; 3];
        let mut clipped = [0f32; 3];
        let mut dark = [0f64; 3];
        let mut dark_n = 0u32;
        let mut seen = false;
        for r in &regs {
            let Some((fx, fy, border)) = r.locate(d) else { continue };
            seen = true;
            let (lin, code) = r.sample(fx, fy, table);
            // Inverse variance: radiance from a frame carries the sensor
            // noise ÷ its exposure, so weight ∝ e².
            let ew = f64::from(r.exposure) * f64::from(r.exposure);
            let edge = (border / feather).min(1.0);
            let edge = edge * edge * (3.0 - 2.0 * edge) + 1e-3;
            for c in 0..3 {
                let wt = f64::from(code_weight(code[c], clip) * edge) * ew;
                if wt > 0.0 {
                    sum[c] += wt * f64::from(lin[c]);
                    wsum[c] += wt;
                } else if code[c] >= 255.0 - clip {
                    clipped[c] = clipped[c].max(lin[c]);
                }
            }
            if code[0].max(code[1]).max(code[2]) <= clip {
                for c in 0..3 {
                    dark[c] += f64::from(lin[c]);
                }
                dark_n += 1;
            }
        }
        seen.then(|| {
            std::array::from_fn(|c| {
                if wsum[c] > 0.0 {
                    (sum[c] / wsum[c]) as f32
                } else if clipped[c] > 0.0 {
                    clipped[c]
                } else if dark_n > 0 {
                    (dark[c] / f64::from(dark_n)) as f32
                } else {
                    0.0
                }
            })
        })
    };
    let cells: Vec<([f32; 3], bool)> = (0..w * h)
        .into_par_iter()
        .map(|p| {
            let (x, y) = (p % w, p / w);
            let mut acc = [0f64; 3];
            let mut n = 0u32;
            for j in 0..k {
                for i in 0..k {
                    let u = (x as f32 + (i as f32 + 0.5) / k as f32) / w as f32;
                    let v = (y as f32 + (j as f32 + 0.5) / k as f32) / h as f32;
                    if let Some(c) = merge_direction(equirect_direction(u, v)) {
                        for q in 0..3 {
                            acc[q] += f64::from(c[q]);
                        }
                        n += 1;
                    }
                }
            }
            if n == 0 {
                return ([0.0; 3], false);
            }
            (acc.map(|a| (a / f64::from(n)) as f32), true)
        })
        .collect();
    let seen: Vec<bool> = cells.iter().map(|c| c.1).collect();
    let px: Vec<[f32; 3]> = cells.iter().map(|c| c.0).collect();
    let filled = push_pull(&px, &seen, w, h);
    let mut covered = 0.0f64;
    let mut total = 0.0f64;
    for y in 0..h {
        let s = ((y as f64 + 0.5) / h as f64 * std::f64::consts::PI).sin();
        for x in 0..w {
            total += s;
            if seen[(y * w + x) as usize] {
                covered += s;
            }
        }
    }
    let coverage = seen.iter().map(|&s| if s { 255 } else { 0 }).collect();
    (HdrImage::new(w, h, filled).expect("sizes agree"), coverage, (covered / total) as f32)
}

/// Fills pixels where `known` is false from coarser levels (push-pull):
/// each level halves the map (2 × 2 blocks, solid-angle weighted, only known
/// pixels), then holes take the bilinear upsampling of the filled coarser
/// level, wrapping in longitude.
pub fn push_pull(px: &[[f32; 3]], known: &[bool], w: u32, h: u32) -> Vec<[f32; 3]> {
    if known.iter().all(|&k| k) || !known.iter().any(|&k| k) || w < 2 || h < 2 {
        return px.iter().zip(known).map(|(p, &k)| if k { *p } else { [0.0; 3] }).collect();
    }
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let mut cpx = vec![[0f32; 3]; (cw * ch) as usize];
    let mut cknown = vec![false; (cw * ch) as usize];
    for cy in 0..ch {
        for cx in 0..cw {
            let mut acc = [0f64; 3];
            let mut wsum = 0f64;
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (x, y) = (2 * cx + dx, 2 * cy + dy);
                if x >= w || y >= h {
                    continue;
                }
                let i = (y * w + x) as usize;
                if known[i] {
                    let s = ((y as f64 + 0.5) / h as f64 * std::f64::consts::PI).sin().max(1e-3);
                    for c in 0..3 {
                        acc[c] += s * f64::from(px[i][c]);
                    }
                    wsum += s;
                }
            }
            if wsum > 0.0 {
                let i = (cy * cw + cx) as usize;
                cpx[i] = acc.map(|a| (a / wsum) as f32);
                cknown[i] = true;
            }
        }
    }
    let coarse = push_pull(&cpx, &cknown, cw, ch);
    let at = |x: i64, y: i64| coarse[(y.clamp(0, ch as i64 - 1) * cw as i64 + x.rem_euclid(cw as i64)) as usize];
    (0..w * h)
        .map(|p| {
            if known[p as usize] {
                return px[p as usize];
            }
            let (x, y) = (p % w, p / w);
            let fx = (x as f32 + 0.5) / 2.0 - 0.5;
            let fy = (y as f32 + 0.5) / 2.0 - 0.5;
            let (x0, y0) = (fx.floor(), fy.floor());
            let (ax, ay) = (fx - x0, fy - y0);
            let (x0, y0) = (x0 as i64, y0 as i64);
            mobivis_data::env::bilerp([at(x0, y0), at(x0 + 1, y0), at(x0, y0 + 1), at(x0 + 1, y0 + 1)], ax, ay)
        })
        .collect()
}

/// Observations for [`response::recover_response`]: directions of a
/// Fibonacci sphere seen by at least two frames, the nearest pixel's codes
/// (each channel a point), with the frames' log exposures.
fn response_observations(
    frames: &[CaptureFrame],
    reports: &[FrameReport],
    max_points: usize,
) -> Vec<response::Observation> {
    let regs: Vec<Registered<'_>> = frames
        .iter()
        .zip(reports)
        .map(|(f, r)| Registered::new(f, FrameCamera { orientation: r.orientation, ..f.camera }, r.exposure))
        .collect();
    let n = 4000;
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let mut out = Vec::new();
    for i in 0..n {
        if out.len() >= max_points {
            break;
        }
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let r = (1.0 - z * z).sqrt();
        let d = Vec3::new(r * (golden * i as f32).cos(), z, r * (golden * i as f32).sin());
        let mut per_channel: [response::Observation; 3] = Default::default();
        for reg in &regs {
            if let Some((x, y, b)) = reg.locate(d)
                && b > 2.0
            {
                let c = reg.frame.rgb[(y.round() as u32 * reg.frame.width + x.round() as u32) as usize];
                for k in 0..3 {
                    per_channel[k].push((c[k], reg.exposure.ln()));
                }
            }
        }
        for o in per_channel {
            if o.len() >= 2 && out.len() < max_points {
                out.push(o);
            }
        }
    }
    out
}

/// Runs the capture pipeline (see the module docs).
pub fn capture_environment(frames: &[CaptureFrame], opts: &CaptureOptions) -> CaptureResult {
    let (response, reports) = match &opts.response {
        ResponseMode::Known(r) => (r.clone(), register(frames, r, opts)),
        ResponseMode::Recover => {
            let first = register(frames, &Response::Srgb, opts);
            let obs = response_observations(frames, &first, 300);
            match response::recover_response(&obs, 20.0) {
                Some(t) => {
                    let r = Response::Table(Box::new(t));
                    let reports =
                        if frames.iter().all(|f| f.exposure.is_some()) { first } else { register(frames, &r, opts) };
                    (r, reports)
                }
                None => (Response::Srgb, first),
            }
        }
    };
    let table = response.decode_table();
    let (map, coverage, coverage_fraction) = merge(frames, &reports, &table, opts);
    CaptureResult { map, coverage, coverage_fraction, frames: reports, response }
}

#[cfg(test)]
mod tests;
