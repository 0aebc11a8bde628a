//! The hybrid policy: whether a client renders on its own GPU (local) or
//! streams frames from a render server (remote) — the tutorial's third
//! architecture. The client measures what its device sustains and this
//! module decides, with the reason the status line shows:
//!
//! 1. **Forced** by the user (`backend=webgpu|webgl2|remote`): that.
//! 2. **No local GPU** (the page offers neither WebGPU nor WebGL2): remote.
//! 3. **No server** (a static page): local, whatever it costs.
//! 4. **The dataset does not fit** the device as it is (the planner would
//!    downsample it or it is over the device's memory budget): remote,
//!    where the server holds it at full resolution.
//! 5. **Sustained slow frames**: interactive frames already at the
//!    quality controller's smallest scale that still miss the interaction
//!    target (over [`SLOW_FACTOR`] × target in [`SLOW_OF`] of the last
//!    [`SLOW_WINDOW`]): the device cannot hold the target — remote.
//!
//! Otherwise local. [`SlowFrames`] keeps the recent interactive frames;
//! the client re-decides when the dataset, the mode or the frame size
//! changes ([`SlowFrames::reset`]) and after every interactive frame.

use std::collections::VecDeque;

/// Interactive frames over this multiple of the target count as slow.
pub const SLOW_FACTOR: f64 = 1.25;
/// The recent interactive frames looked at.
pub const SLOW_WINDOW: usize = 4;
/// How many of them must be slow.
pub const SLOW_OF: usize = 3;

/// Where frames are rendered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Renderer {
    /// On the client's own GPU.
    Local,
    /// On the render server, streamed.
    Remote,
}

/// What the client knows when it decides.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(default)]
pub struct Situation {
    /// The user's choice, if forced.
    pub forced: Option<Renderer>,
    /// The local GPU's backend (`webgpu`, `webgl2`), `None` when the page has none.
    pub local_backend: Option<String>,
    /// Whether a render server is there to stream from.
    pub server: bool,
    /// Why the dataset does not fit the device, if it does not (the
    /// planner's downsampling note, a budget).
    pub does_not_fit: Option<String>,
    /// The interaction target, ms.
    pub target_ms: f64,
}

/// The decision and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Decision {
    /// Where to render.
    pub renderer: Renderer,
    /// The reason, for the status line.
    pub reason: String,
}

/// The recent interactive frames of the local renderer.
#[derive(Debug, Clone, Default)]
pub struct SlowFrames {
    /// `(ms, at the smallest scale)` of the last [`SLOW_WINDOW`] interactive frames.
    recent: VecDeque<(f64, bool)>,
}

impl SlowFrames {
    /// Records an interactive frame of `ms` rendered at `scale` when the
    /// controller's smallest is `min_scale`.
    pub fn observe(&mut self, ms: f64, scale: f32, min_scale: f32) {
        if !ms.is_finite() {
            return;
        }
        self.recent.push_back((ms, scale <= min_scale + 1e-6));
        while self.recent.len() > SLOW_WINDOW {
            self.recent.pop_front();
        }
    }

    /// Forgets the frames (the dataset, the mode or the frame size changed).
    pub fn reset(&mut self) {
        self.recent.clear();
    }

    /// Why frames are too slow for `target_ms`, when they are.
    pub fn too_slow(&self, target_ms: f64) -> Option<String> {
        let slow: Vec<f64> =
            self.recent.iter().filter(|(ms, at_min)| *at_min && *ms > SLOW_FACTOR * target_ms).map(|p| p.0).collect();
        if self.recent.len() < SLOW_WINDOW || slow.len() < SLOW_OF {
            return None;
        }
        let mut sorted = slow;
        sorted.sort_by(f64::total_cmp);
        Some(format!(
            "interactive frames take {:.0} ms at the lowest resolution, over the {:.0} ms target",
            sorted[sorted.len() / 2],
            target_ms
        ))
    }

    /// The decision in situation `s` with the frames seen so far.
    pub fn decide(&self, s: &Situation) -> Decision {
        let d = |renderer, reason: String| Decision { renderer, reason };
        if let Some(f) = s.forced {
            return d(f, format!("{} rendering, as asked", name(f)));
        }
        let Some(backend) = &s.local_backend else {
            return if s.server {
                d(Renderer::Remote, "this browser offers neither WebGPU nor WebGL2: the server renders".into())
            } else {
                d(Renderer::Local, "this browser offers neither WebGPU nor WebGL2, and there is no server".into())
            };
        };
        if !s.server {
            return d(Renderer::Local, format!("local rendering on {backend} (no server to stream from)"));
        }
        if let Some(why) = &s.does_not_fit {
            return d(Renderer::Remote, format!("the dataset does not fit this device ({why}): the server renders"));
        }
        if let Some(why) = self.too_slow(s.target_ms) {
            return d(Renderer::Remote, format!("{why} on {backend}: the server renders"));
        }
        d(Renderer::Local, format!("local rendering on {backend}: it holds the {:.0} ms target", s.target_ms))
    }
}

fn name(r: Renderer) -> &'static str {
    match r {
        Renderer::Local => "local",
        Renderer::Remote => "remote",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn situation() -> Situation {
        Situation { local_backend: Some("webgl2".into()), server: true, target_ms: 50.0, ..Default::default() }
    }

    #[test]
    fn slow_frames_at_the_smallest_scale_send_rendering_to_the_server() {
        let mut f = SlowFrames::default();
        assert_eq!(f.decide(&situation()).renderer, Renderer::Local, "nothing measured yet");
        // Slow, but the controller can still lower the resolution: stay.
        for _ in 0..8 {
            f.observe(200.0, 0.5, 0.25);
        }
        assert_eq!(f.decide(&situation()).renderer, Renderer::Local);
        // At the smallest scale and still 4× the target: remote, saying why.
        for ms in [210.0, 190.0, 40.0, 200.0] {
            f.observe(ms, 0.25, 0.25);
        }
        let d = f.decide(&situation());
        assert_eq!(d.renderer, Renderer::Remote);
        assert!(d.reason.contains("200 ms") && d.reason.contains("50 ms target"), "{}", d.reason);
        // A reachable target keeps it local; so does having no server.
        assert_eq!(f.decide(&Situation { target_ms: 500.0, ..situation() }).renderer, Renderer::Local);
        assert_eq!(f.decide(&Situation { server: false, ..situation() }).renderer, Renderer::Local);
        f.reset();
        assert_eq!(f.decide(&situation()).renderer, Renderer::Local);
    }

    #[test]
    fn forcing_no_gpu_and_datasets_that_do_not_fit() {
        let f = SlowFrames::default();
        let forced = Situation { forced: Some(Renderer::Remote), ..situation() };
        assert_eq!(f.decide(&forced).renderer, Renderer::Remote);
        let no_gpu = Situation { local_backend: None, ..situation() };
        assert_eq!(f.decide(&no_gpu).renderer, Renderer::Remote);
        let big = Situation { does_not_fit: Some("downsampled 2×".into()), ..situation() };
        let d = f.decide(&big);
        assert!(d.renderer == Renderer::Remote && d.reason.contains("downsampled 2×"), "{d:?}");
    }
}
