//! The messages a client sends to a volume renderer — the render server
//! over its WebSocket (`docs/remote-protocol.md`) or the renderer in the
//! page — and how each one changes a [`View`]: one set of inputs, so every
//! control works the same whether the frames come from the server or from
//! the device's own GPU.
//!
//! Every message is parsed by [`parse_client`]: at most
//! [`MAX_MESSAGE_BYTES`], valid JSON, a known `type` with fields of the right
//! types, and every number in its range — else a [`MessageError`] whose
//! [`MessageError::code`] says what was wrong; the receiver goes on.

use serde::{Deserialize, Serialize};

use crate::view::{SliceRequest, TfChoice, View};
use crate::{Orbit, RenderMode, TransferFunction, ViewAxis};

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
    /// the view (−2…2); `view` an axis view instead, `ortho` the projection.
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
        /// An axis view instead of the orbit: `+x`, `-x`, `+y`, `-y`, `+z`
        /// or `-z` (the camera on that side); `null` or absent: the orbit.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        view: Option<String>,
        /// Orthographic projection.
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        ortho: bool,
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
        /// The exact mode when the camera is an orthographic axis view: one
        /// ray per voxel column, the frame as large as the volume's face
        /// (`width` and `height` then only bound nothing).
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        exact: bool,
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

/// The longest dataset name.
pub const MAX_NAME: usize = 64;

/// Whether `name` may name a dataset: 1…[`MAX_NAME`] letters, digits, `.`,
/// `_` and `-`, not starting with a dot and without `..` (never a path).
pub fn valid_dataset_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_NAME
        && name.bytes().all(|c| c.is_ascii_alphanumeric() || b"._-".contains(&c))
        && !name.starts_with('.')
        && !name.contains("..")
}

/// What an input did to a view.
#[derive(Debug, Clone, PartialEq)]
pub enum Applied {
    /// The view changed: the next frame shows it.
    View,
    /// An MPR slice was asked for (the 3D view is unchanged).
    Slice(SliceRequest),
    /// The client has shown frame `n` (flow control; the view is unchanged).
    Ack(u64),
}

impl View {
    /// Applies one input (checked first): the view's new state, or what
    /// else the input asks for.
    pub fn apply(&mut self, input: Input) -> Result<Applied, MessageError> {
        input.check()?;
        match input {
            Input::Camera { azimuth, elevation, distance, pan, view, ortho } => {
                self.orbit = Some(Orbit { azimuth_deg: azimuth.rem_euclid(360.0), elevation_deg: elevation, distance });
                self.pan = pan;
                self.axis = view.map(|v| v.parse()).transpose().map_err(MessageError::OutOfRange)?;
                self.ortho = ortho;
            }
            Input::Mode { mode } => self.mode = mode.parse().map_err(MessageError::OutOfRange)?,
            Input::Preset { name } => self.tf = TfChoice::Preset(name),
            Input::Tf { tf } => self.tf = TfChoice::Custom(tf),
            Input::Window { lo, hi } => self.window = Some((lo, hi)),
            Input::Iso { value } => self.iso = Some(value),
            Input::Clip { planes, crop } => {
                self.planes = planes;
                self.crop = crop;
            }
            Input::Dataset { name } => {
                // Clip planes, window and iso are in the old dataset's units.
                if self.dataset.as_deref() != Some(name.as_str()) {
                    (self.planes, self.crop, self.window, self.iso) = (vec![], None, None, None);
                }
                self.dataset = Some(name);
            }
            Input::Quality { width, height, target_ms, jpeg_quality, exact } => {
                self.size = (width, height);
                self.target_ms = target_ms;
                self.jpeg_cap = jpeg_quality.unwrap_or(100);
                self.exact = exact;
            }
            Input::Interact { active } => self.interacting = active,
            Input::Slice { axis, position, window, size } => {
                let axis = ["x", "y", "z"].iter().position(|a| *a == axis).unwrap_or(2);
                return Ok(Applied::Slice(SliceRequest { axis, position, window: window.map(|[l, h]| (l, h)), size }));
            }
            Input::Ack { frame } => return Ok(Applied::Ack(frame)),
        }
        Ok(Applied::View)
    }
}

/// What a renderer tells its client about the dataset now shown (the
/// `dataset` message: after the first frame's view and after each
/// `dataset` input): what a transfer-function editor and an MPR view need.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetMessage {
    /// The dataset's name.
    pub name: String,
    /// `volume` (the fields below describe it) or `mesh` (they are empty;
    /// `triangles` counts its triangles).
    #[serde(default = "volume_kind")]
    pub kind: String,
    /// A mesh's triangles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub triangles: Option<u64>,
    /// Voxels along x, y, z (as loaded; the GPU may hold fewer).
    pub dims: [u32; 3],
    /// Voxel spacing, mm.
    pub spacing: [f32; 3],
    /// Smallest and largest voxel value.
    pub range: [f32; 2],
    /// Voxel counts in equal bins over `range`.
    pub histogram: Vec<u64>,
    /// The transfer function in use (the TF file format).
    pub tf: serde_json::Value,
    /// The grey window of the projection modes, voxel values.
    pub window: [f32; 2],
    /// The iso value.
    pub iso: f32,
    /// Whether the values look like CT Hounsfield units.
    pub ct: bool,
    /// How the GPU holds it (layout, format, any reduction).
    pub path: String,
}

fn volume_kind() -> String {
    "volume".into()
}

impl DatasetMessage {
    /// The message of a volume of `facts` and `spacing`, with `histogram`,
    /// shown with `view`, held on the GPU as `path` says.
    pub fn volume(
        name: &str,
        facts: &crate::view::VolumeFacts,
        spacing: glam::Vec3,
        histogram: &[u64],
        view: &View,
        path: &str,
    ) -> Self {
        let tf = facts.transfer_function(&view.tf).ok().and_then(|t| serde_json::to_value(t).ok()).unwrap_or_default();
        let window = view.window.unwrap_or(facts.default_window());
        DatasetMessage {
            name: name.to_string(),
            kind: volume_kind(),
            triangles: None,
            dims: facts.dims,
            spacing: spacing.to_array(),
            range: [facts.range.0, facts.range.1],
            histogram: histogram.to_vec(),
            tf,
            window: [window.0, window.1],
            iso: view.iso.unwrap_or(facts.default_iso),
            ct: facts.ct,
            path: path.to_string(),
        }
    }
}

/// Why a client message was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum MessageError {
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

impl MessageError {
    /// The `code` of the `error` message.
    pub fn code(&self) -> &'static str {
        match self {
            MessageError::TooLarge(_) => "too-large",
            MessageError::BadJson(_) => "bad-json",
            MessageError::BadMessage(_) => "bad-message",
            MessageError::OutOfRange(_) => "out-of-range",
            MessageError::Binary => "binary",
        }
    }
}

/// Parses and checks one client text message.
pub fn parse_client(text: &str) -> Result<ClientMessage, MessageError> {
    if text.len() > MAX_MESSAGE_BYTES {
        return Err(MessageError::TooLarge(text.len()));
    }
    // Syntax first, then shape: a truncated message is bad JSON whatever it
    // would have held.
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| MessageError::BadJson(e.to_string()))?;
    let m: ClientMessage = serde_json::from_value(v).map_err(|e| MessageError::BadMessage(e.to_string()))?;
    m.input.check()?;
    Ok(m)
}

impl Input {
    /// Checks every value's range.
    pub fn check(&self) -> Result<(), MessageError> {
        let range = |what: &str, v: f32, lo: f32, hi: f32| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(MessageError::OutOfRange(format!("{what} {v} is outside {lo}…{hi}")))
            }
        };
        match self {
            Input::Camera { azimuth, elevation, distance, pan, view, .. } => {
                range("azimuth", *azimuth, -1e6, 1e6)?;
                range("elevation", *elevation, -89.0, 89.0)?;
                range("distance", *distance, 0.05, 20.0)?;
                range("pan x", pan[0], -2.0, 2.0)?;
                range("pan y", pan[1], -2.0, 2.0)?;
                match view {
                    Some(v) => v
                        .parse::<ViewAxis>()
                        .map(|_| ())
                        .map_err(|e| MessageError::OutOfRange(e.chars().take(80).collect())),
                    None => Ok(()),
                }
            }
            Input::Mode { mode } => mode.parse::<RenderMode>().map(|_| ()).map_err(MessageError::OutOfRange),
            Input::Preset { name } => {
                if crate::transfer::PRESET_NAMES.contains(&name.as_str()) {
                    Ok(())
                } else {
                    Err(MessageError::OutOfRange(format!("no preset '{}'", name.chars().take(64).collect::<String>())))
                }
            }
            Input::Tf { tf } => tf.validate().map_err(|e| MessageError::OutOfRange(e.to_string())),
            Input::Window { lo, hi } => {
                range("window lo", *lo, -1e30, 1e30)?;
                range("window hi", *hi, -1e30, 1e30)?;
                if hi > lo { Ok(()) } else { Err(MessageError::OutOfRange(format!("window {lo}…{hi} is empty"))) }
            }
            Input::Iso { value } => range("iso value", *value, -1e30, 1e30),
            Input::Clip { planes, crop } => {
                if planes.len() > MAX_PLANES {
                    return Err(MessageError::OutOfRange(format!(
                        "{} clip planes, at most {MAX_PLANES}",
                        planes.len()
                    )));
                }
                for p in planes {
                    if !p.iter().all(|v| v.is_finite() && v.abs() <= 1e7) || p[3..].iter().all(|&v| v == 0.0) {
                        return Err(MessageError::OutOfRange(format!(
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
                    return Err(MessageError::OutOfRange(format!("crop box {c:?}: each axis needs lo < hi")));
                }
                Ok(())
            }
            Input::Dataset { name } => {
                if valid_dataset_name(name) {
                    Ok(())
                } else {
                    Err(MessageError::OutOfRange(format!(
                        "dataset name '{}' refused: names are 1 to {MAX_NAME} characters of A-Z a-z 0-9 . _ - (no paths)",
                        name.chars().take(80).collect::<String>()
                    )))
                }
            }
            Input::Quality { width, height, target_ms, jpeg_quality, .. } => {
                for (what, v) in [("width", *width), ("height", *height)] {
                    if !(16..=MAX_FRAME_SIDE).contains(&v) {
                        return Err(MessageError::OutOfRange(format!("{what} {v} is outside 16…{MAX_FRAME_SIDE}")));
                    }
                }
                range("target_ms", *target_ms, 5.0, 1000.0)?;
                match jpeg_quality {
                    Some(q) if !(10..=100).contains(q) => {
                        Err(MessageError::OutOfRange(format!("jpeg_quality {q} is outside 10…100")))
                    }
                    _ => Ok(()),
                }
            }
            Input::Slice { axis, position, window, size } => {
                if !matches!(axis.as_str(), "x" | "y" | "z") {
                    return Err(MessageError::OutOfRange(format!(
                        "slice axis '{}': x, y or z",
                        axis.chars().take(16).collect::<String>()
                    )));
                }
                range("slice position", *position, 0.0, 1.0)?;
                if let Some([lo, hi]) = window
                    && !(lo.is_finite() && hi.is_finite() && hi > lo)
                {
                    return Err(MessageError::OutOfRange(format!("slice window {lo}…{hi} is empty")));
                }
                if !(16..=MAX_SLICE_SIDE).contains(size) {
                    return Err(MessageError::OutOfRange(format!("slice size {size} is outside 16…{MAX_SLICE_SIDE}")));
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
            r#"{"type":"camera","azimuth":0,"elevation":0,"view":"+x","ortho":true}"#,
            r#"{"type":"quality","width":64,"height":64,"exact":true}"#,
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
            (r#"{"type":"camera","azimuth":0,"elevation":0,"view":"+w"}"#, "out-of-range"),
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
            assert!(!e.to_string().is_empty());
        }
        let seven = format!(r#"{{"type":"clip","planes":[{}]}}"#, ["[0,0,0,1,0,0]"; 7].join(","));
        assert_eq!(parse_client(&seven).unwrap_err().code(), "out-of-range");
        let huge = format!(r#"{{"type":"mode","mode":"{}"}}"#, "x".repeat(MAX_MESSAGE_BYTES));
        assert_eq!(parse_client(&huge).unwrap_err(), MessageError::TooLarge(huge.len()));
    }

    #[test]
    fn inputs_change_the_view_as_documented() {
        let mut v = View::default();
        let apply = |v: &mut View, t: &str| v.apply(parse_client(t).unwrap().input).unwrap();
        assert_eq!(
            apply(&mut v, r#"{"type":"camera","azimuth":-30,"elevation":10,"view":"-z","ortho":true}"#),
            Applied::View
        );
        assert_eq!(v.orbit.unwrap().azimuth_deg, 330.0);
        assert_eq!((v.axis, v.ortho), (Some(ViewAxis::NegZ), true));
        apply(&mut v, r#"{"type":"window","lo":0,"hi":5}"#);
        apply(&mut v, r#"{"type":"dataset","name":"a"}"#);
        assert_eq!(v.window, None, "a new dataset clears the old one's units");
        apply(&mut v, r#"{"type":"quality","width":64,"height":32,"exact":true}"#);
        assert_eq!((v.size, v.exact), ((64, 32), true));
        let s = apply(&mut v, r#"{"type":"slice","axis":"y","position":0.25}"#);
        assert!(matches!(s, Applied::Slice(SliceRequest { axis: 1, .. })));
        assert_eq!(apply(&mut v, r#"{"type":"ack","frame":3}"#), Applied::Ack(3));
        assert!(valid_dataset_name("ct_head-2.nrrd") && !valid_dataset_name("../x") && !valid_dataset_name(".hidden"));
    }
}
