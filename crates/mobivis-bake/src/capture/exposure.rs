//! The exposures of a registered scan, solved jointly (like the gain
//! compensation of panorama stitchers): every pair of frames that overlap
//! measures the ratio of their exposures — the median over the pixels well
//! exposed in both of `ln L_i − ln L_j` (linear, before ÷ exposure) —, and
//! the log-exposures are the weighted least-squares fit of all those
//! differences, with frame 0 (and any frame whose exposure the manifest
//! gives) held.
//!
//! Why jointly: estimated one at a time, each frame against the view of
//! those before it, the members of an HDR burst form a chain (−3, −6,
//! −9 EV…) whose last links rest on the few pixels a dark member still
//! exposes, and one wrong link darkens every later member: a room's lamps
//! came back at half their radiance. In the joint fit a dark member is also
//! tied to the dark members of the neighbouring poses that see the same
//! lamp, and a misplaced frame's pairs disagree with the rest and are
//! down-weighted (iteratively reweighted, Cauchy).
//!
//! A manifest exposure on some frames only is a *relative* reading (the
//! ratio a burst was taken at): the ratios between consecutive frames that
//! have one enter the fit as strong priors. When every frame has one they
//! are used as they are.

use glam::Vec3;
use mobivis_data::capture::{FrameCamera, luminance};
use rayon::prelude::*;

use super::{CaptureFrame, Registered, half_diagonal};

/// At most this many well-exposed pixels of a frame are projected into
/// each overlapping frame.
const SAMPLES_PER_FRAME: usize = 1024;
/// A pair with fewer samples in common measures nothing.
const MIN_SAMPLES: usize = 16;
/// Cauchy scale of the reweighting, in ln units (≈ 0.14 stops).
const ROBUST_SCALE: f64 = 0.1;

/// One pair's measurement: `x_i − x_j ≈ ratio` with `weight`.
#[derive(Debug, Clone, Copy)]
struct Pair {
    i: usize,
    j: usize,
    ratio: f64,
    weight: f64,
}

/// What counts as well exposed, for a decode table and a clip margin:
/// every channel's code below `255 − clip − 8` (clear of the knee before
/// clipping) and a linear luminance at least that of code `clip + 16`
/// (clear of the noise and quantization near black).
#[derive(Debug, Clone, Copy)]
pub(super) struct WellExposed {
    hi: f32,
    floor: f32,
}

impl WellExposed {
    pub(super) fn new(table: &[f32; 256], clip: f32) -> Self {
        WellExposed { hi: 255.0 - clip - 8.0, floor: table[(clip as usize + 16).min(255)] }
    }

    /// The highest channel code is below the knee.
    pub(super) fn unclipped(&self, max_code: f32) -> bool {
        max_code < self.hi
    }

    /// The linear luminance is above the floor.
    pub(super) fn bright_enough(&self, l: f32) -> bool {
        l >= self.floor
    }
}

/// The upper median (the element at `len / 2` in order) of `v`, which it
/// reorders; `None` when `v` is empty.
pub(super) fn median(v: &mut [f32]) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    Some(*v.select_nth_unstable_by(mid, f32::total_cmp).1)
}

/// The well-exposed pixels of a frame: position and linear luminance
/// (before ÷ exposure), evenly thinned to [`SAMPLES_PER_FRAME`].
fn well_exposed(f: &CaptureFrame, table: &[f32; 256], clip: f32) -> Vec<(f32, f32, f32)> {
    let ok = WellExposed::new(table, clip);
    let all: Vec<usize> = (0..f.rgb.len())
        .filter(|&p| {
            let c = f.rgb[p];
            let l = luminance(c.map(|k| table[k as usize]));
            ok.unclipped(f32::from(c[0].max(c[1]).max(c[2]))) && ok.bright_enough(l)
        })
        .collect();
    let stride = all.len().div_ceil(SAMPLES_PER_FRAME).max(1);
    all.iter()
        .step_by(stride)
        .map(|&p| {
            let c = f.rgb[p];
            let w = f.width as usize;
            ((p % w) as f32, (p / w) as f32, luminance(c.map(|k| table[k as usize])))
        })
        .collect()
}

/// `ln L_i − ln L_j` at the samples of `i` that `j` sees well exposed.
fn log_ratios(
    samples: &[(f32, f32, f32)],
    cam_i: &FrameCamera,
    rj: &Registered<'_>,
    table: &[f32; 256],
    clip: f32,
    out: &mut Vec<f32>,
) {
    let ok = WellExposed::new(table, clip);
    for &(x, y, li) in samples {
        let d: Vec3 = cam_i.world_ray(x, y);
        let Some((u, v, _)) = rj.locate(d) else { continue };
        let (lin, code) = rj.sample(u, v, table);
        if !ok.unclipped(code[0].max(code[1]).max(code[2])) {
            continue;
        }
        // `sample` divides by the exposure `rj` holds: 1 here.
        let lj = luminance(lin);
        if ok.bright_enough(lj) {
            out.push(li.ln() - lj.ln());
        }
    }
}

/// The exposures of `frames` at `orientations`, solved jointly from every
/// overlapping pair of frames not `left_out`; `start` holds the
/// one-at-a-time estimates (the start, and a weak prior where a frame
/// overlaps nothing). The frames `fixed` keep `start`'s value.
pub(super) fn solve_exposures(
    frames: &[CaptureFrame],
    orientations: &[glam::Quat],
    start: &[f32],
    fixed: &[bool],
    left_out: &[bool],
    table: &[f32; 256],
    clip: f32,
) -> Vec<f32> {
    let n = frames.len();
    if n < 2 || fixed.iter().all(|&f| f) {
        return start.to_vec();
    }
    let cams: Vec<FrameCamera> =
        frames.iter().zip(orientations).map(|(f, q)| FrameCamera { orientation: *q, ..f.camera }).collect();
    let regs: Vec<Registered<'_>> = frames.iter().zip(&cams).map(|(f, c)| Registered::new(f, *c, 1.0)).collect();
    let samples: Vec<Vec<(f32, f32, f32)>> = frames
        .par_iter()
        .zip(left_out)
        .map(|(f, &out)| if out { Vec::new() } else { well_exposed(f, table, clip) })
        .collect();
    let reach: Vec<f32> = frames.iter().map(|f| half_diagonal(&f.camera.pinhole, f.width, f.height)).collect();
    let candidates: Vec<(usize, usize)> = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .filter(|&(i, j)| !left_out[i] && !left_out[j])
        .filter(|&(i, j)| regs[i].axis.dot(regs[j].axis) > (reach[i] + reach[j]).min(std::f32::consts::PI).cos())
        .collect();
    let mut pairs: Vec<Pair> = candidates
        .par_iter()
        .filter_map(|&(i, j)| {
            let mut r = Vec::new();
            log_ratios(&samples[i], &cams[i], &regs[j], table, clip, &mut r);
            let mut back = Vec::new();
            log_ratios(&samples[j], &cams[j], &regs[i], table, clip, &mut back);
            r.extend(back.iter().map(|v| -v));
            if r.len() < MIN_SAMPLES {
                return None;
            }
            let m = median(&mut r)?;
            let mut dev: Vec<f32> = r.iter().map(|v| (v - m).abs()).collect();
            let mad = f64::from(median(&mut dev)?);
            // More samples and less spread, more trust; a pair of one pose
            // (a burst) is exact to the quantization.
            let weight = (r.len().min(1024) as f64 / 1024.0) / (mad * mad + 1e-4);
            Some(Pair { i, j, ratio: f64::from(m), weight })
        })
        .collect();
    // The manifest's relative readings: consecutive frames that have one.
    let with: Vec<usize> = (0..n).filter(|&j| frames[j].exposure.is_some() && !left_out[j]).collect();
    let strong = pairs.iter().map(|p| p.weight).fold(1.0, f64::max) * 10.0;
    for w in with.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (ea, eb) = (frames[a].exposure.unwrap_or(1.0), frames[b].exposure.unwrap_or(1.0));
        if ea > 0.0 && eb > 0.0 {
            pairs.push(Pair { i: a, j: b, ratio: f64::from(ea.ln() - eb.ln()), weight: strong });
        }
    }
    let x0: Vec<f64> = start.iter().map(|e| f64::from(e.max(1e-30).ln())).collect();
    let mean_weight = pairs.iter().map(|p| p.weight).sum::<f64>() / pairs.len().max(1) as f64;
    let prior = 1e-4 * mean_weight.max(1e-12);
    let mut x = x0.clone();
    let mut robust = vec![1.0f64; pairs.len()];
    for _ in 0..6 {
        x = least_squares(n, &pairs, &robust, &x0, fixed, prior, &x);
        for (k, p) in pairs.iter().enumerate() {
            let r = (x[p.i] - x[p.j] - p.ratio) / ROBUST_SCALE;
            robust[k] = 1.0 / (1.0 + r * r);
        }
    }
    x.iter().map(|v| v.exp() as f32).collect()
}

/// Minimizes `Σ w (x_i − x_j − r)² + prior · Σ (x − x0)²` over the free
/// unknowns, the fixed ones held at `x0` (conjugate gradients on the normal
/// equations: a weighted graph Laplacian plus the prior, sparse and
/// positive definite).
fn least_squares(
    n: usize,
    pairs: &[Pair],
    robust: &[f64],
    x0: &[f64],
    fixed: &[bool],
    prior: f64,
    start: &[f64],
) -> Vec<f64> {
    // The Laplacian (plus the prior on the free rows) applied to `v`, on
    // the free rows; zero on the fixed ones.
    let apply = |v: &[f64], with_prior: bool| -> Vec<f64> {
        let mut out: Vec<f64> = (0..n).map(|k| if !fixed[k] && with_prior { prior * v[k] } else { 0.0 }).collect();
        for (p, rw) in pairs.iter().zip(robust) {
            let d = p.weight * rw * (v[p.i] - v[p.j]);
            out[p.i] += d;
            out[p.j] -= d;
        }
        for k in 0..n {
            if fixed[k] {
                out[k] = 0.0;
            }
        }
        out
    };
    // Right-hand side: the measurements and the prior, less the fixed
    // unknowns' couplings.
    let held: Vec<f64> = (0..n).map(|k| if fixed[k] { x0[k] } else { 0.0 }).collect();
    let coupling = apply(&held, false);
    let mut b: Vec<f64> = (0..n).map(|k| if fixed[k] { 0.0 } else { prior * x0[k] - coupling[k] }).collect();
    for (p, rw) in pairs.iter().zip(robust) {
        let w = p.weight * rw * p.ratio;
        b[p.i] += if fixed[p.i] { 0.0 } else { w };
        b[p.j] -= if fixed[p.j] { 0.0 } else { w };
    }
    let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(u, v)| u * v).sum::<f64>();
    let mut y: Vec<f64> = (0..n).map(|k| if fixed[k] { 0.0 } else { start[k] }).collect();
    let ay = apply(&y, true);
    let mut r: Vec<f64> = (0..n).map(|k| b[k] - ay[k]).collect();
    let mut p = r.clone();
    let mut rr = dot(&r, &r);
    let b_norm = dot(&b, &b).sqrt().max(1e-30);
    for _ in 0..(4 * n).max(100) {
        if rr.sqrt() <= 1e-12 * b_norm {
            break;
        }
        let ap = apply(&p, true);
        let alpha = rr / dot(&p, &ap).max(1e-300);
        for k in 0..n {
            y[k] += alpha * p[k];
            r[k] -= alpha * ap[k];
        }
        let rr_next = dot(&r, &r);
        let beta = rr_next / rr.max(1e-300);
        for k in 0..n {
            p[k] = r[k] + beta * p[k];
        }
        rr = rr_next;
    }
    (0..n).map(|k| if fixed[k] { x0[k] } else { y[k] }).collect()
}
