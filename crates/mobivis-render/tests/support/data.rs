//! The real datasets for the GPU tests (shared with `#[path]`).

use std::path::PathBuf;

/// `$MOBIVIS_DATA` (default `../shared/data` beside the checkout) when it
/// holds the folder `sub` (`meshes`, `volumes`); `None` prints that the real
/// data was skipped, and under `CI=true` a missing folder is a failure.
pub(crate) fn data_dir(sub: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("MOBIVIS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")));
    if dir.join(sub).is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("MOBIVIS_DATA not found at {} (required when CI=true)", dir.display());
    }
    println!("skipped the real {sub}: MOBIVIS_DATA not found");
    None
}
