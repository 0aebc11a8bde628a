//! Helpers the binary's test files share.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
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

/// A GPU with 3D textures (the volume paths), or `false` (skipped).
pub(crate) fn has_gpu() -> bool {
    mobivis_gpu::test_gpu().is_some_and(|g| g.tier().has_3d_textures())
}

/// A PNG the binary wrote, as RGBA8.
pub(crate) fn read_png(p: &Path) -> image::RgbaImage {
    image::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())).to_rgba8()
}

/// `args` must fail as bad input: exit code 2, one line on stderr, and no `output` left behind.
pub(crate) fn assert_bad_input(args: &[&str], output: &Path) {
    let res = mobivis(args);
    let e = stderr(&res);
    assert_eq!(res.status.code(), Some(2), "{args:?}: {e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
    assert!(!output.exists(), "{args:?}: no output after a failure");
}
