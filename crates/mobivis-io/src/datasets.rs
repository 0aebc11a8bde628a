//! Where the real datasets are: one rule for the binary, the benches and the
//! tests.
//!
//! `$MOBIVIS_DATA` when it is set (and then it must be a folder: a wrong
//! path is an error, never a silent fallback); otherwise the nearest
//! `shared/data` in the working directory or one of its parents — so a
//! checkout with `../shared/data` beside it finds the data from its root,
//! from any crate's folder (where `cargo test` runs) and from any folder
//! below.

use std::fmt;
use std::path::{Path, PathBuf};

/// The folder of the real datasets and how it was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataRoot {
    /// The folder (holds `volumes/`, `meshes/`, `hdr/`, …).
    pub path: PathBuf,
    /// How [`data_root`] found it.
    pub source: DataSource,
}

/// How [`data_root`] found the datasets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataSource {
    /// From `$MOBIVIS_DATA`.
    Env,
    /// The nearest `shared/data` above the working directory.
    Found,
}

impl fmt::Display for DataRoot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.source {
            DataSource::Env => write!(f, "{} (from MOBIVIS_DATA)", self.path.display()),
            DataSource::Found => {
                write!(f, "{} (found above the working directory; set MOBIVIS_DATA to choose)", self.path.display())
            }
        }
    }
}

impl DataRoot {
    /// `self.path.join(rel)`.
    pub fn join(&self, rel: impl AsRef<Path>) -> PathBuf {
        self.path.join(rel)
    }
}

/// Why [`data_root`] found no datasets: a one-line message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataRootMissing(pub String);

impl fmt::Display for DataRootMissing {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DataRootMissing {}

/// The real datasets, by the rule at the top of this module.
pub fn data_root() -> Result<DataRoot, DataRootMissing> {
    let cwd = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
    data_root_from(std::env::var_os("MOBIVIS_DATA").map(PathBuf::from), &cwd)
}

/// [`data_root`] with the variable's value and the working directory given.
pub fn data_root_from(env: Option<PathBuf>, cwd: &Path) -> Result<DataRoot, DataRootMissing> {
    if let Some(p) = env.filter(|p| !p.as_os_str().is_empty()) {
        let p = if p.is_absolute() { p } else { cwd.join(p) };
        return if p.is_dir() {
            Ok(DataRoot { path: p, source: DataSource::Env })
        } else {
            Err(DataRootMissing(format!("MOBIVIS_DATA={}: not a folder", p.display())))
        };
    }
    cwd.ancestors()
        .map(|a| a.join("shared").join("data"))
        .find(|p| p.is_dir())
        .map(|path| DataRoot { path, source: DataSource::Found })
        .ok_or_else(|| {
            DataRootMissing(format!(
                "no datasets: MOBIVIS_DATA is unset and no shared/data is in {} or a parent",
                cwd.display()
            ))
        })
}

/// For test suites: the datasets when they hold the folder `sub`
/// (`volumes`, `meshes`, `hdr`), printing which folder is used; else `None`,
/// printing that the real data was skipped and why. Under `CI=true` missing
/// data is a failure (a panic naming what is missing), never a skip.
pub fn test_data(sub: &str) -> Option<DataRoot> {
    let ci = std::env::var("CI").as_deref() == Ok("true");
    let why = match data_root() {
        Ok(r) if r.path.join(sub).is_dir() => {
            println!("real data: {r}");
            return Some(r);
        }
        Ok(r) => format!("{} has no {sub}/", r.path.display()),
        Err(e) => e.0,
    };
    assert!(!ci, "CI=true but the real data is missing: {why}");
    println!("skipped the real {sub}: {why}");
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree() -> PathBuf {
        let t = std::env::temp_dir().join(format!("mobivis-datasets-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&t);
        std::fs::create_dir_all(t.join("shared/data/volumes")).unwrap();
        std::fs::create_dir_all(t.join("main/crates/mobivis")).unwrap();
        t
    }

    #[test]
    fn every_folder_of_a_checkout_finds_the_same_data() {
        let t = tree();
        let want = t.join("shared/data");
        for cwd in [t.join("main"), t.join("main/crates"), t.join("main/crates/mobivis"), t.clone()] {
            let r = data_root_from(None, &cwd).unwrap();
            assert_eq!((r.path.as_path(), r.source), (want.as_path(), DataSource::Found), "from {}", cwd.display());
        }
        // The variable wins, relative to the working directory.
        let r = data_root_from(Some("../shared/data".into()), &t.join("main")).unwrap();
        assert_eq!(r.source, DataSource::Env);
        assert!(r.path.join("volumes").is_dir());
        // A wrong variable is an error, not a fallback to the search.
        let e = data_root_from(Some(t.join("nope")), &t.join("main")).unwrap_err();
        assert!(e.0.contains("MOBIVIS_DATA=") && e.0.contains("not a folder"), "{e}");
        let _ = std::fs::remove_dir_all(&t);
    }

    #[test]
    fn no_data_says_where_it_looked() {
        let t = std::env::temp_dir().join(format!("mobivis-datasets-none-{}", std::process::id()));
        std::fs::create_dir_all(&t).unwrap();
        // Only meaningful when no shared/data sits above the temp folder.
        if t.ancestors().any(|a| a.join("shared/data").is_dir()) {
            return;
        }
        let e = data_root_from(None, &t).unwrap_err();
        assert!(e.0.contains("MOBIVIS_DATA is unset") && e.0.contains(&*t.to_string_lossy()), "{e}");
        let _ = std::fs::remove_dir_all(&t);
    }
}
