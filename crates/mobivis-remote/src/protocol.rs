//! The messages between a render server and its clients (version
//! [`PROTOCOL_VERSION`]; `docs/remote-protocol.md` is the user's copy).
//!
//! Clients send JSON text messages, one input each, tagged by `type`, with
//! an optional `seq` the server echoes in the status of the first frame that
//! shows it (input-to-frame latency). The server sends JSON text messages
//! (`hello`, `frame`, `error`) and, right after each `frame` status, one
//! binary message: the frame's JPEG.
//!
//! Every client message is parsed by [`parse_client`]: at most
//! [`MAX_MESSAGE_BYTES`], valid JSON, a known `type` with fields of the right
//! types, and every number in its range — else a [`ProtocolError`] whose
//! [`ProtocolError::code`] and text go back in an `error` message; the
//! session survives it.

use mobivis_data::{RenderMode, TransferFunction};
use serde::{Deserialize, Serialize};

/// The protocol's version, sent in `hello`.
pub const PROTOCOL_VERSION: u32 = 1;
/// The largest client message, bytes (a transfer function with thousands of
/// points fits).
pub const MAX_MESSAGE_BYTES: usize = 256 * 1024;
/// The largest frame side a client may ask for, pixels.
pub const MAX_FRAME_SIDE: u32 = 4096;
/// The most clip planes.
pub const MAX_PLANES: usize = 6;

/// One client message: an input and its optional sequence number.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClientMessage {
    /// Echoed as `input_seq` in the first frame that shows this input.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seq: Option<u64>,
    /// The input.
    #[serde(flatten)]
    pub input: Input,
}

/// What a client asks for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum Input {
    /// Orbit camera: degrees around the patient's superior axis (0, 0 =
    /// facing the patient), elevation in −89…89, distance as a multiple of
    /// the fitted one (0.05…20); `pan` shifts the view centre in fractions of
    /// the view (−2…2).
    Camera {
        /// Degrees, any finite value.
        azimuth: f32,
        /// Degrees, −89…89.
        elevation: f32,
        /// Multiple of the distance that fits the volume, 0.05…20.
        #[serde(default = "one")]
        distance: f32,
        /// View-centre shift `[x, y]`, fractions of the view, −2…2.
        #[serde(default)]
        pan: [f32; 2],
    },
    /// Rendering mode: `composite`, `mip`, `minip`, `average` or `iso`.
    Mode {
        /// The mode's name.
        mode: String,
    },
    /// A built-in transfer-function preset by name.
    Preset {
        /// The preset's name.
        name: String,
    },
    /// A transfer function (the TF file format).
    Tf {
        /// The function.
        tf: Box<TransferFunction>,
    },
    /// The grey window of the projection modes, voxel values.
    Window {
        /// Low end.
        lo: f32,
        /// High end (> lo).
        hi: f32,
    },
    /// The iso value of `iso` mode.
    Iso {
        /// Voxel value.
        value: f32,
    },
    /// Clip planes `[px, py, pz, nx, ny, nz]` (voxel coordinates, the side
    /// the normal points to kept) and a crop box `[x0, x1, y0, y1, z0, z1]`
    /// (voxel coordinates); empty and `null` clear them.
    Clip {
        /// Up to [`MAX_PLANES`] planes.
        #[serde(default)]
        planes: Vec<[f32; 6]>,
        /// The crop box.
        #[serde(default)]
        crop: Option<[f32; 6]>,
    },
    /// Switch to the dataset of this catalog name.
    Dataset {
        /// The name (never a path).
        name: String,
    },
    /// Quality hints: the largest frame, the interactive frame-time target
    /// and, optionally, a JPEG quality cap.
    Quality {
        /// Frame width, 16…4096 pixels.
        width: u32,
        /// Frame height, 16…4096 pixels.
        height: u32,
        /// Interactive frame-time target, 5…1000 ms.
        #[serde(default = "default_target")]
        target_ms: f32,
        /// The highest JPEG quality, 10…100.
        #[serde(default)]
        jpeg_quality: Option<u8>,
    },
    /// The user starts (`true`) or stops (`false`) a gesture: interactive
    /// frames while active, refinement to the still image after.
    Interact {
        /// Whether a gesture is under way.
        active: bool,
    },
    /// An MPR slice: the plane across voxel axis `axis` (`x`, `y` or `z`)
    /// at `position` (0…1 through the volume) in a grey window (voxel values;
    /// default the dataset's range), at most `size` pixels per side
    /// (16…2048). The server answers with a `slice` status and its JPEG.
    Slice {
        /// `x`, `y` or `z`.
        axis: String,
        /// 0…1 through the volume along `axis`.
        position: f32,
        /// Grey window `[lo, hi]`, voxel values.
        #[serde(default)]
        window: Option<[f32; 2]>,
        /// The longest side, pixels, 16…2048.
        #[serde(default = "default_slice_size")]
        size: u32,
    },
    /// The client has shown frame `frame` (flow control: the server keeps at
    /// most two frames unacknowledged).
    Ack {
        /// The frame's number.
        frame: u64,
    },
}

fn one() -> f32 {
    1.0
}

fn default_target() -> f32 {
    50.0
}

fn default_slice_size() -> u32 {
    512
}

/// The longest side of an MPR slice a client may ask for.
pub const MAX_SLICE_SIDE: u32 = 2048;

/// A dataset as clients see it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetInfo {
    /// The catalog name.
    pub name: String,
    /// `volume`, `baked-volume`, `dicom`, `mesh` or `environment`.
    pub kind: String,
}

/// What the server sends as JSON text.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum ServerMessage {
    /// The first message of a session.
    Hello {
        /// [`PROTOCOL_VERSION`].
        protocol: u32,
        /// The datasets to pick from.
        datasets: Vec<DatasetInfo>,
        /// The dataset shown first, if any.
        dataset: Option<String>,
        /// The transfer-function presets.
        presets: Vec<String>,
        /// [`MAX_MESSAGE_BYTES`].
        max_message_bytes: usize,
    },
    /// The status of the frame whose JPEG is the next binary message.
    Frame {
        /// Frame number, from 1.
        frame: u64,
        /// Pixels.
        width: u32,
        /// Pixels.
        height: u32,
        /// JPEG bytes.
        bytes: usize,
        /// JPEG quality used.
        quality: u8,
        /// Server render time, ms.
        render_ms: f64,
        /// Encode time, ms.
        encode_ms: f64,
        /// An interactive (reduced) frame, or a refinement pass.
        interactive: bool,
        /// Refinement pass (0 for interactive frames).
        pass: u32,
        /// Whether the still image has converged.
        converged: bool,
        /// The `seq` of the newest input this frame shows.
        input_seq: Option<u64>,
        /// That input's latency as the server measured it: from its arrival
        /// to this frame's send, ms.
        #[serde(default)]
        latency_ms: Option<f64>,
        /// The image format of the binary message: `jpeg`.
        #[serde(default = "jpeg_format")]
        format: String,
    },
    /// The dataset now shown (after `hello` and after each `dataset` input):
    /// what a transfer-function editor and an MPR view need.
    Dataset {
        /// The catalog name.
        name: String,
        /// `volume` (the fields below describe it) or `mesh` (they are
        /// empty; `triangles` counts its triangles).
        #[serde(default = "volume_kind")]
        kind: String,
        /// A mesh's triangles.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        triangles: Option<u64>,
        /// Voxels along x, y, z (as loaded; the GPU may hold fewer).
        dims: [u32; 3],
        /// Voxel spacing, mm.
        spacing: [f32; 3],
        /// Smallest and largest voxel value.
        range: [f32; 2],
        /// Voxel counts in equal bins over `range`.
        histogram: Vec<u64>,
        /// The transfer function in use (the TF file format).
        tf: serde_json::Value,
        /// The grey window of the projection modes, voxel values.
        window: [f32; 2],
        /// The iso value.
        iso: f32,
        /// Whether the values look like CT Hounsfield units.
        ct: bool,
        /// How the GPU holds it (layout, format, any reduction).
        path: String,
    },
    /// The transfer function now in use, after a `preset` input (what the
    /// client's editor starts from).
    Tf {
        /// The function (the TF file format).
        tf: serde_json::Value,
    },
    /// The status of the MPR slice whose JPEG is the next binary message.
    Slice {
        /// `x`, `y` or `z`.
        axis: String,
        /// The voxel slice shown.
        index: u32,
        /// Slices along `axis`.
        count: u32,
        /// Pixels.
        width: u32,
        /// Pixels.
        height: u32,
        /// JPEG bytes.
        bytes: usize,
    },
    /// A refused message: the session goes on.
    Error {
        /// Machine-readable: [`ProtocolError::code`] or a server code.
        code: String,
        /// What was wrong, for people.
        message: String,
    },
}

fn volume_kind() -> String {
    "volume".into()
}

fn jpeg_format() -> String {
    "jpeg".into()
}

/// Why a client message was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum ProtocolError {
    /// Over [`MAX_MESSAGE_BYTES`].
    #[error("message of {0} bytes is over the {MAX_MESSAGE_BYTES}-byte limit")]
    TooLarge(usize),
    /// Not JSON.
    #[error("not JSON: {0}")]
    BadJson(String),
    /// JSON, but not a known message (unknown `type`, missing field, wrong
    /// field type).
    #[error("not a message of this protocol: {0}")]
    BadMessage(String),
    /// A value out of its range.
    #[error("{0}")]
    OutOfRange(String),
    /// Binary messages come only from the server.
    #[error("clients send text (JSON) messages only")]
    Binary,
}

impl ProtocolError {
    /// The `code` of the `error` message.
    pub fn code(&self) -> &'static str {
        match self {
            ProtocolError::TooLarge(_) => "too-large",
            ProtocolError::BadJson(_) => "bad-json",
            ProtocolError::BadMessage(_) => "bad-message",
            ProtocolError::OutOfRange(_) => "out-of-range",
            ProtocolError::Binary => "binary",
        }
    }

    /// The `error` message to send back.
    pub fn to_message(&self) -> ServerMessage {
        ServerMessage::Error { code: self.code().into(), message: self.to_string() }
    }
}

/// Parses and checks one client text message.
pub fn parse_client(text: &str) -> Result<ClientMessage, ProtocolError> {
    if text.len() > MAX_MESSAGE_BYTES {
        return Err(ProtocolError::TooLarge(text.len()));
    }
    // Syntax first, then shape: a truncated message is bad JSON whatever it
    // would have held.
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| ProtocolError::BadJson(e.to_string()))?;
    let m: ClientMessage = serde_json::from_value(v).map_err(|e| ProtocolError::BadMessage(e.to_string()))?;
    m.input.check()?;
    Ok(m)
}

impl Input {
    /// Checks every value's range.
    pub fn check(&self) -> Result<(), ProtocolError> {
        let range = |what: &str, v: f32, lo: f32, hi: f32| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(ProtocolError::OutOfRange(format!("{what} {v} is outside {lo}…{hi}")))
            }
        };
        match self {
            Input::Camera { azimuth, elevation, distance, pan } => {
                range("azimuth", *azimuth, -1e6, 1e6)?;
                range("elevation", *elevation, -89.0, 89.0)?;
                range("distance", *distance, 0.05, 20.0)?;
                range("pan x", pan[0], -2.0, 2.0)?;
                range("pan y", pan[1], -2.0, 2.0)
            }
            Input::Mode { mode } => mode.parse::<RenderMode>().map(|_| ()).map_err(ProtocolError::OutOfRange),
            Input::Preset { name } => {
                if mobivis_data::transfer::PRESET_NAMES.contains(&name.as_str()) {
                    Ok(())
                } else {
                    Err(ProtocolError::OutOfRange(format!("no preset '{}'", name.chars().take(64).collect::<String>())))
                }
            }
            Input::Tf { tf } => tf.validate().map_err(|e| ProtocolError::OutOfRange(e.to_string())),
            Input::Window { lo, hi } => {
                range("window lo", *lo, -1e30, 1e30)?;
                range("window hi", *hi, -1e30, 1e30)?;
                if hi > lo { Ok(()) } else { Err(ProtocolError::OutOfRange(format!("window {lo}…{hi} is empty"))) }
            }
            Input::Iso { value } => range("iso value", *value, -1e30, 1e30),
            Input::Clip { planes, crop } => {
                if planes.len() > MAX_PLANES {
                    return Err(ProtocolError::OutOfRange(format!(
                        "{} clip planes, at most {MAX_PLANES}",
                        planes.len()
                    )));
                }
                for p in planes {
                    if !p.iter().all(|v| v.is_finite() && v.abs() <= 1e7) || p[3..].iter().all(|&v| v == 0.0) {
                        return Err(ProtocolError::OutOfRange(format!(
                            "clip plane {p:?}: finite values and a non-zero normal"
                        )));
                    }
                }
                if let Some(c) = crop
                    && (!c.iter().all(|v| v.is_finite() && v.abs() <= 1e7)
                        || c[0] >= c[1]
                        || c[2] >= c[3]
                        || c[4] >= c[5])
                {
                    return Err(ProtocolError::OutOfRange(format!("crop box {c:?}: each axis needs lo < hi")));
                }
                Ok(())
            }
            Input::Dataset { name } => {
                crate::catalog::check_name(name).map_err(|e| ProtocolError::OutOfRange(e.to_string()))
            }
            Input::Quality { width, height, target_ms, jpeg_quality } => {
                for (what, v) in [("width", *width), ("height", *height)] {
                    if !(16..=MAX_FRAME_SIDE).contains(&v) {
                        return Err(ProtocolError::OutOfRange(format!("{what} {v} is outside 16…{MAX_FRAME_SIDE}")));
                    }
                }
                range("target_ms", *target_ms, 5.0, 1000.0)?;
                match jpeg_quality {
                    Some(q) if !(10..=100).contains(q) => {
                        Err(ProtocolError::OutOfRange(format!("jpeg_quality {q} is outside 10…100")))
                    }
                    _ => Ok(()),
                }
            }
            Input::Slice { axis, position, window, size } => {
                if !matches!(axis.as_str(), "x" | "y" | "z") {
                    return Err(ProtocolError::OutOfRange(format!(
                        "slice axis '{}': x, y or z",
                        axis.chars().take(16).collect::<String>()
                    )));
                }
                range("slice position", *position, 0.0, 1.0)?;
                if let Some([lo, hi]) = window
                    && !(lo.is_finite() && hi.is_finite() && hi > lo)
                {
                    return Err(ProtocolError::OutOfRange(format!("slice window {lo}…{hi} is empty")));
                }
                if !(16..=MAX_SLICE_SIDE).contains(size) {
                    return Err(ProtocolError::OutOfRange(format!("slice size {size} is outside 16…{MAX_SLICE_SIDE}")));
                }
                Ok(())
            }
            Input::Interact { .. } | Input::Ack { .. } => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_input_parses_and_round_trips() {
        let texts = [
            r#"{"type":"camera","azimuth":30,"elevation":-10,"distance":0.8,"pan":[0.1,0],"seq":7}"#,
            r#"{"type":"camera","azimuth":30,"elevation":10}"#,
            r#"{"type":"mode","mode":"mip"}"#,
            r#"{"type":"preset","name":"ct-bone"}"#,
            r#"{"type":"tf","tf":{"name":"x","color":[[0,1,1,1]],"opacity":[[0,0],[1,1]]}}"#,
            r#"{"type":"window","lo":-100,"hi":300}"#,
            r#"{"type":"iso","value":300}"#,
            r#"{"type":"clip","planes":[[10,0,0,1,0,0]],"crop":[0,10,0,20,0,30]}"#,
            r#"{"type":"clip"}"#,
            r#"{"type":"dataset","name":"cranium_ct"}"#,
            r#"{"type":"quality","width":1280,"height":720,"target_ms":40,"jpeg_quality":80}"#,
            r#"{"type":"interact","active":true}"#,
            r#"{"type":"ack","frame":12}"#,
            r#"{"type":"slice","axis":"z","position":0.5,"window":[-100,300],"size":256}"#,
            r#"{"type":"slice","axis":"x","position":0}"#,
        ];
        for t in texts {
            let m = parse_client(t).unwrap_or_else(|e| panic!("{t}: {e}"));
            let back = parse_client(&serde_json::to_string(&m).unwrap()).unwrap();
            assert_eq!(back, m, "{t}");
        }
        let m = parse_client(texts[0]).unwrap();
        assert_eq!(m.seq, Some(7));
        assert!(matches!(m.input, Input::Camera { distance, .. } if distance == 0.8));
        assert!(matches!(parse_client(texts[1]).unwrap().input, Input::Camera { distance, .. } if distance == 1.0));
    }

    #[test]
    fn bad_messages_get_a_coded_error() {
        let cases = [
            ("{", "bad-json"),
            ("[1,2", "bad-json"),
            ("\"hello\"", "bad-message"),
            (r#"{"type":"warp","speed":9}"#, "bad-message"),
            (r#"{"type":"camera","azimuth":"left","elevation":0}"#, "bad-message"),
            (r#"{"type":"camera","elevation":0}"#, "bad-message"),
            (r#"{"type":"ack","frame":-1}"#, "bad-message"),
            (r#"{"type":"camera","azimuth":0,"elevation":95}"#, "out-of-range"),
            (r#"{"type":"camera","azimuth":0,"elevation":0,"distance":0}"#, "out-of-range"),
            (r#"{"type":"camera","azimuth":1e30,"elevation":0}"#, "out-of-range"),
            (r#"{"type":"mode","mode":"xray"}"#, "out-of-range"),
            (r#"{"type":"preset","name":"nope"}"#, "out-of-range"),
            (r#"{"type":"tf","tf":{"name":"x","color":[[0,2,0,0]],"opacity":[[0,0]]}}"#, "out-of-range"),
            (r#"{"type":"window","lo":5,"hi":5}"#, "out-of-range"),
            (r#"{"type":"clip","planes":[[0,0,0,0,0,0]]}"#, "out-of-range"),
            (r#"{"type":"clip","crop":[5,1,0,1,0,1]}"#, "out-of-range"),
            (r#"{"type":"dataset","name":"../../etc/passwd"}"#, "out-of-range"),
            (r#"{"type":"quality","width":100000,"height":720}"#, "out-of-range"),
            (r#"{"type":"quality","width":1280,"height":720,"target_ms":0}"#, "out-of-range"),
            (r#"{"type":"quality","width":1280,"height":720,"jpeg_quality":3}"#, "out-of-range"),
            (r#"{"type":"slice","axis":"w","position":0.5}"#, "out-of-range"),
            (r#"{"type":"slice","axis":"z","position":1.5}"#, "out-of-range"),
            (r#"{"type":"slice","axis":"z","position":0.5,"window":[3,3]}"#, "out-of-range"),
            (r#"{"type":"slice","axis":"z","position":0.5,"size":9000}"#, "out-of-range"),
        ];
        for (t, code) in cases {
            let e = parse_client(t).expect_err(t);
            assert_eq!(e.code(), code, "{t}: {e}");
            match e.to_message() {
                ServerMessage::Error { code: c, message } => assert!(c == code && !message.is_empty()),
                m => panic!("{m:?}"),
            }
        }
        let seven = format!(r#"{{"type":"clip","planes":[{}]}}"#, ["[0,0,0,1,0,0]"; 7].join(","));
        assert_eq!(parse_client(&seven).unwrap_err().code(), "out-of-range");
        let huge = format!(r#"{{"type":"mode","mode":"{}"}}"#, "x".repeat(MAX_MESSAGE_BYTES));
        assert_eq!(parse_client(&huge).unwrap_err(), ProtocolError::TooLarge(huge.len()));
    }

    #[test]
    fn server_messages_serialize_with_their_type() {
        let f = ServerMessage::Frame {
            frame: 3,
            width: 640,
            height: 360,
            bytes: 41_000,
            quality: 70,
            render_ms: 12.5,
            encode_ms: 3.0,
            interactive: true,
            pass: 0,
            converged: false,
            input_seq: Some(9),
            latency_ms: Some(20.0),
            format: "jpeg".into(),
        };
        let v: serde_json::Value = serde_json::to_value(&f).unwrap();
        assert_eq!(v["type"], "frame");
        assert_eq!(v["input_seq"], 9);
        let back: ServerMessage = serde_json::from_value(v).unwrap();
        assert_eq!(back, f);
    }
}
