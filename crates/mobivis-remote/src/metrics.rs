//! The server's counters in the Prometheus text format (`GET /metrics`):
//! sessions, frames, bytes, render and encode time, input-to-frame latency,
//! refused messages.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;

/// Upper bounds of the latency and time histograms, seconds.
pub const BUCKETS_S: [f64; 12] = [0.005, 0.01, 0.02, 0.035, 0.05, 0.075, 0.1, 0.15, 0.25, 0.5, 1.0, 2.5];

/// A Prometheus histogram.
#[derive(Debug, Clone, Default)]
struct Histogram {
    counts: [u64; BUCKETS_S.len()],
    sum: f64,
    count: u64,
}

impl Histogram {
    fn observe(&mut self, seconds: f64) {
        for (c, &le) in self.counts.iter_mut().zip(&BUCKETS_S) {
            if seconds <= le {
                *c += 1;
            }
        }
        self.sum += seconds;
        self.count += 1;
    }

    fn write(&self, out: &mut String, name: &str, help: &str) {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} histogram");
        for (c, le) in self.counts.iter().zip(BUCKETS_S) {
            let _ = writeln!(out, "{name}_bucket{{le=\"{le}\"}} {c}");
        }
        let _ = writeln!(out, "{name}_bucket{{le=\"+Inf\"}} {}", self.count);
        let _ = writeln!(out, "{name}_sum {}\n{name}_count {}", self.sum, self.count);
    }
}

#[derive(Debug, Default)]
struct Inner {
    sessions: u64,
    sessions_total: u64,
    sessions_refused: u64,
    frames: BTreeMap<&'static str, u64>,
    bytes: u64,
    slices: u64,
    render: Histogram,
    encode: Histogram,
    latency: Histogram,
    errors: BTreeMap<String, u64>,
}

/// The server's counters; every method is cheap and thread-safe.
#[derive(Debug, Default)]
pub struct Metrics(Mutex<Inner>);

impl Metrics {
    fn with(&self, f: impl FnOnce(&mut Inner)) {
        let mut g = self.0.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut g);
    }

    /// A session opened.
    pub fn session_opened(&self) {
        self.with(|m| {
            m.sessions += 1;
            m.sessions_total += 1;
        });
    }

    /// A session closed.
    pub fn session_closed(&self) {
        self.with(|m| m.sessions = m.sessions.saturating_sub(1));
    }

    /// A connection refused at the session cap.
    pub fn session_refused(&self) {
        self.with(|m| m.sessions_refused += 1);
    }

    /// A frame of `bytes` went out.
    pub fn frame(&self, interactive: bool, bytes: usize, render_ms: f64, encode_ms: f64, latency_ms: Option<f64>) {
        self.with(|m| {
            *m.frames.entry(if interactive { "interactive" } else { "still" }).or_default() += 1;
            m.bytes += bytes as u64;
            m.render.observe(render_ms / 1e3);
            m.encode.observe(encode_ms / 1e3);
            if let Some(l) = latency_ms {
                m.latency.observe(l / 1e3);
            }
        });
    }

    /// An MPR slice of `bytes` went out.
    pub fn slice(&self, bytes: usize) {
        self.with(|m| {
            m.slices += 1;
            m.bytes += bytes as u64;
        });
    }

    /// A message refused or a frame failed, with the error's code.
    pub fn error(&self, code: &str) {
        self.with(|m| *m.errors.entry(code.chars().take(32).collect()).or_default() += 1);
    }

    /// The Prometheus text exposition.
    pub fn render(&self) -> String {
        let m = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let mut out = String::new();
        let mut scalar = |name: &str, kind: &str, help: &str, v: u64| {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {v}");
        };
        scalar("mobivis_sessions", "gauge", "Sessions connected now.", m.sessions);
        scalar("mobivis_sessions_total", "counter", "Sessions opened.", m.sessions_total);
        scalar(
            "mobivis_sessions_refused_total",
            "counter",
            "Connections refused at the session cap.",
            m.sessions_refused,
        );
        scalar("mobivis_frame_bytes_total", "counter", "Bytes of frames and slices sent.", m.bytes);
        scalar("mobivis_slices_total", "counter", "MPR slices sent.", m.slices);
        let _ = writeln!(out, "# HELP mobivis_frames_total Frames sent.\n# TYPE mobivis_frames_total counter");
        for kind in ["interactive", "still"] {
            let _ =
                writeln!(out, "mobivis_frames_total{{kind=\"{kind}\"}} {}", m.frames.get(kind).copied().unwrap_or(0));
        }
        let _ = writeln!(out, "# HELP mobivis_errors_total Messages refused and frames failed, by code.");
        let _ = writeln!(out, "# TYPE mobivis_errors_total counter");
        for (code, n) in &m.errors {
            let _ = writeln!(out, "mobivis_errors_total{{code=\"{code}\"}} {n}");
        }
        m.render.write(&mut out, "mobivis_render_seconds", "Render and read-back time per frame.");
        m.encode.write(&mut out, "mobivis_encode_seconds", "JPEG encode time per frame.");
        m.latency.write(
            &mut out,
            "mobivis_input_latency_seconds",
            "From a numbered input's arrival to the send of the first frame that shows it.",
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value(text: &str, line_start: &str) -> f64 {
        let line = text.lines().find(|l| l.starts_with(line_start)).unwrap_or_else(|| panic!("{line_start}"));
        line.rsplit(' ').next().unwrap().parse().unwrap()
    }

    #[test]
    fn counters_and_histograms_add_up() {
        let m = Metrics::default();
        m.session_opened();
        m.session_opened();
        m.session_closed();
        m.frame(true, 1000, 10.0, 2.0, Some(30.0));
        m.frame(false, 5000, 40.0, 8.0, None);
        m.frame(true, 1000, 10.0, 2.0, Some(120.0));
        m.error("bad-json");
        let t = m.render();
        assert_eq!(value(&t, "mobivis_sessions "), 1.0);
        assert_eq!(value(&t, "mobivis_sessions_total "), 2.0);
        assert_eq!(value(&t, "mobivis_frame_bytes_total "), 7000.0);
        assert_eq!(value(&t, "mobivis_frames_total{kind=\"interactive\"}"), 2.0);
        assert_eq!(value(&t, "mobivis_errors_total{code=\"bad-json\"}"), 1.0);
        // 30 ms ≤ 0.035 s; 120 ms is only in the buckets from 0.15 s.
        assert_eq!(value(&t, "mobivis_input_latency_seconds_bucket{le=\"0.035\"}"), 1.0);
        assert_eq!(value(&t, "mobivis_input_latency_seconds_bucket{le=\"0.15\"}"), 2.0);
        assert_eq!(value(&t, "mobivis_input_latency_seconds_count"), 2.0);
        assert!((value(&t, "mobivis_input_latency_seconds_sum") - 0.15).abs() < 1e-9);
        assert!((value(&t, "mobivis_render_seconds_sum") - 0.06).abs() < 1e-9);
    }
}
