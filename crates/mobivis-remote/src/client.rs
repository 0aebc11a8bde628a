//! A blocking client of the protocol (`docs/remote-protocol.md`) for
//! scripts, benchmarks and tests: connect (directly or through a reverse
//! proxy, with a session id the proxy can route by), send view messages,
//! read the server's messages with each frame or slice status joined to its
//! JPEG, and acknowledge frames. It keeps the view messages it sent, so
//! after the server went away [`Client::reconnect`] opens a new session and
//! sends them again: the view comes back on whichever server takes it.

use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tungstenite::{Message, WebSocket};

/// What the server sent.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A JSON message (hello, dataset, tf, error, …).
    Json(Value),
    /// A frame or slice status and its image.
    Image(Value, Vec<u8>),
    /// The connection closed, with the close code when one came.
    Closed(Option<u16>),
}

/// Why a client call failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// The TCP connection or the WebSocket handshake failed.
    #[error("cannot connect to {0}: {1}")]
    Connect(String, String),
    /// Nothing came within the time asked.
    #[error("no answer within {0:?}")]
    Timeout(Duration),
    /// The server sent something that is not the protocol.
    #[error("not the protocol: {0}")]
    Protocol(String),
    /// The connection failed.
    #[error("connection: {0}")]
    Io(String),
}

/// A session of a `mobivis serve` (or of the proxy in front of several).
pub struct Client {
    ws: WebSocket<TcpStream>,
    addr: String,
    token: String,
    session: String,
    /// The latest view message of each type, in the order first sent.
    view: BTreeMap<usize, Value>,
    kinds: Vec<String>,
    seq: u64,
    /// The newest input a frame showed (`input_seq`).
    shown: u64,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client").field("addr", &self.addr).field("session", &self.session).finish()
    }
}

impl Client {
    /// Opens a session at `addr` (`HOST:PORT`) with `token`; `session` goes
    /// in the URL (`&session=…`), the key a proxy routes a session by.
    pub fn connect(addr: &str, token: &str, session: &str) -> Result<Self, ClientError> {
        let ws = open(addr, token, session)?;
        Ok(Client {
            ws,
            addr: addr.into(),
            token: token.into(),
            session: session.into(),
            view: BTreeMap::new(),
            kinds: Vec::new(),
            seq: 0,
            shown: 0,
        })
    }

    /// The session id the URL carries.
    pub fn session(&self) -> &str {
        &self.session
    }

    /// Sends a view message, numbered (`seq`) so that the frame that shows
    /// it says so; returns the number. The client keeps the latest message
    /// of each type for [`Client::reconnect`].
    pub fn send_view(&mut self, mut msg: Value) -> Result<u64, ClientError> {
        self.seq += 1;
        msg["seq"] = json!(self.seq);
        let kind = msg["type"].as_str().unwrap_or_default().to_string();
        let i = match self.kinds.iter().position(|k| *k == kind) {
            Some(i) => i,
            None => {
                self.kinds.push(kind);
                self.kinds.len() - 1
            }
        };
        self.view.insert(i, msg.clone());
        self.send(&msg)?;
        Ok(self.seq)
    }

    /// Sends a message as it is (acks, slices).
    pub fn send(&mut self, msg: &Value) -> Result<(), ClientError> {
        self.ws.send(Message::text(msg.to_string())).map_err(|e| ClientError::Io(e.to_string()))
    }

    /// Opens a new session at the same address with the same session id and
    /// sends the view again (in the order its messages were first sent);
    /// returns the number of the last one, the input whose frame shows the
    /// whole view.
    pub fn reconnect(&mut self) -> Result<u64, ClientError> {
        self.ws = open(&self.addr, &self.token, &self.session)?;
        let msgs: Vec<Value> = self.view.values().cloned().collect();
        let mut last = 0;
        for mut m in msgs {
            self.seq += 1;
            m["seq"] = json!(self.seq);
            self.send(&m)?;
            last = self.seq;
        }
        Ok(last)
    }

    /// The next message within `timeout`; a frame or slice status comes
    /// with its image.
    pub fn next(&mut self, timeout: Duration) -> Result<Event, ClientError> {
        let end = Instant::now() + timeout;
        let first = self.read(end, timeout)?;
        let Message::Text(t) = first else {
            return match first {
                Message::Close(c) => Ok(Event::Closed(c.map(|c| c.code.into()))),
                _ => self.next(end.saturating_duration_since(Instant::now())),
            };
        };
        let v: Value = serde_json::from_str(t.as_str()).map_err(|e| ClientError::Protocol(e.to_string()))?;
        if v["type"] != "frame" && v["type"] != "slice" {
            return Ok(Event::Json(v));
        }
        if let Some(q) = v["input_seq"].as_u64() {
            self.shown = self.shown.max(q);
        }
        match self.read(end, timeout)? {
            Message::Binary(b) => Ok(Event::Image(v, b.to_vec())),
            Message::Close(c) => Ok(Event::Closed(c.map(|c| c.code.into()))),
            other => Err(ClientError::Protocol(format!("a {} status followed by {other:?}", v["type"]))),
        }
    }

    /// The newest input a frame has shown so far (its `input_seq`).
    pub fn shown(&self) -> u64 {
        self.shown
    }

    /// Reads (acking every frame) until a converged frame once a frame has
    /// shown input `seq` or a later one; returns its status and JPEG. An
    /// `error` from the server or a close fails.
    pub fn converged(&mut self, seq: u64, timeout: Duration) -> Result<(Value, Vec<u8>), ClientError> {
        let end = Instant::now() + timeout;
        loop {
            match self.next(end.saturating_duration_since(Instant::now()))? {
                Event::Image(s, jpeg) if s["type"] == "frame" => {
                    self.send(&json!({"type": "ack", "frame": s["frame"]}))?;
                    if self.shown >= seq && s["converged"] == true {
                        return Ok((s, jpeg));
                    }
                }
                Event::Json(v) if v["type"] == "error" => return Err(ClientError::Protocol(v.to_string())),
                Event::Closed(c) => return Err(ClientError::Io(format!("closed ({c:?})"))),
                _ => {}
            }
        }
    }

    /// Closes the session.
    pub fn close(mut self) {
        let _ = self.ws.close(None);
        let _ = self.ws.flush();
    }

    fn read(&mut self, end: Instant, timeout: Duration) -> Result<Message, ClientError> {
        loop {
            let left = end.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(ClientError::Timeout(timeout));
            }
            let _ = self.ws.get_ref().set_read_timeout(Some(left));
            match self.ws.read() {
                Ok(m @ (Message::Text(_) | Message::Binary(_) | Message::Close(_))) => return Ok(m),
                Ok(_) => continue,
                Err(tungstenite::Error::Io(e))
                    if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted) =>
                {
                    continue;
                }
                // Closed, reset, a broken pipe: the server went away.
                Err(
                    tungstenite::Error::ConnectionClosed
                    | tungstenite::Error::AlreadyClosed
                    | tungstenite::Error::Io(_)
                    | tungstenite::Error::Protocol(tungstenite::error::ProtocolError::ResetWithoutClosingHandshake),
                ) => {
                    return Ok(Message::Close(None));
                }
                Err(e) => return Err(ClientError::Io(e.to_string())),
            }
        }
    }
}

fn open(addr: &str, token: &str, session: &str) -> Result<WebSocket<TcpStream>, ClientError> {
    let fail = |e: String| ClientError::Connect(addr.to_string(), e);
    let tcp = TcpStream::connect(addr).map_err(|e| fail(e.to_string()))?;
    let _ = tcp.set_nodelay(true);
    tcp.set_read_timeout(Some(Duration::from_secs(10))).map_err(|e| fail(e.to_string()))?;
    let url = format!("ws://{addr}/ws?token={token}&session={session}");
    let (ws, _) = tungstenite::client(url.as_str(), tcp).map_err(|e| fail(e.to_string()))?;
    Ok(ws)
}
