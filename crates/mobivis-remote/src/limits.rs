//! What keeps one client from costing the others: the wrong-token limit per
//! address and the bound on what a session may have queued unsent.
//!
//! - **Wrong tokens**: an address that sends [`AUTH_FAILURES`] wrong (or
//!   missing) tokens within [`AUTH_WINDOW`] gets `429 Too Many Requests`
//!   with `Retry-After` on every request until the window ends — a valid
//!   token from it waits too (otherwise the answer to a guess would still
//!   say whether it was right). Other addresses are not affected. Behind a
//!   reverse proxy every client has the proxy's address: `--trust-proxy`
//!   takes the client's from the proxy's `X-Real-IP` header instead.
//! - **Unsent bytes**: the frames are flow-controlled (at most two without
//!   an `ack`, see [`crate::session`]), but a client that stops reading
//!   could still make the server queue slices and messages; a session
//!   whose queue would pass its cap is closed (code 1008) instead.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Wrong tokens an address may send within [`AUTH_WINDOW`].
pub const AUTH_FAILURES: u32 = 20;
/// The window of [`AUTH_FAILURES`].
pub const AUTH_WINDOW: Duration = Duration::from_secs(60);
/// Addresses remembered at most (older windows are forgotten first).
pub const AUTH_ADDRESSES: usize = 16_384;
/// Bytes a session may have queued and not yet written to its socket.
pub const MAX_QUEUED_BYTES: usize = 32 << 20;

#[derive(Debug, Clone, Copy)]
struct Window {
    start: Instant,
    failures: u32,
}

/// Wrong tokens per address, in fixed windows.
#[derive(Debug)]
pub struct AuthLimiter {
    per_window: u32,
    window: Duration,
    seen: Mutex<HashMap<IpAddr, Window>>,
}

impl Default for AuthLimiter {
    fn default() -> Self {
        AuthLimiter::new(AUTH_FAILURES, AUTH_WINDOW)
    }
}

impl AuthLimiter {
    /// `per_window` wrong tokens per `window` per address.
    pub fn new(per_window: u32, window: Duration) -> Self {
        AuthLimiter { per_window: per_window.max(1), window, seen: Mutex::new(HashMap::new()) }
    }

    /// `Some(wait)` when `ip` is over its limit at `now`: refuse it, and
    /// say to retry after `wait`.
    pub fn blocked(&self, ip: IpAddr, now: Instant) -> Option<Duration> {
        let seen = self.seen.lock().unwrap_or_else(|e| e.into_inner());
        let w = seen.get(&ip)?;
        let age = now.saturating_duration_since(w.start);
        (w.failures >= self.per_window && age < self.window).then(|| self.window - age)
    }

    /// Records a wrong token from `ip` at `now`.
    pub fn failed(&self, ip: IpAddr, now: Instant) {
        let mut seen = self.seen.lock().unwrap_or_else(|e| e.into_inner());
        if seen.len() >= AUTH_ADDRESSES && !seen.contains_key(&ip) {
            let window = self.window;
            seen.retain(|_, w| now.saturating_duration_since(w.start) < window);
            if seen.len() >= AUTH_ADDRESSES {
                // A scan from more addresses than that: forget the oldest half.
                let mut starts: Vec<Instant> = seen.values().map(|w| w.start).collect();
                starts.sort();
                let cut = starts[starts.len() / 2];
                seen.retain(|_, w| w.start > cut);
            }
        }
        let w = seen.entry(ip).or_insert(Window { start: now, failures: 0 });
        if now.saturating_duration_since(w.start) >= self.window {
            *w = Window { start: now, failures: 0 };
        }
        w.failures = w.failures.saturating_add(1);
    }

    /// Addresses remembered now.
    pub fn addresses(&self) -> usize {
        self.seen.lock().unwrap_or_else(|e| e.into_inner()).len()
    }
}

/// The bytes one session has queued for its socket, shared by whoever
/// queues (the render thread, the reader) and the writer that drains it.
#[derive(Debug, Clone, Default)]
pub struct QueueMeter(Arc<AtomicUsize>);

impl QueueMeter {
    /// Counts `n` more bytes queued unless that would pass `cap`; `false`
    /// (and nothing counted) when it would.
    pub fn take(&self, n: usize, cap: usize) -> bool {
        self.0.fetch_update(Ordering::AcqRel, Ordering::Acquire, |q| q.checked_add(n).filter(|&t| t <= cap)).is_ok()
    }

    /// `n` bytes were written (or dropped).
    pub fn give(&self, n: usize) {
        let _ = self.0.fetch_update(Ordering::AcqRel, Ordering::Acquire, |q| Some(q.saturating_sub(n)));
    }

    /// Bytes queued now.
    pub fn queued(&self) -> usize {
        self.0.load(Ordering::Acquire)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_address_is_blocked_after_its_failures_until_the_window_ends() {
        let l = AuthLimiter::new(3, Duration::from_secs(60));
        let (a, b): (IpAddr, IpAddr) = ("10.0.0.1".parse().unwrap(), "10.0.0.2".parse().unwrap());
        let t0 = Instant::now();
        for i in 0..3 {
            assert_eq!(l.blocked(a, t0), None, "after {i} failures");
            l.failed(a, t0 + Duration::from_secs(i));
        }
        let wait = l.blocked(a, t0 + Duration::from_secs(10)).expect("blocked after 3");
        assert_eq!(wait, Duration::from_secs(50), "until the window that began at t0 ends");
        assert_eq!(l.blocked(b, t0 + Duration::from_secs(10)), None, "another address is not");
        assert_eq!(l.blocked(a, t0 + Duration::from_secs(60)), None, "the window is over");
        // A failure after the window starts a new one.
        l.failed(a, t0 + Duration::from_secs(61));
        assert_eq!(l.blocked(a, t0 + Duration::from_secs(61)), None);
    }

    #[test]
    fn the_addresses_remembered_are_bounded() {
        let l = AuthLimiter::new(3, Duration::from_secs(60));
        let t0 = Instant::now();
        for i in 0..(AUTH_ADDRESSES as u32 + 100) {
            l.failed(IpAddr::from(i.to_be_bytes()), t0 + Duration::from_millis(u64::from(i)));
        }
        assert!(l.addresses() <= AUTH_ADDRESSES, "{}", l.addresses());
        assert!(l.addresses() >= AUTH_ADDRESSES / 2 - 1, "{}", l.addresses());
    }

    #[test]
    fn the_meter_refuses_what_would_pass_the_cap() {
        let m = QueueMeter::default();
        assert!(m.take(600, 1000));
        assert!(!m.take(600, 1000), "600 + 600 > 1000");
        assert_eq!(m.queued(), 600, "a refusal counts nothing");
        m.give(600);
        assert!(m.take(1000, 1000));
        m.give(5000);
        assert_eq!(m.queued(), 0, "never below zero");
    }
}
