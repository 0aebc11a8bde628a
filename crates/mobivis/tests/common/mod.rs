//! Helpers the binary's test files share.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs the binary with `args`.
pub(crate) fn mobivis(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mobivis")).args(args).output().expect("the binary runs")
}

/// A fresh scratch folder for test `name` of file `group`.
pub(crate) fn scratch_in(group: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mobivis-{group}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The real datasets (holding `sub`), or `None` (skipped) — but under CI
/// they must be there.
pub(crate) fn data_dir_with(sub: &str) -> Option<PathBuf> {
    mobivis_io::test_data(sub).map(|r| r.path)
}

/// The process's standard error as text.
pub(crate) fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
