//! The interaction quality controller: what resolution each frame renders
//! at while the user interacts, and the progressive refinement once they
//! stop — one policy the CLI, the viewer and the remote server share.
//!
//! - **Interacting** (something changed since the last frame: camera,
//!   transfer function, clipping…): the frame renders at a fraction
//!   `scale` of the full resolution per side, chosen so its predicted time
//!   meets the frame-time target, and is upsampled. The prediction is a
//!   cost per pixel measured from the frames already rendered (an
//!   exponential moving average of `ms / pixels`, as vtk.js adapts its
//!   image sample distance from the achieved against the desired frame
//!   rate); `scale` moves in steps of 1/16 so targets are reused.
//! - **Still** (no change since the last frame): full-resolution passes
//!   whose samples are offset by `pass / passes` of a step
//!   ([`Sampling`]), accumulated as their running mean. Pass 0 is the plain
//!   full-quality image; after `passes` (≤ 4) every pixel has sampled a
//!   lattice `passes` times finer and the image is **converged**: the
//!   controller asks for nothing more until the next change.

use crate::raycast::Sampling;

/// The most refinement passes.
pub const MAX_PASSES: u32 = 4;

/// What the next frame is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePlan {
    /// Rendered width, pixels.
    pub width: u32,
    /// Rendered height, pixels.
    pub height: u32,
    /// Fraction of the full resolution per side.
    pub scale: f32,
    /// The refinement pass (`Sampling::default()` for interactive frames).
    pub sampling: Sampling,
    /// Whether this is an interactive (reduced, replacing) frame rather than
    /// a refinement pass (full resolution, accumulated).
    pub interactive: bool,
}

impl FramePlan {
    /// The weight of this frame in the accumulated image: 1 (replace) for
    /// interactive frames and pass 0, `1 / (pass + 1)` for later passes
    /// (the running mean).
    pub fn blend_weight(&self) -> f32 {
        if self.interactive { 1.0 } else { 1.0 / (self.sampling.pass + 1) as f32 }
    }

    /// Whether the image is converged once this frame is in.
    pub fn converges(&self) -> bool {
        !self.interactive && self.sampling.pass + 1 == self.sampling.passes
    }
}

/// Chooses each frame's resolution and refinement pass; see the module docs.
#[derive(Debug, Clone)]
pub struct QualityController {
    /// Frame-time target while interacting, milliseconds.
    pub target_ms: f64,
    /// Fraction of the predicted time the frame may use (headroom for noise).
    pub headroom: f64,
    /// The smallest scale per side.
    pub min_scale: f32,
    /// Refinement passes when still (1 ..= [`MAX_PASSES`]).
    pub passes: u32,
    width: u32,
    height: u32,
    ms_per_pixel: Option<f64>,
    changed: bool,
    /// The next refinement pass, or `passes` when converged.
    pass: u32,
}

impl QualityController {
    /// A controller for `width × height` frames with a frame-time target of
    /// `target_ms`, four refinement passes, scales from 1/4 to 1. It starts
    /// with a change pending (the first frame is interactive).
    pub fn new(width: u32, height: u32, target_ms: f64) -> Self {
        QualityController {
            target_ms: target_ms.max(0.1),
            headroom: 0.8,
            min_scale: 0.25,
            passes: MAX_PASSES,
            width: width.max(1),
            height: height.max(1),
            ms_per_pixel: None,
            changed: true,
            pass: 0,
        }
    }

    /// The full resolution changed (a resized view); the image must be redone.
    pub fn resize(&mut self, width: u32, height: u32) {
        self.width = width.max(1);
        self.height = height.max(1);
        self.changed();
    }

    /// Something the image depends on changed: the next frame is interactive
    /// and refinement starts over.
    pub fn changed(&mut self) {
        self.changed = true;
        self.pass = 0;
    }

    /// Whether the still image has all its passes.
    pub fn converged(&self) -> bool {
        !self.changed && self.pass >= self.passes.clamp(1, MAX_PASSES)
    }

    /// The measured cost per pixel (ms), once a frame was reported.
    pub fn ms_per_pixel(&self) -> Option<f64> {
        self.ms_per_pixel
    }

    /// The scale an interactive frame would render at now.
    pub fn scale(&self) -> f32 {
        let Some(c) = self.ms_per_pixel else {
            return 0.5f32.max(self.min_scale);
        };
        let full = self.width as f64 * self.height as f64;
        let pixels = self.target_ms * self.headroom / c.max(1e-12);
        let s = (pixels / full).sqrt() as f32;
        ((s * 16.0).floor() / 16.0).clamp(self.min_scale.clamp(1.0 / 16.0, 1.0), 1.0)
    }

    /// The next frame to render, or `None` when the image is converged and
    /// nothing changed (no frame is needed).
    pub fn next_frame(&mut self) -> Option<FramePlan> {
        let passes = self.passes.clamp(1, MAX_PASSES);
        if self.changed {
            self.changed = false;
            self.pass = 0;
            let s = self.scale();
            let w = ((self.width as f32 * s).round() as u32).clamp(1, self.width);
            let h = ((self.height as f32 * s).round() as u32).clamp(1, self.height);
            return Some(FramePlan { width: w, height: h, scale: s, sampling: Sampling::default(), interactive: true });
        }
        if self.pass >= passes {
            return None;
        }
        let plan = FramePlan {
            width: self.width,
            height: self.height,
            scale: 1.0,
            sampling: Sampling { pass: self.pass, passes },
            interactive: false,
        };
        self.pass += 1;
        Some(plan)
    }

    /// Reports how long `plan`'s frame took (wall-clock ms, GPU work done).
    pub fn report(&mut self, plan: &FramePlan, ms: f64) {
        if !ms.is_finite() || ms <= 0.0 {
            return;
        }
        let c = ms / (plan.width as f64 * plan.height as f64);
        self.ms_per_pixel = Some(match self.ms_per_pixel {
            Some(old) => 0.5 * old + 0.5 * c,
            None => c,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interactive_frames_scale_to_meet_the_target() {
        let mut q = QualityController::new(1000, 1000, 50.0);
        let first = q.next_frame().unwrap();
        assert!(first.interactive);
        // A full-resolution frame costs 200 ms (2e-4 ms per pixel): 50 ms · 0.8
        // leaves 2e5 pixels, scale √0.2 = 0.447 → 7/16.
        q.report(&FramePlan { width: 1000, height: 1000, ..first }, 200.0);
        q.changed();
        let p = q.next_frame().unwrap();
        assert!(p.interactive);
        assert!((p.scale - 7.0 / 16.0).abs() < 1e-6, "{}", p.scale);
        assert_eq!((p.width, p.height), (438, 438));
        let predicted = q.ms_per_pixel().unwrap() * (p.width * p.height) as f64;
        assert!(predicted <= 50.0, "{predicted}");
        // Never below the minimum scale, never above 1.
        q.report(&p, 1e6);
        q.changed();
        assert_eq!(q.next_frame().unwrap().scale, 0.25);
        // The moving average forgets: cheap frames bring the scale back to 1.
        for _ in 0..64 {
            q.report(&FramePlan { width: 10, height: 10, ..p }, 1e-6);
        }
        q.changed();
        assert_eq!(q.next_frame().unwrap().scale, 1.0);
    }

    #[test]
    fn still_frames_refine_then_stop_and_a_change_restarts() {
        let mut q = QualityController::new(64, 32, 10.0);
        assert!(q.next_frame().unwrap().interactive);
        let mut weights = vec![];
        while let Some(p) = q.next_frame() {
            assert!(!p.interactive);
            assert_eq!((p.width, p.height), (64, 32));
            weights.push((p.sampling.offset(), p.blend_weight(), p.converges()));
        }
        assert_eq!(weights, vec![(0.0, 1.0, false), (0.25, 0.5, false), (0.5, 1.0 / 3.0, false), (0.75, 0.25, true)]);
        assert!(q.converged());
        assert_eq!(q.next_frame(), None);
        q.changed();
        assert!(!q.converged());
        assert!(q.next_frame().unwrap().interactive);
        assert_eq!(q.next_frame().unwrap().sampling.pass, 0);
    }

    #[test]
    fn the_running_mean_of_the_weights_is_the_mean() {
        // acc ← acc·(1 − w) + x·w with the plan's weights gives the mean.
        let xs = [0.9f32, 0.1, 0.4, 0.6];
        let mut q = QualityController::new(8, 8, 10.0);
        q.next_frame();
        let mut acc = 0.0f32;
        for x in xs {
            let w = q.next_frame().unwrap().blend_weight();
            acc = acc * (1.0 - w) + x * w;
        }
        assert!((acc - xs.iter().sum::<f32>() / 4.0).abs() < 1e-6);
    }
}
