//! # mobivis-io — files in, data types out
//!
//! Owns the file formats of mobivis: volume readers (NRRD, NIfTI-1/2,
//! MetaImage, raw, DICOM series, legacy VTK, VTK XML ImageData) that produce
//! [`mobivis_data::Volume`], environment-map readers (Radiance `.hdr`,
//! OpenEXR; equirect, cube cross or six faces) that produce
//! [`mobivis_data::HdrImage`] / [`mobivis_data::Cubemap`], and writers
//! ([`write_png`], [`atomic_write`], the KTX2 writers [`write_ktx2_cubemap`]
//! and [`write_ktx2_2d`]). It depends on `mobivis-data` and on format
//! libraries only — never on the GPU crates.
//!
//! The front doors are [`read_volume`]: it picks the reader from the
//! extension, a folder (a DICOM series) or the first bytes of the file
//! ([`Format::detect`]); and [`read_environment`] / [`read_env_image`] for
//! environment maps ([`EnvFormat::detect`], [`EnvLayout`]).
//! [`ReadOptions`] carries the memory cap and the parameters of headerless
//! raw files.
//!
//! ## Contract
//!
//! - **Files are untrusted.** Every reader validates its header and computes
//!   the byte count of the voxels with checked arithmetic *before*
//!   allocating, compares it with the data actually present and with
//!   [`ReadOptions::max_bytes`], and never panics on any input.
//!   Compressed streams are decompressed with a limit (never unbounded).
//! - **Errors are one line** that starts with the file's path and says what
//!   is wrong, e.g. `cranium_ct.nhdr: data file cranium.raw is 2,000,000
//!   bytes but the header needs 14,155,776 (256×256×108 int16)`.
//!   [`IoError::is_bad_input`] tells bad input (CLI exit code 2) from
//!   system failures.
//! - **Writes are atomic**: data goes to `<path>.tmp`, which is then renamed
//!   over `<path>`; a failed write leaves no half-written file behind.
//! - **One world convention**: voxel index (voxel centres at integers) →
//!   LPS millimetres, as [`mobivis_data::Volume`] defines it; RAS formats
//!   (NIfTI, NRRD with a RAS space) are converted.
//! - **One voxel-type mapping**, in the private `samples` module used by all
//!   readers: `u8 → U8`, `i8/i16 → I16`, `u16 → U16`, floats → `F32`;
//!   32/64-bit integers are narrowed to the smallest of `U8`, `I16`, `U16`
//!   that holds the values present (else `F32`); rescaled data (slope,
//!   intercept) with integral slope and intercept is narrowed the same way
//!   from the rescaled range (CT in Hounsfield units → `I16`), anything else
//!   becomes `F32`.
//! - The memory cap counts the larger of the bytes of samples read from the
//!   file and the bytes of decoded voxels. Text formats (ASCII VTK, VTI)
//!   are read whole only up to 4 × the cap (+ 1 MiB).
//!
//! ## Formats
//!
//! | format | reads | does not read (clear error) |
//! |---|---|---|
//! | NRRD `.nrrd` / `.nhdr` | attached and detached headers (`data file:` / `datafile:` relative to the header), encodings raw / gzip / ascii, all scalar types and spellings, `endian`, `spacings`, `space directions` (with `none`), `space origin`, `space` (RAS/LAS → LPS), `byte skip` (−1 for raw), `line skip`; dimension 3, 2 (one slice), or more with extra size-1 axes | `LIST` / numbered data files, hex and bzip2 encodings, `block` type |
//! | NIfTI-1/2 `.nii` / `.nii.gz` | both byte orders, `vox_offset`, scalar datatypes (u8…u64, i8…i64, f32, f64), `scl_slope`/`scl_inter`, sform → qform → pixdim orientation (RAS → LPS) | `.hdr`/`.img` pairs, complex / RGB, 4-D with more than one volume |
//! | MetaImage `.mhd` / `.mha` | `NDims` 2/3, `DimSize`, `ElementSpacing`/`ElementSize`, all `MET_*` scalar types, byte order, zlib `CompressedData` (+ `CompressedDataSize`), `HeaderSize` (−1), `Offset`, `TransformMatrix` | channels > 1, `LIST` / file patterns |
//! | raw | [`RawParams`]; the file must be exactly offset + voxels long | — |
//! | DICOM folder / `.dcm` | series grouped by SeriesInstanceUID (largest wins), sorted along the slice normal, z spacing = median position gap, rescale per slice, MONOCHROME1/2, 8/16/32-bit, multi-frame single files; uncompressed, deflated data sets (inflated here, with a limit), JPEG baseline/extended/lossless (library codecs), RLE (own decoder) | colour, JPEG-LS, JPEG 2000, HTJ2K, JPEG XL, video syntaxes, multi-frame files inside a series |
//! | legacy VTK `.vtk` | `STRUCTURED_POINTS`, ASCII / BINARY (big-endian), `SPACING`/`ASPECT_RATIO`, `ORIGIN`, first `POINT_DATA` `SCALARS` | other datasets, vectors / multi-component, cell data before point scalars |
//! | VTK ImageData `.vti` | one piece, `WholeExtent`, `Spacing`, `Origin`, `Direction`, the `Scalars=` point array, ascii / inline base64 (UInt32/UInt64 headers, zlib blocks) / raw appended, either byte order | several pieces, components > 1, LZ4/LZMA, base64 appended data |
//!
//! Environment maps ([`read_env_image`], [`read_environment`]):
//!
//! | format | reads | does not read (clear error) |
//! |---|---|---|
//! | Radiance `.hdr` (`.pic`, `.rgbe`) | `#?RADIANCE` / `#?RGBE` (any `#?` line), `FORMAT=32-bit_rle_rgbe` (or none), new-style RLE, flat / old-style RLE, all eight resolution-line orientations (`-Y H +X W` and its flips and transposes); `EXPOSURE` is reported, not applied; texels `m · 2^(e−136)` | XYZE and other `FORMAT`s, headers over 64 KiB |
//! | OpenEXR `.exr` | every compression (DWAA/DWAB included), scanline and tiled, half / float / uint; the first layer with R, G, B (alpha ignored), else the first with Y (grey); the largest mip level; data window size checked against the cap | deep data, luminance/chroma (RY, BY) |
//! | layouts | equirect (2:1), horizontal 4:3 and vertical 3:4 cube crosses (cmft layout, see [`EnvLayout`]), six face files (`px`/`posx`/`right` schemes) | other proportions, non-square or mismatched faces |
//!
//! Every pixel is clamped: NaN → 0, +∞ → 65504, negative → 0, counted in
//! [`EnvReadReport::clamped`]; the cap counts 12 bytes per pixel. KTX2
//! output: cubemaps (six faces, all mips) and 2D images in
//! `R16G16B16A16_SFLOAT`, `B10G11R11_UFLOAT_PACK32`,
//! `E5B9G9R9_UFLOAT_PACK32`, `R16G16_SFLOAT` ([`Ktx2Format`]) and, through a
//! [`BlockCodec`] (the encoders live in `mobivis-bake`), `BC6H_UFLOAT_BLOCK`
//! cubemaps; with a basic DFD and no supercompression; packing in [`pack_rgb9e5`],
//! [`pack_rg11b10`], [`pack_f16`].
//!
//! DICOM pixel codecs are third-party code; a panic inside one on hostile
//! data is caught and reported as an error naming the file (this needs
//! `panic = "unwind"`, the default). The same holds for the OpenEXR
//! decoder.
//!
//! ## Meshes
//!
//! [`read_mesh`] (and [`read_mesh_with_report`]) picks the reader from the
//! extension (a trailing `.gz` ignored) or the first bytes
//! ([`MeshFormat::detect`]) and returns a [`mobivis_data::Scene`] in world
//! space, with unit normals on every mesh (generated, area-weighted, when
//! the file has none; zero or non-finite ones replaced), tangents generated
//! where a normal map needs them, indices validated and bounds in the
//! [`MeshReport`]. [`MeshOptions::max_bytes`] caps the file (inflated),
//! external buffers and images, decoded textures and the output together.
//! Texture coordinates follow glTF (origin top-left): OBJ, PLY and OFF `v`
//! / `t` are flipped. Files a model names (glTF buffers and images, MTL
//! libraries, textures) must be relative paths inside the model's folder:
//! absolute paths, `..`, URL schemes and links leading out are refused.
//!
//! | format | reads | does not read (clear error or counted warning) |
//! |---|---|---|
//! | glTF 2.0 `.gltf` / `.glb` | external files and base64 `data:` URIs; positions, normals, tangents, TEXCOORD_0/1, COLOR_0 in every component type (normalised integers, `KHR_mesh_quantization`), sparse accessors; u8/u16/u32 or no indices; triangle lists, strips and fans; the default scene's node tree (matrix or TRS, mirroring transforms flip the winding), every instance flattened; metallic-roughness materials with base colour, metallic-roughness, normal, occlusion and emissive textures (PNG, JPEG), wrap modes, alpha mode, `KHR_materials_emissive_strength` | points and lines (skipped, counted), other required extensions (Draco, Basis, WebP, …), `KHR_texture_transform`, sampler filters, skins and morph targets (ignored: the base mesh is read), cameras and lights |
//! | OBJ + MTL `.obj` | via `tobj`: polygons (fans), `v`/`vt`/`vn` with negative indices, `usemtl` groups, `Kd`, `d`, `Ke`, `Ns` (roughness √(2/(Ns+2))) or `Pr`/`Pm`, `map_Kd`, `map_Bump`/`bump`/`norm`, `map_Ke` | points and lines (skipped); a missing MTL or texture is a warning |
//! | PLY `.ply` / `.ply.gz` | ASCII, binary little / big endian, all scalar types; `x y z`, `nx ny nz`, `u v` / `s t` / `texture_u texture_v`, `red green blue [alpha]`; `vertex_indices` lists as fans; other elements read past | `tristrips`, several meshes |
//! | OFF `.off` | `OFF`, `NOFF`, `COFF`, `STOFF` and combinations, counts on the keyword line, `#` comments; polygons as fans | 4D and `nOFF`, binary OFF |
//! | Bézier `.bez` | Geomview `BBP` / `BEZ33` / `BEZ333` bicubic patches, tessellated at [`MeshOptions::teapot_subdivisions`] with normals ∂S/∂v × ∂S/∂u ([`tessellate_bezier_patches`], [`bezier_subdivisions_for`]) | rational (`BEZ334`), coloured (`CBEZ`) and other degrees |
//!
//! `tobj`, the image decoders and the `gltf` JSON parser run under
//! `catch_unwind`, like the DICOM and EXR decoders.
//!
//! ## The real datasets
//!
//! [`data_root`] finds them by one rule for the binary, the benches and the
//! tests (`$MOBIVIS_DATA`, else the nearest `shared/data` above the working
//! directory); [`test_data`] is its form for test suites.

mod capture;
mod datasets;
mod dicom;
mod dicom_rle;
mod dicom_walk;
mod env_image;
mod environment;
mod error;
mod exr_read;
mod ktx2_read;
mod ktx2_write;
mod mesh;
mod metaimage;
mod mvol;
mod nifti;
mod nrrd;
mod png;
mod raw;
mod rgbe;
mod samples;
mod source;
mod vti;
mod vtk;
mod xml;

use std::path::{Path, PathBuf};
use std::str::FromStr;

pub use capture::{
    CaptureManifest, LdrImage, MAX_FRAMES, ManifestFrame, encode_png_rgb, read_capture_manifest,
    write_capture_manifest, write_exr_rgb,
};
pub use datasets::{DataRoot, DataRootMissing, DataSource, data_root, data_root_from, test_data};
pub use env_image::{EnvFormat, EnvReadReport, F16_MAX, read_env_image, read_env_image_with_report};
pub use environment::{EnvLayout, EnvSource, read_environment, read_environment_with_report};
pub use error::IoError;
pub use ktx2_read::{read_ktx2_cubemap, read_ktx2_cubemap_rgba, read_ktx2_cubemap_with, read_ktx2_rg16f};
pub use ktx2_write::{
    BlockCodec, Ktx2Format, Texels2d, write_ktx2_2d, write_ktx2_cubemap, write_ktx2_cubemap_rgba,
    write_ktx2_cubemap_with,
};
pub use mesh::{
    BezierPatch, MeshFormat, MeshOptions, MeshReport, bezier_subdivisions_for, evaluate_bezier_patch,
    read_bezier_patches, read_mesh, read_mesh_with_report, read_mesh_y_up, tessellate_bezier_patches, write_glb,
};
pub use mobivis_data::Volume;
pub use mobivis_data::texel::{RGB9E5_MAX, pack_f16, pack_rg11b10, pack_rgb9e5, unpack_rg11b10, unpack_rgb9e5};
pub use mvol::{MVOL_FORMAT, MVOL_VERSION, MvolSource, is_mvol, read_mvol, vk_format, write_mvol};
pub use png::{atomic_write, write_nrrd_f32, write_png};
pub use source::with_memory_files;

/// How to read a volume or an environment map.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// Memory cap for voxel data in bytes: a file whose voxels would need
    /// more is rejected with [`IoError::TooLarge`] before anything large is
    /// allocated. Environment images count 12 bytes (RGB `f32`) per pixel,
    /// the six files of a cube together. Default 4 GiB.
    pub max_bytes: u64,
    /// Layout of a headerless raw file. Required for `.raw` files; when set,
    /// any file is read as raw, whatever its extension.
    pub raw: Option<RawParams>,
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self { max_bytes: 4 << 30, raw: None }
    }
}

/// Layout of a headerless raw volume (x fastest, then y, then z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawParams {
    /// Voxels along x, y, z.
    pub dims: [u32; 3],
    /// Sample type.
    pub voxel: RawType,
    /// Voxel spacing (mm).
    pub spacing: [f32; 3],
    /// Bytes to skip at the start of the file.
    pub offset: u64,
    /// Samples are big-endian (default little).
    pub big_endian: bool,
}

/// Sample type of a raw file; parses from `u8`, `i8`, `u16`, `i16`, `f32`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RawType {
    /// Unsigned 8-bit.
    U8,
    /// Signed 8-bit (read as i16).
    I8,
    /// Unsigned 16-bit.
    U16,
    /// Signed 16-bit.
    I16,
    /// 32-bit float.
    F32,
}

impl FromStr for RawType {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "u8" | "uint8" => Ok(RawType::U8),
            "i8" | "int8" => Ok(RawType::I8),
            "u16" | "uint16" => Ok(RawType::U16),
            "i16" | "int16" => Ok(RawType::I16),
            "f32" | "float32" | "float" => Ok(RawType::F32),
            _ => Err(format!("unknown raw voxel type '{s}' (expected u8, i8, u16, i16 or f32)")),
        }
    }
}

/// The volume formats [`read_volume`] knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// NRRD, attached (`.nrrd`) or detached (`.nhdr`) header.
    Nrrd,
    /// NIfTI-1 / NIfTI-2, `.nii` or `.nii.gz`.
    Nifti,
    /// MetaImage, `.mhd` (+ data file) or `.mha`.
    MetaImage,
    /// Headerless raw samples described by [`RawParams`].
    Raw,
    /// A folder of DICOM files (or one DICOM file).
    DicomSeries,
    /// Legacy VTK `STRUCTURED_POINTS` (`.vtk`).
    VtkLegacy,
    /// VTK XML ImageData (`.vti`).
    Vti,
}

impl Format {
    /// Guesses the format of `path`: a folder is a DICOM series; then the
    /// extension; then the first bytes of the file. `None` when nothing
    /// matches (or the file cannot be read).
    pub fn detect(path: &Path) -> Option<Format> {
        if source::is_dir(path) {
            return Some(Format::DicomSeries);
        }
        let name = path.file_name()?.to_string_lossy().to_ascii_lowercase();
        let by_ext = [
            (".nrrd", Format::Nrrd),
            (".nhdr", Format::Nrrd),
            (".nii", Format::Nifti),
            (".nii.gz", Format::Nifti),
            (".mhd", Format::MetaImage),
            (".mha", Format::MetaImage),
            (".raw", Format::Raw),
            (".dcm", Format::DicomSeries),
            (".dicom", Format::DicomSeries),
            (".vtk", Format::VtkLegacy),
            (".vti", Format::Vti),
        ];
        if let Some(&(_, f)) = by_ext.iter().find(|(ext, _)| name.ends_with(ext)) {
            return Some(f);
        }
        let head = source::read_prefix(path, 1024).ok()?;
        sniff(&head)
    }

    /// Human-readable name for messages.
    pub fn name(self) -> &'static str {
        match self {
            Format::Nrrd => "NRRD",
            Format::Nifti => "NIfTI",
            Format::MetaImage => "MetaImage",
            Format::Raw => "raw",
            Format::DicomSeries => "DICOM",
            Format::VtkLegacy => "legacy VTK",
            Format::Vti => "VTK ImageData",
        }
    }
}

/// Format from the first bytes of a file.
fn sniff(head: &[u8]) -> Option<Format> {
    let text = String::from_utf8_lossy(&head[..head.len().min(512)]);
    if head.starts_with(b"NRRD000") {
        Some(Format::Nrrd)
    } else if head.len() >= 132 && &head[128..132] == b"DICM" {
        Some(Format::DicomSeries)
    } else if text.starts_with("# vtk DataFile") {
        Some(Format::VtkLegacy)
    } else if text.contains("<VTKFile") && text.contains("ImageData") {
        Some(Format::Vti)
    } else if nifti::sniff(head) || nifti::sniff_gz(head) {
        Some(Format::Nifti)
    } else if ["ObjectType", "NDims", "DimSize"].iter().any(|k| text.trim_start().starts_with(k)) {
        Some(Format::MetaImage)
    } else {
        None
    }
}

/// Reads the volume at `path`: a file of any [`Format`], or a folder of
/// DICOM files. With `opts.raw` set the file is read as raw samples.
pub fn read_volume(path: &Path, opts: &ReadOptions) -> Result<Volume, IoError> {
    if let Some(raw) = &opts.raw {
        return raw::read(path, raw, opts);
    }
    if !source::exists(path) {
        return Err(IoError::not_found(path, "file not found"));
    }
    match Format::detect(path) {
        Some(Format::Nrrd) => nrrd::read(path, opts),
        Some(Format::Nifti) => nifti::read(path, opts),
        Some(Format::MetaImage) => metaimage::read(path, opts),
        Some(Format::DicomSeries) if source::is_dir(path) => dicom::read_series(path, opts),
        Some(Format::DicomSeries) => dicom::read_file(path, opts),
        Some(Format::VtkLegacy) => vtk::read(path, opts),
        Some(Format::Vti) => vti::read(path, opts),
        Some(Format::Raw) => Err(IoError::invalid_argument(
            path,
            "a raw file needs its layout (dimensions, voxel type, spacing) in ReadOptions::raw",
        )),
        None => Err(IoError::unsupported(
            path,
            "unknown volume format (expected .nrrd/.nhdr, .nii(.gz), .mhd/.mha, .dcm or a DICOM folder, .vtk, .vti, or raw with its layout)",
        )),
    }
}

/// The files beside the volume file `path` that its header names — a
/// detached NRRD header's data file, a MetaImage header's `ElementDataFile`
/// — read from the header's bytes `head` (as written in it: relative to the
/// header's folder); empty for self-contained files. What a page fetches
/// beside a header before [`read_volume_files`].
pub fn companion_files(path: &Path, head: &[u8]) -> Result<Vec<String>, IoError> {
    let name = path.to_string_lossy().to_ascii_lowercase();
    let one = |f: Option<String>| f.into_iter().collect();
    if name.ends_with(".nhdr") || (name.ends_with(".nrrd") && head.starts_with(b"NRRD")) {
        nrrd::data_file(path, head).map(one)
    } else if name.ends_with(".mhd") || name.ends_with(".mha") {
        metaimage::data_file(path, head).map(one)
    } else {
        Ok(vec![])
    }
}

/// The files the volume at `path` is made of — a header and its data
/// file, a DICOM folder's files, a baked volume's `manifest.json` and
/// `texels.ktx2`, else the file itself — as paths beside or under `path`:
/// what a server hands a page that renders the dataset itself.
pub fn volume_files(path: &Path) -> Result<Vec<PathBuf>, IoError> {
    if is_mvol(path) {
        let dir = if path.file_name().is_some_and(|n| n == "manifest.json") {
            path.parent().unwrap_or(Path::new(".")).to_path_buf()
        } else {
            path.to_path_buf()
        };
        return Ok(vec![dir.join("manifest.json"), dir.join("texels.ktx2")]);
    }
    if source::is_dir(path) {
        let mut files = source::list_files(path)?;
        files.retain(|f| {
            let n = f.file_name().unwrap_or_default().to_string_lossy();
            !n.starts_with('.') && !n.eq_ignore_ascii_case("DICOMDIR")
        });
        return Ok(files);
    }
    let head = source::read_prefix(path, 64 << 10)?;
    let mut files = vec![path.to_path_buf()];
    for c in companion_files(path, &head)? {
        files.push(source::beside(path, &c));
    }
    Ok(files)
}

/// A volume read from files held in memory ([`read_volume_files`]).
#[derive(Debug)]
pub enum VolumeFiles {
    /// A volume file (or header and data file, or DICOM series).
    Volume(Volume),
    /// A baked volume (`manifest.json` and `texels.ktx2`).
    Baked(Box<mobivis_data::gpu_volume::VolumeAsset>, MvolSource),
}

/// Reads a volume from `files` — (name, bytes) pairs a page fetched or the
/// user dropped; a browser has no file system — with the readers of
/// [`read_volume`] and [`read_mvol`]: a baked volume where a
/// `manifest.json` is among them (its `texels.ktx2` beside it), else a
/// header (`.nhdr`, `.mhd`) with the data file it names, else one volume
/// file, else the files as one DICOM folder. Names are relative paths
/// (`..` and absolute names are refused). Returns the name of what was
/// read and the volume.
pub fn read_volume_files(files: Vec<(String, Vec<u8>)>, opts: &ReadOptions) -> Result<(String, VolumeFiles), IoError> {
    if files.is_empty() {
        return Err(IoError::invalid_argument(Path::new("(no file)"), "no files to read"));
    }
    let mut named = Vec::with_capacity(files.len());
    for (name, bytes) in files {
        let p = PathBuf::from(name.trim_start_matches("./"));
        let escapes = p.components().any(|c| !matches!(c, std::path::Component::Normal(_)));
        if name.is_empty() || escapes {
            return Err(IoError::invalid_argument(&p, "file names must be relative paths without '..'"));
        }
        named.push((p, bytes));
    }
    let lower = |p: &Path| p.to_string_lossy().to_ascii_lowercase();
    let pick =
        |ends: &[&str]| named.iter().map(|(p, _)| p.clone()).find(|p| ends.iter().any(|e| lower(p).ends_with(e)));
    let manifest = pick(&["manifest.json"]);
    let header = pick(&[".nhdr", ".mhd"]);
    let single = (named.len() == 1).then(|| named[0].0.clone());
    // Several files and no header: one DICOM series, in a folder of its own.
    let (named, main) = match (manifest, header, single) {
        (Some(m), _, _) => (named, m),
        (None, Some(h), _) | (None, None, Some(h)) => (named, h),
        (None, None, None) => {
            let dir = PathBuf::from("series");
            let moved = named.into_iter().map(|(p, b)| (dir.join(p.file_name().unwrap_or_default()), b)).collect();
            (moved, dir)
        }
    };
    let name = main
        .parent()
        .filter(|_| main.file_name().is_some_and(|n| n == "manifest.json"))
        .unwrap_or(&main)
        .to_string_lossy()
        .into_owned();
    source::with_memory_files(named, || {
        if main.file_name().is_some_and(|n| n == "manifest.json") {
            let (asset, src) = read_mvol(&main)?;
            Ok((name.clone(), VolumeFiles::Baked(Box::new(asset), src)))
        } else {
            read_volume(&main, opts).map(|v| (name.clone(), VolumeFiles::Volume(v)))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_type_parses() {
        assert_eq!("u8".parse::<RawType>(), Ok(RawType::U8));
        assert_eq!("I16".parse::<RawType>(), Ok(RawType::I16));
        assert_eq!("f32".parse::<RawType>(), Ok(RawType::F32));
        assert!("f64".parse::<RawType>().is_err());
    }

    #[test]
    fn sniffs_magic_bytes() {
        assert_eq!(sniff(b"NRRD0004\ntype: int8\n"), Some(Format::Nrrd));
        assert_eq!(sniff(b"# vtk DataFile Version 3.0\n"), Some(Format::VtkLegacy));
        assert_eq!(sniff(b"<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\">"), Some(Format::Vti));
        assert_eq!(sniff(b"ObjectType = Image\nNDims = 3\n"), Some(Format::MetaImage));
        let mut dcm = vec![0u8; 132];
        dcm[128..].copy_from_slice(b"DICM");
        assert_eq!(sniff(&dcm), Some(Format::DicomSeries));
        let mut nii = vec![0u8; 348];
        nii[..4].copy_from_slice(&348i32.to_le_bytes());
        nii[344..348].copy_from_slice(b"n+1\0");
        assert_eq!(sniff(&nii), Some(Format::Nifti));
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        std::io::Write::write_all(&mut gz, &nii).unwrap();
        assert_eq!(sniff(&gz.finish().unwrap()), Some(Format::Nifti));
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        std::io::Write::write_all(&mut gz, b"not a header").unwrap();
        assert_eq!(sniff(&gz.finish().unwrap()), None);
        assert_eq!(sniff(b"hello"), None);
    }
}
