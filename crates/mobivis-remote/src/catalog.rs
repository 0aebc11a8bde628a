//! The datasets a server offers: what lies under its `--data` folder,
//! listed **by name**. A client picks a dataset by one of these names and
//! never sends a path; a name that looks like a path (separators, `..`,
//! anything outside `A–Z a–z 0–9 . _ -`) is refused before any lookup, so no
//! request can reach a file outside the folder.
//!
//! Kinds, by file name: volumes (`.nrrd`, `.nhdr`, `.nii`, `.nii.gz`,
//! `.mhd`, `.mha`, `.vti`, `.vtk`), baked volume assets (`.mvol`), DICOM
//! series (a folder holding `.dcm` files, or files without an extension),
//! meshes (`.gltf`, `.glb`, `.obj`, `.ply`, `.ply.gz`) and baked
//! environments (a folder with a `manifest.json` beside `.ktx2` files).
//! A dataset's name is its file name without the kind's extension (a
//! folder's: the folder name), made unique with `-2`, `-3`, … in path
//! order. Hidden entries (`.name`) and symbolic links are skipped: a link
//! could lead out of the folder.

use std::path::{Path, PathBuf};

use serde::Serialize;

/// The longest dataset name.
pub const MAX_NAME: usize = mobivis_data::message::MAX_NAME;
/// The most datasets a catalog lists (a folder with more is cut, in path order).
pub const MAX_DATASETS: usize = 4096;
/// How deep below `--data` the scan looks.
pub const MAX_DEPTH: usize = 4;

/// What a dataset is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// A volume file.
    Volume,
    /// A baked `.mvol` volume asset.
    BakedVolume,
    /// A folder of DICOM files.
    Dicom,
    /// A mesh or glTF scene.
    Mesh,
    /// A baked environment folder.
    Environment,
}

/// One dataset of the catalog.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Dataset {
    /// The name clients use.
    pub name: String,
    /// What it is.
    pub kind: Kind,
    /// Where it is (server side only: never sent to clients).
    #[serde(skip)]
    pub path: PathBuf,
}

/// Why a lookup failed.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[non_exhaustive]
pub enum CatalogError {
    /// The name is not a dataset name (path-like or badly formed).
    #[error("dataset name '{0}' refused: names are 1 to 64 characters of A-Z a-z 0-9 . _ - (no paths)")]
    BadName(String),
    /// No dataset has that name.
    #[error("no dataset named '{0}'")]
    Unknown(String),
}

/// The datasets under a folder.
#[derive(Debug, Clone, Default)]
pub struct Catalog {
    datasets: Vec<Dataset>,
}

const VOLUME_EXT: &[&str] = &[".nii.gz", ".nrrd", ".nhdr", ".nii", ".mhd", ".mha", ".vti", ".vtk"];
const MESH_EXT: &[&str] = &[".ply.gz", ".gltf", ".glb", ".obj", ".ply"];

/// The kind and name of a file, by its extension.
fn classify_file(file: &str) -> Option<(Kind, &str)> {
    let lower = file.to_ascii_lowercase();
    let strip = |exts: &[&str]| exts.iter().find(|e| lower.ends_with(*e)).map(|e| &file[..file.len() - e.len()]);
    if let Some(stem) = strip(&[".mvol"]) {
        return Some((Kind::BakedVolume, stem));
    }
    if let Some(stem) = strip(VOLUME_EXT) {
        return Some((Kind::Volume, stem));
    }
    strip(MESH_EXT).map(|stem| (Kind::Mesh, stem))
}

/// The kind of a folder: a baked environment or a DICOM series; `None`: an
/// ordinary folder to scan into.
fn classify_dir(dir: &Path) -> Option<Kind> {
    if dir.join("manifest.json").is_file() {
        return Some(Kind::Environment);
    }
    let entries = std::fs::read_dir(dir).ok()?;
    let mut files = 0usize;
    let mut dicom = 0usize;
    for e in entries.flatten().take(256) {
        let p = e.path();
        if e.file_type().is_ok_and(|t| t.is_file()) {
            files += 1;
            let name = p.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
            if name.ends_with(".dcm") || (!name.contains('.') && has_dicm_magic(&p)) {
                dicom += 1;
            }
        }
    }
    (files > 0 && dicom * 2 >= files).then_some(Kind::Dicom)
}

/// Whether a file has the DICOM preamble's `DICM` at byte 128.
fn has_dicm_magic(p: &Path) -> bool {
    use std::io::Read;
    let mut b = [0u8; 132];
    std::fs::File::open(p).and_then(|mut f| f.read_exact(&mut b)).is_ok() && &b[128..] == b"DICM"
}

/// A name made of allowed characters, `-` where others were.
fn sanitize(stem: &str) -> String {
    let s: String = stem
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.' { c } else { '-' })
        .take(MAX_NAME - 4)
        .collect();
    let s = s.trim_matches('.').to_string();
    if s.is_empty() { "dataset".into() } else { s }
}

/// Checks that `name` is a dataset name, not a path.
pub fn check_name(name: &str) -> Result<(), CatalogError> {
    if mobivis_data::message::valid_dataset_name(name) {
        Ok(())
    } else {
        Err(CatalogError::BadName(name.chars().take(80).collect()))
    }
}

impl Catalog {
    /// Lists `dir` (up to [`MAX_DEPTH`] folders deep, [`MAX_DATASETS`]
    /// datasets, in path order). An unreadable folder is an error; unreadable
    /// entries below it are skipped.
    pub fn scan(dir: &Path) -> std::io::Result<Self> {
        let mut found: Vec<(PathBuf, Kind, String)> = Vec::new();
        std::fs::read_dir(dir)?;
        walk(dir, 0, &mut found);
        found.sort_by(|a, b| a.0.cmp(&b.0));
        found.truncate(MAX_DATASETS);
        let mut datasets: Vec<Dataset> = Vec::with_capacity(found.len());
        for (path, kind, stem) in found {
            let base = sanitize(&stem);
            let mut name = base.clone();
            let mut k = 2;
            while datasets.iter().any(|d| d.name == name) {
                name = format!("{base}-{k}");
                k += 1;
            }
            datasets.push(Dataset { name, kind, path });
        }
        Ok(Catalog { datasets })
    }

    /// Every dataset, in path order.
    pub fn datasets(&self) -> &[Dataset] {
        &self.datasets
    }

    /// The dataset called `name` (refusing path-like names first).
    pub fn get(&self, name: &str) -> Result<&Dataset, CatalogError> {
        check_name(name)?;
        self.datasets.iter().find(|d| d.name == name).ok_or_else(|| CatalogError::Unknown(name.into()))
    }

    /// The dataset a client sees first: the first volume (a volume file, a
    /// baked volume or a DICOM series), if any.
    pub fn default_volume(&self) -> Option<&Dataset> {
        self.datasets.iter().find(|d| matches!(d.kind, Kind::Volume | Kind::BakedVolume | Kind::Dicom))
    }
}

fn walk(dir: &Path, depth: usize, found: &mut Vec<(PathBuf, Kind, String)>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        if found.len() >= MAX_DATASETS {
            return;
        }
        let name = e.file_name().to_string_lossy().into_owned();
        let Ok(ft) = e.file_type() else { continue };
        // Hidden entries and links are skipped (a link may leave the folder).
        if name.starts_with('.') || ft.is_symlink() {
            continue;
        }
        let path = e.path();
        if ft.is_dir() {
            match classify_dir(&path) {
                Some(kind) => found.push((path, kind, name)),
                None if depth + 1 < MAX_DEPTH => walk(&path, depth + 1, found),
                None => {}
            }
        } else if ft.is_file()
            && let Some((kind, stem)) = classify_file(&name)
        {
            let stem = stem.to_string();
            found.push((path, kind, stem));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mobivis-catalog-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn lists_datasets_by_name_and_kind() {
        let d = scratch("kinds");
        for f in ["ct.nhdr", "brain.nii.gz", "head.mvol", "dragon.ply.gz", "notes.txt", ".hidden.nrrd"] {
            std::fs::write(d.join(f), b"x").unwrap();
        }
        std::fs::create_dir_all(d.join("sub/deeper")).unwrap();
        std::fs::write(d.join("sub/ct.nrrd"), b"x").unwrap();
        std::fs::write(d.join("sub/deeper/My Scene.glb"), b"x").unwrap();
        std::fs::create_dir_all(d.join("env")).unwrap();
        std::fs::write(d.join("env/manifest.json"), b"{}").unwrap();
        std::fs::create_dir_all(d.join("series")).unwrap();
        for i in 0..3 {
            let mut b = vec![0u8; 132];
            b[128..].copy_from_slice(b"DICM");
            std::fs::write(d.join(format!("series/IM{i}")), b).unwrap();
        }
        let c = Catalog::scan(&d).unwrap();
        let names: Vec<(&str, Kind)> = c.datasets().iter().map(|x| (x.name.as_str(), x.kind)).collect();
        assert_eq!(
            names,
            vec![
                ("brain", Kind::Volume),
                ("ct", Kind::Volume),
                ("dragon", Kind::Mesh),
                ("env", Kind::Environment),
                ("head", Kind::BakedVolume),
                ("series", Kind::Dicom),
                ("ct-2", Kind::Volume),
                ("My-Scene", Kind::Mesh),
            ]
        );
        assert_eq!(c.get("ct-2").unwrap().path, d.join("sub/ct.nrrd"));
        assert_eq!(c.default_volume().unwrap().name, "brain");
        // Paths are never serialized.
        let json = serde_json::to_string(c.datasets()).unwrap();
        assert!(!json.contains(d.to_str().unwrap()) && !json.contains("path"), "{json}");
    }

    #[test]
    fn path_like_names_are_refused_before_any_lookup() {
        let c = Catalog::default();
        for bad in ["../etc/passwd", "/etc/passwd", "a/b", "a\\b", "..", ".hidden", "x..y", "", "a b", "ct%2F..", "é"]
        {
            assert!(matches!(c.get(bad), Err(CatalogError::BadName(_))), "{bad:?}");
        }
        assert!(matches!(c.get(&"a".repeat(65)), Err(CatalogError::BadName(_))));
        assert_eq!(c.get("ct"), Err(CatalogError::Unknown("ct".into())));
    }

    #[cfg(unix)]
    #[test]
    fn symbolic_links_are_not_followed() {
        let d = scratch("links");
        let outside = scratch("outside");
        std::fs::write(outside.join("secret.nrrd"), b"x").unwrap();
        std::os::unix::fs::symlink(&outside, d.join("link")).unwrap();
        std::os::unix::fs::symlink(outside.join("secret.nrrd"), d.join("secret.nrrd")).unwrap();
        assert!(Catalog::scan(&d).unwrap().datasets().is_empty());
        assert!(Catalog::scan(&d.join("missing")).is_err());
    }
}
