//! Errors of the GPU layer.

/// What went wrong on the GPU side.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GpuError {
    /// No adapter for the requested backend.
    #[error(
        "no GPU adapter found for backend '{backend}'. On a machine without a GPU driver install a \
         software one: `sudo apt-get install mesa-vulkan-drivers libvulkan1` (Vulkan, lavapipe) or \
         `sudo apt-get install libegl1 libgl1-mesa-dri` (OpenGL, llvmpipe) on Debian/Ubuntu, \
         `sudo dnf install mesa-vulkan-drivers` on Fedora; then run again"
    )]
    NoAdapter {
        /// The backend that was asked for.
        backend: String,
    },
    /// The adapter refused the device (limits or features).
    #[error("could not open the GPU device on {adapter}: {reason}")]
    RequestDevice {
        /// Adapter name.
        adapter: String,
        /// wgpu's reason.
        reason: String,
    },
    /// A value of `MOBIVIS_BACKEND` / `MOBIVIS_TIER` is not known.
    #[error("{0}")]
    BadOption(String),
    /// A validation error caught by an error scope (or recorded as uncaptured).
    #[error("GPU validation error in {context}: {message}")]
    Validation {
        /// What was being done.
        context: String,
        /// wgpu's message, first line.
        message: String,
    },
    /// The GPU ran out of memory.
    #[error("GPU out of memory in {context}")]
    OutOfMemory {
        /// What was being done.
        context: String,
    },
    /// The tier does not allow what was asked.
    #[error("{0}")]
    Unsupported(String),
    /// Mapping a buffer for readback failed.
    #[error("GPU readback failed: {0}")]
    Readback(String),
}

impl GpuError {
    #[cfg_attr(target_arch = "wasm32", allow(dead_code))]
    pub(crate) fn from_wgpu(context: &str, e: wgpu::Error) -> Self {
        match e {
            wgpu::Error::OutOfMemory { .. } => GpuError::OutOfMemory { context: context.to_string() },
            other => GpuError::Validation { context: context.to_string(), message: one_line(&other.to_string()) },
        }
    }
}

/// Collapses a multi-line wgpu message into one line.
pub(crate) fn one_line(s: &str) -> String {
    s.split('\n').map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" — ")
}
