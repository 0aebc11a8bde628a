//! One client's session, without the network: the view its inputs build
//! up, the flow control of its frames, its message rate limit, the
//! input-to-frame latency of each input it numbered, and the JPEG quality
//! of the next frame from the link's measured bandwidth.
//!
//! - **Flow control**: at most [`MAX_IN_FLIGHT`] frames are out without an
//!   `ack`; the server renders the next frame only when [`Session::may_send`]
//!   says so, so a slow link never builds a queue — the newest view is what
//!   the next frame shows.
//! - **Rate limit**: a token bucket of [`RATE_BURST`] messages refilled at
//!   [`RATE_PER_S`] per second; a message over it is refused
//!   (`rate-limited`) and changes nothing.
//! - **Latency**: an input's `seq` is remembered with its arrival time; the
//!   first frame sent after it reports the newest such `seq` as
//!   `input_seq`, and the time from arrival to that frame's send is the
//!   input-to-frame latency.
//! - **Quality**: interactive frames target [`INTERACTIVE_QUALITY`], still
//!   frames [`STILL_QUALITY`] (the client's cap bounds both); when the
//!   measured bandwidth cannot carry an interactive frame within the frame
//!   time target, the quality drops, down to [`MIN_QUALITY`].

use std::collections::VecDeque;
use std::time::{Duration, Instant};

pub use mobivis_data::view::{SliceRequest, TfChoice, View};

use mobivis_data::message::Applied;

use crate::protocol::{ClientMessage, Input, ProtocolError};

/// Frames sent and not yet acknowledged, at most.
pub const MAX_IN_FLIGHT: usize = 2;
/// Messages a client may send at once.
pub const RATE_BURST: f64 = 240.0;
/// Messages per second a client may sustain.
pub const RATE_PER_S: f64 = 120.0;
/// The longest message parsed as an ack over the rate limit.
pub const MAX_ACK_BYTES: usize = 64;
/// JPEG quality of interactive frames on a fast link.
pub const INTERACTIVE_QUALITY: u8 = 70;
/// JPEG quality of still frames.
pub const STILL_QUALITY: u8 = 92;
/// The lowest JPEG quality a slow link brings interactive frames to.
pub const MIN_QUALITY: u8 = 30;

/// Why a message changed nothing.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum SessionError {
    /// Refused by the protocol's checks.
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    /// Over the rate limit.
    #[error("more than {RATE_PER_S} messages per second: slow down")]
    RateLimited,
    /// An `ack` of a frame that is not out.
    #[error("ack of frame {0}, which was never sent")]
    UnknownAck(u64),
}

impl SessionError {
    /// The `code` of the `error` message.
    pub fn code(&self) -> &'static str {
        match self {
            SessionError::Protocol(p) => p.code(),
            SessionError::RateLimited => "rate-limited",
            SessionError::UnknownAck(_) => "unknown-ack",
        }
    }
}

/// A frame sent and not yet acknowledged.
#[derive(Debug, Clone, Copy)]
struct Sent {
    frame: u64,
    at: Instant,
    bytes: usize,
}

/// A session's state.
#[derive(Debug)]
pub struct Session {
    /// The view the inputs built.
    pub view: View,
    /// The view changed since the last frame was planned.
    pub dirty: bool,
    /// The newest MPR slice asked for and not yet sent.
    pub slice: Option<SliceRequest>,
    in_flight: VecDeque<Sent>,
    next_frame: u64,
    tokens: f64,
    refilled: Instant,
    /// Numbered inputs not yet shown: `(seq, arrival)`.
    pending: Vec<(u64, Instant)>,
    /// Bandwidth estimate, bytes per second (`None` until an ack measured one).
    bandwidth: Option<f64>,
    last_activity: Instant,
}

/// What the next frame is to be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameTicket {
    /// Its number.
    pub frame: u64,
    /// JPEG quality.
    pub quality: u8,
    /// The newest numbered input it shows.
    pub input_seq: Option<u64>,
    /// When that input arrived.
    pub input_at: Option<Instant>,
}

impl FrameTicket {
    /// Input-to-frame latency of the input it answers, ms: from its
    /// arrival to `sent`, the moment the frame went out.
    pub fn latency_ms(&self, sent: Instant) -> Option<f64> {
        self.input_at.map(|a| sent.saturating_duration_since(a).as_secs_f64() * 1e3)
    }
}

impl Session {
    /// A fresh session at `now`: the default view, a first frame due.
    pub fn new(now: Instant) -> Self {
        Session {
            view: View::default(),
            dirty: true,
            slice: None,
            in_flight: VecDeque::new(),
            next_frame: 1,
            tokens: RATE_BURST,
            refilled: now,
            pending: vec![],
            bandwidth: None,
            last_activity: now,
        }
    }

    /// Handles one text message that arrived at `now`: rate-limited first
    /// (every message counts, refused ones too), then parsed and applied.
    ///
    /// Acks pass even over the limit: a refused ack would leave its frame in
    /// flight and stall the session's frames for good. (An ack is a few
    /// dozen bytes; larger messages are never parsed over the limit.)
    pub fn receive(&mut self, text: &str, now: Instant) -> Result<(), SessionError> {
        if let Err(limited) = self.take_token(now) {
            if text.len() <= MAX_ACK_BYTES
                && let Ok(ClientMessage { input: Input::Ack { frame }, .. }) = crate::protocol::parse_client(text)
            {
                self.last_activity = now;
                return self.ack(frame, now).map_err(|_| limited);
            }
            return Err(limited);
        }
        let m = crate::protocol::parse_client(text)?;
        self.apply_admitted(m, now)
    }

    /// A binary message arrived at `now`: refused (clients send text), and
    /// counted against the rate limit.
    pub fn receive_binary(&mut self, now: Instant) -> SessionError {
        match self.take_token(now) {
            Err(e) => e,
            Ok(()) => SessionError::Protocol(ProtocolError::Binary),
        }
    }

    /// Applies one message that arrived at `now` (rate-limited first).
    pub fn apply(&mut self, m: ClientMessage, now: Instant) -> Result<(), SessionError> {
        self.take_token(now)?;
        self.apply_admitted(m, now)
    }

    fn apply_admitted(&mut self, m: ClientMessage, now: Instant) -> Result<(), SessionError> {
        self.last_activity = now;
        if let Input::Ack { frame } = m.input {
            return self.ack(frame, now);
        }
        match self.view.apply(m.input)? {
            Applied::View => {}
            // A slice is not a change of the 3D view.
            Applied::Slice(req) => {
                self.slice = Some(req);
                return Ok(());
            }
            Applied::Ack(frame) => return self.ack(frame, now),
        }
        if let Some(seq) = m.seq {
            self.pending.push((seq, now));
        }
        self.dirty = true;
        Ok(())
    }

    fn take_token(&mut self, now: Instant) -> Result<(), SessionError> {
        let dt = now.saturating_duration_since(self.refilled).as_secs_f64();
        self.tokens = (self.tokens + dt * RATE_PER_S).min(RATE_BURST);
        self.refilled = now;
        if self.tokens < 1.0 {
            return Err(SessionError::RateLimited);
        }
        self.tokens -= 1.0;
        Ok(())
    }

    fn ack(&mut self, frame: u64, now: Instant) -> Result<(), SessionError> {
        if frame == 0 || frame >= self.next_frame {
            return Err(SessionError::UnknownAck(frame));
        }
        // A frame already acknowledged (by its own ack or a later one's).
        let Some(i) = self.in_flight.iter().position(|s| s.frame == frame) else { return Ok(()) };
        // Acks of earlier frames are implied by this one.
        let sent = self.in_flight[i];
        self.in_flight.drain(..=i);
        let secs = now.saturating_duration_since(sent.at).as_secs_f64().max(1e-3);
        let rate = sent.bytes as f64 / secs;
        // A moving average over a few frames: one slow ack does not crash
        // the quality, a lasting slow link does.
        self.bandwidth = Some(self.bandwidth.map_or(rate, |b| 0.7 * b + 0.3 * rate));
        Ok(())
    }

    /// Whether another frame may go out now (fewer than [`MAX_IN_FLIGHT`]
    /// unacknowledged).
    pub fn may_send(&self) -> bool {
        self.in_flight.len() < MAX_IN_FLIGHT
    }

    /// Frames out without an ack.
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// The measured bandwidth, bytes per second.
    pub fn bandwidth(&self) -> Option<f64> {
        self.bandwidth
    }

    /// The JPEG quality of the next frame of `pixels` pixels: interactive or
    /// still, under the client's cap; interactive frames are lowered (in
    /// steps of 5, down to [`MIN_QUALITY`]) while the measured bandwidth
    /// cannot carry one within the frame-time target by the size model
    /// [`jpeg_bytes_estimate`].
    pub fn quality(&self, interactive: bool, pixels: u64) -> u8 {
        let cap = self.view.jpeg_cap;
        if !interactive {
            return STILL_QUALITY.min(cap);
        }
        let floor = MIN_QUALITY.min(cap);
        let mut q = INTERACTIVE_QUALITY.min(cap);
        if let Some(bw) = self.bandwidth {
            let budget = bw * self.view.target_ms as f64 / 1e3;
            while q > floor && jpeg_bytes_estimate(pixels, q) > budget {
                q = q.saturating_sub(5).max(floor);
            }
        }
        q
    }

    /// The view to render, when it changed since last taken, and the
    /// newest numbered input it shows (`(seq, arrival)`); clears `dirty`.
    pub fn take_view(&mut self) -> Option<(View, Option<(u64, Instant)>)> {
        if !self.dirty {
            return None;
        }
        self.dirty = false;
        let newest = self.pending.iter().max_by_key(|p| p.1).copied();
        self.pending.clear();
        Some((self.view.clone(), newest))
    }

    /// The ticket of the next frame (call when [`Self::may_send`]): its
    /// number, its quality, and `answers`, the newest numbered input it
    /// shows (from [`Self::take_view`]).
    pub fn ticket(&mut self, interactive: bool, pixels: u64, answers: Option<(u64, Instant)>) -> FrameTicket {
        let frame = self.next_frame;
        self.next_frame += 1;
        FrameTicket {
            frame,
            quality: self.quality(interactive, pixels),
            input_seq: answers.map(|p| p.0),
            input_at: answers.map(|p| p.1),
        }
    }

    /// [`Self::take_view`] and [`Self::ticket`] at once: the next frame
    /// shows the view as it is now.
    pub fn plan(&mut self, interactive: bool, pixels: u64) -> FrameTicket {
        let answers = self.take_view().and_then(|(_, a)| a);
        self.ticket(interactive, pixels, answers)
    }

    /// Records that frame `ticket.frame` of `bytes` went out at `now`.
    pub fn sent(&mut self, ticket: &FrameTicket, bytes: usize, now: Instant) {
        self.in_flight.push_back(Sent { frame: ticket.frame, at: now, bytes });
    }

    /// Whether the session has been silent for `timeout`.
    pub fn idle(&self, now: Instant, timeout: Duration) -> bool {
        now.saturating_duration_since(self.last_activity) >= timeout
    }
}

/// Bytes a JPEG of quality `q` takes for `pixels` pixels of a typical
/// rendered frame (dark background, smooth shading): a model for the
/// quality choice, not a promise.
pub fn jpeg_bytes_estimate(pixels: u64, q: u8) -> f64 {
    let bits_per_pixel = 0.05 + 0.9 * (q as f64 / 100.0).powi(2);
    pixels as f64 * bits_per_pixel / 8.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::parse_client;

    fn msg(t: &str) -> ClientMessage {
        parse_client(t).unwrap()
    }

    #[test]
    fn inputs_build_the_view() {
        let t0 = Instant::now();
        let mut s = Session::new(t0);
        assert!(s.dirty, "a fresh session owes its first frame");
        s.plan(false, 1);
        assert!(!s.dirty);
        s.apply(msg(r#"{"type":"camera","azimuth":-30,"elevation":20,"distance":0.5,"pan":[0.1,0.2]}"#), t0).unwrap();
        s.apply(msg(r#"{"type":"mode","mode":"mip"}"#), t0).unwrap();
        s.apply(msg(r#"{"type":"window","lo":0,"hi":100}"#), t0).unwrap();
        s.apply(msg(r#"{"type":"clip","planes":[[1,2,3,0,0,1]]}"#), t0).unwrap();
        s.apply(msg(r#"{"type":"quality","width":640,"height":360,"target_ms":30,"jpeg_quality":50}"#), t0).unwrap();
        let v = &s.view;
        assert_eq!(v.orbit, Some(mobivis_data::Orbit { azimuth_deg: 330.0, elevation_deg: 20.0, distance: 0.5 }));
        assert_eq!((v.pan, v.mode, v.window), ([0.1, 0.2], mobivis_data::RenderMode::Mip, Some((0.0, 100.0))));
        assert_eq!((v.planes.len(), v.size, v.target_ms, v.jpeg_cap), (1, (640, 360), 30.0, 50));
        // Another dataset: the values in the old one's units are reset.
        s.apply(msg(r#"{"type":"dataset","name":"ct"}"#), t0).unwrap();
        let v = &s.view;
        assert_eq!(v.dataset.as_deref(), Some("ct"));
        assert_eq!((v.planes.len(), v.window, v.mode), (0, None, mobivis_data::RenderMode::Mip));
        assert!(s.dirty);
        // A refused message changes nothing.
        let before = s.view.clone();
        let bad = ClientMessage { seq: None, input: Input::Mode { mode: "xray".into() } };
        assert_eq!(s.apply(bad, t0).unwrap_err().code(), "out-of-range");
        assert_eq!(s.view, before);
    }

    #[test]
    fn at_most_two_frames_fly_and_acks_free_them() {
        let t0 = Instant::now();
        let mut s = Session::new(t0);
        for i in 1..=2 {
            assert!(s.may_send());
            let t = s.plan(true, 1000);
            assert_eq!(t.frame, i);
            s.sent(&t, 10_000, t0);
        }
        assert!(!s.may_send(), "two frames out: the third waits");
        assert_eq!(s.apply(msg(r#"{"type":"ack","frame":9}"#), t0).unwrap_err().code(), "unknown-ack");
        // Acking frame 2 implies frame 1.
        s.apply(msg(r#"{"type":"ack","frame":2}"#), t0 + Duration::from_millis(100)).unwrap();
        assert_eq!(s.in_flight(), 0);
        assert!(s.may_send());
        // A late ack of an acknowledged frame changes nothing.
        s.apply(msg(r#"{"type":"ack","frame":1}"#), t0).unwrap();
        assert_eq!(s.in_flight(), 0);
        assert_eq!(s.apply(msg(r#"{"type":"ack","frame":3}"#), t0).unwrap_err().code(), "unknown-ack");
    }

    #[test]
    fn a_slow_link_lowers_the_quality_of_interactive_frames_only() {
        let t0 = Instant::now();
        let mut s = Session::new(t0);
        let px = 640 * 360;
        assert_eq!(s.quality(true, px), INTERACTIVE_QUALITY, "no measurement yet");
        assert_eq!(s.quality(false, px), STILL_QUALITY);
        // 30 KB acked after 300 ms: 100 KB/s; 50 ms frames get 5 KB.
        let t = s.plan(true, px);
        s.sent(&t, 30_000, t0);
        s.apply(msg(&format!(r#"{{"type":"ack","frame":{}}}"#, t.frame)), t0 + Duration::from_millis(300)).unwrap();
        let bw = s.bandwidth().unwrap();
        assert!((bw - 100_000.0).abs() < 1.0, "{bw}");
        let q = s.quality(true, px);
        assert!((MIN_QUALITY..INTERACTIVE_QUALITY).contains(&q), "{q}");
        assert!(jpeg_bytes_estimate(px, q) <= 5_000.0 || q == MIN_QUALITY);
        assert_eq!(s.quality(false, px), STILL_QUALITY, "the still frame keeps its quality");
        // The client's cap bounds both.
        s.view.jpeg_cap = 40;
        assert!(s.quality(false, px) <= 40 && s.quality(true, px) <= 40);
    }

    #[test]
    fn the_first_frame_after_numbered_inputs_reports_the_newest_and_its_latency() {
        let t0 = Instant::now();
        let mut s = Session::new(t0);
        s.apply(msg(r#"{"type":"camera","azimuth":1,"elevation":0,"seq":5}"#), t0).unwrap();
        s.apply(msg(r#"{"type":"camera","azimuth":2,"elevation":0,"seq":6}"#), t0 + Duration::from_millis(10)).unwrap();
        let t = s.plan(true, 100);
        assert_eq!(t.input_seq, Some(6));
        assert!((t.latency_ms(t0 + Duration::from_millis(40)).unwrap() - 30.0).abs() < 1e-6);
        let t2 = s.plan(false, 100);
        assert_eq!((t2.input_seq, t2.latency_ms(t0)), (None, None), "each input is answered once");
    }

    #[test]
    fn a_flood_is_rate_limited_and_refills() {
        let t0 = Instant::now();
        let mut s = Session::new(t0);
        let m = msg(r#"{"type":"interact","active":true}"#);
        let ok = (0..1000).filter(|_| s.apply(m.clone(), t0).is_ok()).count();
        assert_eq!(ok, RATE_BURST as usize);
        assert_eq!(s.apply(m.clone(), t0).unwrap_err(), SessionError::RateLimited);
        assert_eq!(s.receive("{", t0).unwrap_err(), SessionError::RateLimited, "garbage counts too");
        // Acks still pass: flow control must not stall.
        let t = s.plan(true, 100);
        s.sent(&t, 1000, t0);
        s.receive(&format!(r#"{{"type":"ack","frame":{}}}"#, t.frame), t0).unwrap();
        assert_eq!(s.in_flight(), 0);
        assert_eq!(s.receive(r#"{"type":"ack","frame":99}"#, t0).unwrap_err(), SessionError::RateLimited);
        assert_eq!(s.receive_binary(t0), SessionError::RateLimited);
        assert!(s.apply(m.clone(), t0 + Duration::from_millis(100)).is_ok(), "refilled at {RATE_PER_S}/s");
        assert_eq!(s.receive("{", t0 + Duration::from_millis(200)).unwrap_err().code(), "bad-json");
        assert!(!s.idle(t0 + Duration::from_secs(5), Duration::from_secs(60)));
        assert!(s.idle(t0 + Duration::from_secs(61), Duration::from_secs(60)));
    }
}
