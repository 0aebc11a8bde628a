//! Exit codes: 0 ok, 2 bad input or usage, 1 any other failure.

use std::fmt;

/// An error caused by the user's input (exit code 2).
#[derive(Debug)]
pub(crate) struct BadInput(pub(crate) String);

impl fmt::Display for BadInput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadInput {}

/// Shorthand for a bad-input error.
pub(crate) fn bad(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(BadInput(msg.into()))
}

/// The exit code an error maps to.
pub(crate) fn exit_code(e: &anyhow::Error) -> i32 {
    for cause in e.chain() {
        if cause.downcast_ref::<BadInput>().is_some() {
            return 2;
        }
        if let Some(io) = cause.downcast_ref::<mobivis_io::IoError>() {
            return if io.is_bad_input() { 2 } else { 1 };
        }
        // A request the device or tier cannot serve (image too large, no 3D
        // textures) is a usage problem, not a crash.
        if let Some(mobivis_gpu::GpuError::Unsupported(_)) = cause.downcast_ref::<mobivis_gpu::GpuError>() {
            return 2;
        }
    }
    1
}

/// One line: the error and its causes joined by ": ".
pub(crate) fn one_line(e: &anyhow::Error) -> String {
    let mut parts: Vec<String> = Vec::new();
    for c in e.chain() {
        let s = c.to_string().replace('\n', " ");
        if !parts.iter().any(|p| p.contains(&s)) {
            parts.push(s);
        }
    }
    parts.join(": ")
}

/// The real datasets, by [`mobivis_io::data_root`]'s one rule, announced on
/// standard error (`data: FOLDER (from MOBIVIS_DATA)`); `None`, said as
/// well, when there are none. A `MOBIVIS_DATA` that is not a folder is bad
/// input, not a silent fallback.
pub(crate) fn datasets() -> anyhow::Result<Option<mobivis_io::DataRoot>> {
    match mobivis_io::data_root() {
        Ok(r) => {
            eprintln!("data: {r}");
            Ok(Some(r))
        }
        Err(e) if std::env::var_os("MOBIVIS_DATA").is_some_and(|v| !v.is_empty()) => Err(bad(e.0)),
        Err(e) => {
            eprintln!("data: {e}");
            Ok(None)
        }
    }
}
