//! The real datasets for the GPU tests (shared with `#[path]`).

use std::path::PathBuf;

/// `$MOBIVIS_DATA` (default `../shared/data` beside the checkout) when it
/// holds the folder `sub` (`meshes`, `volumes`); `None` prints that the real
/// data was skipped, and under `CI=true` a missing folder is a failure.
pub(crate) fn data_dir(sub: &str) -> Option<PathBuf> {
    mobivis_io::test_data(sub).map(|r| r.path)
}
