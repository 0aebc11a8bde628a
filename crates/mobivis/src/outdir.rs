//! Output folders written atomically.

use std::path::Path;

use anyhow::{Context, Result};

use crate::errors::bad;

/// Writes the output folder `out` atomically: `fill` writes into a sibling
/// temporary folder, which then replaces `out` — only when `out` is absent,
/// empty, or holds `marker` (an earlier output of the same kind, `kind` in
/// the refusal). On any failure the temporary folder is removed and `out`
/// is untouched.
pub(crate) fn write_folder<T>(
    out: &Path,
    marker: &str,
    kind: &str,
    fill: impl FnOnce(&Path) -> Result<T>,
) -> Result<T> {
    let tmp = out.with_extension(format!("partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).with_context(|| format!("{}: cannot create the output folder", tmp.display()))?;
    let value = match fill(&tmp) {
        Ok(v) => v,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    if out.exists() {
        if !out.join(marker).exists() && std::fs::read_dir(out).map(|mut d| d.next().is_some()).unwrap_or(true) {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(bad(format!("{}: exists and is not {kind}; not overwriting it", out.display())));
        }
        std::fs::remove_dir_all(out).with_context(|| format!("{}: cannot replace the old output", out.display()))?;
    }
    std::fs::rename(&tmp, out).with_context(|| format!("{}: cannot move the output into place", out.display()))?;
    Ok(value)
}
