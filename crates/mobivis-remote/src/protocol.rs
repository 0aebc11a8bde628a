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
//! code and text go back in an `error` message; the session survives it.
//! The client messages themselves are [`mobivis_data::message`]'s, shared
//! with the renderer in the page.

use serde::{Deserialize, Serialize};

/// The client messages live with the view they change (the page's own
/// renderer takes the same ones): [`mobivis_data::message`].
pub use mobivis_data::message::{
    ClientMessage, DatasetMessage, Input, MAX_FRAME_SIDE, MAX_MESSAGE_BYTES, MAX_PLANES, MAX_SLICE_SIDE,
    MessageError as ProtocolError, parse_client,
};

/// The protocol's version, sent in `hello`.
pub const PROTOCOL_VERSION: u32 = 1;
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
    Dataset(DatasetMessage),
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

fn jpeg_format() -> String {
    "jpeg".into()
}

impl From<&ProtocolError> for ServerMessage {
    /// The `error` message that answers a refused client message.
    fn from(e: &ProtocolError) -> Self {
        ServerMessage::Error { code: e.code().into(), message: e.to_string() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let e = parse_client("{").unwrap_err();
        match ServerMessage::from(&e) {
            ServerMessage::Error { code, message } => assert!(code == "bad-json" && !message.is_empty()),
            m => panic!("{m:?}"),
        }
    }
}
