//! DICOM: a folder is a series, one file is a one-slice volume (or a
//! multi-frame volume). Parsing is `dicom-object`, after a length walk of
//! our own ([`crate::dicom_walk`]); deflated data sets are inflated here
//! with a limit (the cap + 64 MiB for headers) and rewritten as explicit VR
//! little endian first. Pixel data is decoded by `dicom-pixeldata`
//! (uncompressed, JPEG baseline / extended / lossless), except RLE
//! Lossless, decoded by [`crate::dicom_rle`].
//!
//! A folder: every regular file is read except hidden files and `DICOMDIR`;
//! files without the `DICM` preamble are skipped, a file with it that fails
//! to parse is an error naming that file. Files are grouped by
//! SeriesInstanceUID and the series with the most slices is read. Slices
//! are sorted by the projection of ImagePositionPatient on the slice normal
//! (row × column direction of ImageOrientationPatient) and the z spacing
//! is the median distance between consecutive positions; without
//! positions, slices are sorted by InstanceNumber and spaced by
//! SpacingBetweenSlices, else SliceThickness, else 1. Pixel spacing:
//! PixelSpacing = (between rows = y, between columns = x). The world
//! transform comes from orientation and position (DICOM is LPS).
//! Rescale slope / intercept (per slice) is applied; see the crate docs for
//! the resulting voxel type.
//!
//! Not supported (clear error naming the file): SamplesPerPixel ≠ 1,
//! photometric interpretations other than MONOCHROME1/2, BitsAllocated
//! other than 8/16/32, multi-frame files inside a series, transfer syntaxes
//! without a native codec (JPEG-LS, JPEG 2000, HTJ2K, JPEG XL, video).

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use dicom_dictionary_std::tags;
use dicom_object::{DefaultDicomObject, OpenFileOptions, Tag, file::ReadPreamble};
use dicom_pixeldata::PixelDecoder;
use glam::DVec3;
use mobivis_data::Volume;

use crate::ReadOptions;
use crate::dicom_rle;
use crate::dicom_walk::{DEFLATED, walk};
use crate::error::{IoError, group, quote};
use crate::samples::{Endian, Layout, Rescale, SampleType, decode};
use crate::source::{affine, file_len, finish, open, owned, read_growing};

/// RLE Lossless, decoded by [`crate::dicom_rle`].
const RLE_LOSSLESS: &str = "1.2.840.10008.1.2.5";

/// Transfer syntaxes the enabled codecs decode.
const SUPPORTED: [&str; 10] = [
    "1.2.840.10008.1.2",
    "1.2.840.10008.1.2.1",
    "1.2.840.10008.1.2.1.99",
    "1.2.840.10008.1.2.2",
    "1.2.840.10008.1.2.1.98",
    "1.2.840.10008.1.2.4.50",
    "1.2.840.10008.1.2.4.51",
    "1.2.840.10008.1.2.4.57",
    "1.2.840.10008.1.2.4.70",
    "1.2.840.10008.1.2.5",
];

fn syntax_name(uid: &str) -> &'static str {
    match uid.strip_prefix("1.2.840.10008.1.2.4.").unwrap_or("") {
        "80" => "JPEG-LS Lossless",
        "81" => "JPEG-LS Near-Lossless",
        "90" => "JPEG 2000 Lossless",
        "91" => "JPEG 2000",
        "92" | "93" => "JPEG 2000 Part 2",
        "201" | "202" | "203" => "HTJ2K",
        "110" | "111" | "112" => "JPEG XL",
        s if s.starts_with("10") => "MPEG video",
        _ => "unknown",
    }
}

/// One file's header and pixels.
struct Slice {
    file: PathBuf,
    series: String,
    rows: u32,
    cols: u32,
    frames: u32,
    ty: SampleType,
    rescale: Rescale,
    pixel_spacing: Option<[f64; 2]>,
    position: Option<DVec3>,
    orientation: Option<[DVec3; 2]>,
    z_spacing: Option<f64>,
    instance: Option<i64>,
    pixels: Vec<u8>,
}

impl Slice {
    fn normal(&self) -> Option<DVec3> {
        self.orientation.map(|[r, c]| r.cross(c).normalize_or_zero()).filter(|n| n.length() > 0.5)
    }
}

fn get_f64s(obj: &DefaultDicomObject, tag: Tag) -> Option<Vec<f64>> {
    let v = obj.element_opt(tag).ok()??.to_multi_float64().ok()?;
    v.iter().all(|x| x.is_finite()).then_some(v)
}

fn get_u32(obj: &DefaultDicomObject, tag: Tag) -> Option<u32> {
    obj.element_opt(tag).ok()??.to_int::<u32>().ok()
}

/// Reads and decodes one DICOM file. `budget`: bytes of pixels still
/// allowed by the memory cap.
fn load(path: &Path, budget: u64) -> Result<Slice, IoError> {
    let file = open(path)?;
    let len = file_len(path, &file)?;
    let limit = budget.saturating_add(64 << 20);
    if len > limit {
        return Err(IoError::too_large(path, "the DICOM file", len.into(), limit));
    }
    let mut bytes = Vec::with_capacity(len as usize);
    file.take(limit).read_to_end(&mut bytes).map_err(|e| IoError::os(path, "read", e))?;
    let mut w = walk(&bytes).map_err(|m| IoError::malformed(path, m))?;
    if w.transfer_syntax == DEFLATED {
        // Inflate here, with a limit, and walk the plain data set.
        let cap = usize::try_from(limit).unwrap_or(usize::MAX);
        let mut z = flate2::read::DeflateDecoder::new(&bytes[w.dataset..]);
        let inflated = read_growing(&mut z, cap.saturating_add(1))
            .map_err(|e| IoError::malformed(path, format!("corrupt deflated data set ({e})")))?;
        if inflated.len() > cap {
            return Err(IoError::too_large(path, "the inflated data set", inflated.len() as u128, limit));
        }
        bytes = w.rebuild(&bytes, &inflated);
        w = walk(&bytes).map_err(|m| IoError::malformed(path, m))?;
    }
    if !SUPPORTED.contains(&w.transfer_syntax.as_str()) {
        return Err(IoError::unsupported(
            path,
            format!("transfer syntax {} ({})", w.transfer_syntax, syntax_name(&w.transfer_syntax)),
        ));
    }
    if !w.has_pixels {
        return Err(IoError::malformed(path, "no Pixel Data element"));
    }
    let obj = OpenFileOptions::new()
        .read_preamble(ReadPreamble::Never)
        .read_to(tags::PIXEL_DATA)
        .from_reader(&bytes[128..w.end])
        .map_err(|e| IoError::malformed(path, format!("cannot parse DICOM ({e})")))?;

    let need = |tag: Tag, name: &str| {
        get_u32(&obj, tag).ok_or_else(|| IoError::malformed(path, format!("missing or bad {name}")))
    };
    let (rows, cols) = (need(tags::ROWS, "Rows")?, need(tags::COLUMNS, "Columns")?);
    let bits = need(tags::BITS_ALLOCATED, "BitsAllocated")?;
    let stored = get_u32(&obj, tags::BITS_STORED).unwrap_or(bits);
    let signed = get_u32(&obj, tags::PIXEL_REPRESENTATION).unwrap_or(0) == 1;
    let spp = get_u32(&obj, tags::SAMPLES_PER_PIXEL).unwrap_or(1);
    let frames = get_u32(&obj, tags::NUMBER_OF_FRAMES).unwrap_or(1).max(1);
    if spp != 1 {
        return Err(IoError::unsupported(path, format!("SamplesPerPixel = {spp} (only grayscale)")));
    }
    let pi = obj
        .element_opt(tags::PHOTOMETRIC_INTERPRETATION)
        .ok()
        .flatten()
        .and_then(|e| e.to_str().ok())
        .map(|s| s.trim().to_string());
    if let Some(pi) = pi.as_deref().filter(|p| !matches!(*p, "MONOCHROME1" | "MONOCHROME2")) {
        return Err(IoError::unsupported(
            path,
            format!("PhotometricInterpretation {} (only MONOCHROME1/2)", quote(pi)),
        ));
    }
    let ty = match (bits, signed) {
        (8, false) => SampleType::U8,
        (8, true) => SampleType::I8,
        (16, false) => SampleType::U16,
        (16, true) => SampleType::I16,
        (32, false) => SampleType::U32,
        (32, true) => SampleType::I32,
        _ => return Err(IoError::unsupported(path, format!("BitsAllocated = {bits} (only 8, 16, 32)"))),
    };
    let layout = Layout::new(path, [cols.into(), rows.into(), frames.into()], ty, budget)?;
    let short = |got: usize| {
        IoError::truncated(
            path,
            format!("pixel data is {} bytes but Rows × Columns × frames needs {}", group(got as u128), layout.needs()),
        )
    };
    let mut pixels = if w.transfer_syntax == RLE_LOSSLESS {
        if w.fragments.len() != frames as usize {
            return Err(IoError::malformed(
                path,
                format!("RLE pixel data has {} fragments for {frames} frames", w.fragments.len()),
            ));
        }
        let (n, bps) = (rows as usize * cols as usize, ty.size());
        let mut out = vec![0u8; layout.nbytes];
        for (f, (&(a, b), dst)) in w.fragments.iter().zip(out.chunks_mut(n * bps)).enumerate() {
            dicom_rle::decode_frame(&bytes[a..b], n, bps, dst)
                .map_err(|m| IoError::malformed(path, format!("RLE frame {f}: {m}")))?;
        }
        out
    } else {
        // The codecs are third-party code: a panic inside one on hostile
        // data becomes an error naming the file (with panic = "unwind").
        let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            obj.decode_pixel_data().map(|d| {
                let data = d.data();
                if data.len() < layout.nbytes { Err(data.len()) } else { Ok(data[..layout.nbytes].to_vec()) }
            })
        }));
        match decoded {
            Ok(Ok(Ok(px))) => px,
            Ok(Ok(Err(got))) => return Err(short(got)),
            Ok(Err(e)) => return Err(IoError::malformed(path, format!("cannot decode pixel data ({e})"))),
            Err(_) => return Err(IoError::malformed(path, "the pixel data codec failed on this data (it panicked)")),
        }
    };
    drop(bytes);
    if stored < bits && stored > 0 {
        mask_bits(&mut pixels, ty, stored);
    }
    let slope =
        get_f64s(&obj, tags::RESCALE_SLOPE).and_then(|v| v.first().copied()).filter(|s| *s != 0.0).unwrap_or(1.0);
    let inter = get_f64s(&obj, tags::RESCALE_INTERCEPT).and_then(|v| v.first().copied()).unwrap_or(0.0);
    let vec3 = |v: &[f64]| DVec3::new(v[0], v[1], v[2]);
    let z = get_f64s(&obj, tags::SPACING_BETWEEN_SLICES)
        .or_else(|| get_f64s(&obj, tags::SLICE_THICKNESS))
        .and_then(|v| v.first().map(|x| x.abs()))
        .filter(|x| *x > 0.0);
    Ok(Slice {
        file: path.to_path_buf(),
        series: obj
            .element_opt(tags::SERIES_INSTANCE_UID)
            .ok()
            .flatten()
            .and_then(|e| e.to_str().ok())
            .map(|s| s.trim_end_matches('\0').trim().to_string())
            .unwrap_or_default(),
        rows,
        cols,
        frames,
        ty,
        rescale: Rescale { slope, inter },
        pixel_spacing: get_f64s(&obj, tags::PIXEL_SPACING)
            .filter(|v| v.len() >= 2 && v[0] > 0.0 && v[1] > 0.0)
            .map(|v| [v[0], v[1]]),
        position: get_f64s(&obj, tags::IMAGE_POSITION_PATIENT).filter(|v| v.len() >= 3).map(|v| vec3(&v)),
        orientation: get_f64s(&obj, tags::IMAGE_ORIENTATION_PATIENT)
            .filter(|v| v.len() >= 6)
            .map(|v| [vec3(&v[..3]), vec3(&v[3..6])]),
        z_spacing: z,
        instance: obj.element_opt(tags::INSTANCE_NUMBER).ok().flatten().and_then(|e| e.to_int::<i64>().ok()),
        pixels,
    })
}

/// Keeps the low `stored` bits of each sample (native byte order),
/// sign-extending signed ones: the bits above may hold overlays.
fn mask_bits(px: &mut [u8], ty: SampleType, stored: u32) {
    let signed = matches!(ty, SampleType::I8 | SampleType::I16 | SampleType::I32);
    let shift = 64 - stored;
    let fix = |v: u64| if signed { (((v << shift) as i64) >> shift) as u64 } else { (v << shift) >> shift };
    match ty.size() {
        1 => px.iter_mut().for_each(|b| *b = fix(u64::from(*b)) as u8),
        2 => px.chunks_exact_mut(2).for_each(|s| {
            let v = fix(u64::from(u16::from_ne_bytes([s[0], s[1]])));
            s.copy_from_slice(&(v as u16).to_ne_bytes());
        }),
        _ => px.chunks_exact_mut(4).for_each(|s| {
            let v = fix(u64::from(u32::from_ne_bytes([s[0], s[1], s[2], s[3]])));
            s.copy_from_slice(&(v as u32).to_ne_bytes());
        }),
    }
}

/// Reads one DICOM file.
pub(crate) fn read_file(path: &Path, opts: &ReadOptions) -> Result<Volume, IoError> {
    let s = load(path, opts.max_bytes)?;
    assemble(path, vec![s], opts)
}

/// Reads the largest series in a folder.
pub(crate) fn read_series(dir: &Path, opts: &ReadOptions) -> Result<Volume, IoError> {
    let mut files: Vec<PathBuf> = crate::source::list_files(dir)?;
    files.retain(|f| {
        let name = f.file_name().unwrap_or_default().to_string_lossy();
        !name.starts_with('.') && !name.eq_ignore_ascii_case("DICOMDIR")
    });
    let mut slices = Vec::new();
    let mut used = 0u64;
    for f in files {
        let mut head = [0u8; 132];
        let n = open(&f)?.read(&mut head).map_err(|e| IoError::os(&f, "read", e))?;
        if n < 132 || &head[128..132] != b"DICM" {
            continue;
        }
        let s = load(&f, opts.max_bytes.saturating_sub(used)).map_err(|e| match e {
            IoError::TooLarge { needed, .. } => IoError::too_large(
                dir,
                format!(
                    "the series (the files read so far and {})",
                    f.file_name().unwrap_or_default().to_string_lossy()
                ),
                needed.saturating_add(used.into()),
                opts.max_bytes,
            ),
            e => e,
        })?;
        used += s.pixels.len() as u64;
        slices.push(s);
    }
    if slices.is_empty() {
        return Err(IoError::malformed(dir, "no DICOM files (with a DICM preamble) in this folder"));
    }
    let mut by_series: BTreeMap<String, Vec<Slice>> = BTreeMap::new();
    for s in slices {
        by_series.entry(s.series.clone()).or_default().push(s);
    }
    let best = by_series.values().map(Vec::len).max().unwrap_or(0);
    let key = by_series.iter().find(|(_, v)| v.len() == best).map(|(k, _)| k.clone()).unwrap_or_default();
    let chosen = by_series.remove(&key).unwrap_or_default();
    assemble(dir, chosen, opts)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Stacks sorted slices into a volume.
fn assemble(path: &Path, mut slices: Vec<Slice>, opts: &ReadOptions) -> Result<Volume, IoError> {
    let Some(first) = slices.first() else {
        return Err(IoError::malformed(path, "no slices"));
    };
    let (rows, cols, ty) = (first.rows, first.cols, first.ty);
    let first_file = first.file.clone();
    for s in &slices {
        if (s.rows, s.cols, s.ty) != (rows, cols, ty) {
            return Err(IoError::malformed(
                &s.file,
                format!(
                    "{}×{} {} pixels differ from the {}×{} {} of {}",
                    s.cols,
                    s.rows,
                    s.ty.name(),
                    cols,
                    rows,
                    ty.name(),
                    first_file.display()
                ),
            ));
        }
        if s.frames > 1 && slices.len() > 1 {
            return Err(IoError::unsupported(
                &s.file,
                format!("a multi-frame file ({} frames) inside a series", s.frames),
            ));
        }
    }
    let normal = first.normal();
    let positioned = normal.is_some() && slices.iter().all(|s| s.position.is_some() && s.normal().is_some());
    let mut dz = first.z_spacing.unwrap_or(1.0);
    if positioned {
        let n = normal.unwrap_or(DVec3::Z);
        if let Some(s) = slices.iter().find(|s| s.normal().is_some_and(|m| m.dot(n) < 0.999)) {
            return Err(IoError::malformed(
                &s.file,
                format!("slice orientation differs from that of {}", first_file.display()),
            ));
        }
        let d = |s: &Slice| s.position.unwrap_or_default().dot(n);
        slices.sort_by(|a, b| d(a).total_cmp(&d(b)).then(a.instance.cmp(&b.instance)));
        if slices.len() > 1 {
            let mut gaps: Vec<f64> = slices.windows(2).map(|w| d(&w[1]) - d(&w[0])).collect();
            if let Some(i) = gaps.iter().position(|g| *g < 1e-4) {
                return Err(IoError::malformed(
                    &slices[i + 1].file,
                    format!(
                        "slice at the same position as {} (duplicate or a second acquisition)",
                        slices[i].file.display()
                    ),
                ));
            }
            dz = median(&mut gaps);
        }
    } else {
        slices.sort_by(|a, b| a.instance.cmp(&b.instance).then(a.file.cmp(&b.file)));
    }
    let nz: u64 = slices.iter().map(|s| u64::from(s.frames)).sum();
    let layout = Layout::new(path, [cols.into(), rows.into(), nz.into()], ty, opts.max_bytes)?;
    let rescale: Vec<Rescale> = slices.iter().map(|s| s.rescale).collect();
    let first = &slices[0];
    let [row_sp, col_sp] = first.pixel_spacing.unwrap_or([1.0, 1.0]);
    let world = match (first.orientation, first.position) {
        (Some([r, c]), Some(p)) if first.normal().is_some() => {
            let n = r.cross(c).normalize();
            Some(affine([r.normalize() * col_sp, c.normalize() * row_sp, n * dz], p))
        }
        _ => None,
    };
    let mut pixels = Vec::with_capacity(layout.nbytes);
    for s in slices {
        pixels.extend_from_slice(&s.pixels);
    }
    let data = decode(owned(pixels), &layout, Endian::NATIVE, &rescale);
    finish(path, &layout, data, [col_sp, row_sp, dz], world)
}
