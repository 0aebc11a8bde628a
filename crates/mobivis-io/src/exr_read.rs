//! OpenEXR reader on top of the `exr` crate (every compression, DWAA/DWAB
//! included). The header is read first and the data window checked against
//! the memory cap; the pixel store then grows with the blocks actually
//! decoded, so a file that claims a big image but ends early never gets
//! the claim allocated. `exr` is third-party code: a panic inside it on
//! hostile data becomes an error naming the file.

use std::io::{BufReader, ErrorKind};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use exr::meta::MetaData;
use exr::meta::header::Header;
use exr::prelude::{ReadChannels, ReadLayers, ReadSpecificChannel, Vec2};
use mobivis_data::HdrImage;

use crate::ReadOptions;
use crate::env_image::check_cap;
use crate::error::IoError;
use crate::source::open;

/// Which channels make the RGB pixels.
#[derive(Clone, Copy, PartialEq)]
enum Channels {
    Rgb,
    Grey,
}

fn has(h: &Header, name: &str) -> bool {
    h.channels.list.iter().any(|c| c.name.eq(name))
}

/// An `exr` error as one of ours.
fn convert(path: &Path, e: exr::error::Error) -> IoError {
    match e {
        exr::error::Error::NotSupported(m) => IoError::unsupported(path, format!("OpenEXR: {m}")),
        exr::error::Error::Io(e) => match e.kind() {
            ErrorKind::UnexpectedEof => IoError::truncated(path, "OpenEXR file ends early"),
            // A seek to an offset taken from the file (EINVAL) is the file's fault.
            ErrorKind::InvalidInput | ErrorKind::InvalidData => {
                IoError::malformed(path, format!("not a valid OpenEXR file ({e})"))
            }
            _ => IoError::os(path, "read", e),
        },
        other => IoError::malformed(path, format!("not a valid OpenEXR file ({other})")),
    }
}

/// Runs `f`, turning a panic of the `exr` crate into an error.
fn guarded<T>(path: &Path, f: impl FnOnce() -> exr::error::Result<T>) -> Result<T, IoError> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r.map_err(|e| convert(path, e)),
        Err(_) => Err(IoError::malformed(path, "the OpenEXR decoder failed on this data (it panicked)")),
    }
}

/// Pixels in row-major order, grown as blocks arrive.
struct Store {
    width: usize,
    total: usize,
    px: Vec<[f32; 3]>,
}

impl Store {
    fn set(&mut self, pos: Vec2<usize>, rgb: [f32; 3]) {
        let i = pos.y() * self.width + pos.x();
        if i >= self.total {
            return;
        }
        if i >= self.px.len() {
            let target = (i + 1).max(self.px.len() * 2).max(1 << 14).min(self.total);
            self.px.reserve_exact(target - self.px.len());
            self.px.resize(target, [0.0; 3]);
        }
        self.px[i] = rgb;
    }
}

/// Refuses headers whose blocks may be larger than the cap (64 KiB at
/// least): the decoder reserves up to a header's largest block for each
/// block it reads, in every layer (the fuzzer found a 1.4 GB reservation
/// in a 200-byte file).
fn check_blocks(path: &Path, opts: &ReadOptions, meta: &MetaData) -> Result<(), IoError> {
    use exr::meta::BlockDescription;
    for h in &meta.headers {
        let pixels = match h.blocks {
            BlockDescription::Tiles(t) => t.tile_size.width() as u128 * t.tile_size.height() as u128,
            BlockDescription::ScanLines => h.compression.scan_lines_per_block() as u128 * h.layer_size.width() as u128,
        };
        let bytes = pixels * h.channels.bytes_per_pixel as u128;
        // A block may be larger than a small image (16 lines of a 4-line
        // one): a floor keeps tiny caps usable.
        if bytes > u128::from(opts.max_bytes.max(64 << 10)) {
            return Err(IoError::too_large(path, "an OpenEXR block", bytes, opts.max_bytes));
        }
    }
    Ok(())
}

/// Reads the first RGB layer (else the first luminance layer, as grey).
pub(crate) fn read(path: &Path, opts: &ReadOptions) -> Result<HdrImage, IoError> {
    let file = open(path)?;
    let meta = guarded(path, || MetaData::read_from_buffered(BufReader::new(file), false))?;
    let rgb = meta.headers.iter().find(|h| has(h, "R") && has(h, "G") && has(h, "B"));
    let grey = meta.headers.iter().find(|h| has(h, "Y"));
    let (header, channels) = match (rgb, grey) {
        (Some(h), _) => (h, Channels::Rgb),
        (None, Some(h)) if has(h, "RY") || has(h, "BY") => {
            return Err(IoError::unsupported(path, "OpenEXR luminance/chroma (Y, RY, BY) images"));
        }
        (None, Some(h)) => (h, Channels::Grey),
        (None, None) => {
            let names: Vec<String> =
                meta.headers.iter().flat_map(|h| h.channels.list.iter().map(|c| c.name.to_string())).collect();
            return Err(IoError::unsupported(
                path,
                format!("OpenEXR without R, G, B or Y channels (it has {})", names.join(", ")),
            ));
        }
    };
    if header.deep {
        return Err(IoError::unsupported(path, "deep OpenEXR data"));
    }
    let size = header.layer_size;
    let (w, h) = (size.width(), size.height());
    if w == 0 || h == 0 || w > u32::MAX as usize || h > u32::MAX as usize {
        return Err(IoError::malformed(path, format!("OpenEXR data window {w}×{h} is empty or too large")));
    }
    check_cap(path, opts, w as u64, h as u64, 1)?;
    check_blocks(path, opts, &meta)?;
    drop(meta);

    let create = |res: Vec2<usize>| Store { width: res.width(), total: res.area(), px: Vec::new() };
    let file = open(path)?;
    let input = BufReader::new(file);
    let store = match channels {
        Channels::Rgb => guarded(path, || {
            exr::prelude::read()
                .no_deep_data()
                .largest_resolution_level()
                .specific_channels()
                .required("R")
                .required("G")
                .required("B")
                .collect_pixels(
                    move |res, _| create(res),
                    |s: &mut Store, pos, (r, g, b): (f32, f32, f32)| s.set(pos, [r, g, b]),
                )
                .first_valid_layer()
                .all_attributes()
                .non_parallel()
                .from_buffered(input)
                .map(|img| img.layer_data.channel_data.pixels)
        })?,
        Channels::Grey => guarded(path, || {
            exr::prelude::read()
                .no_deep_data()
                .largest_resolution_level()
                .specific_channels()
                .required("Y")
                .collect_pixels(move |res, _| create(res), |s: &mut Store, pos, (y,): (f32,)| s.set(pos, [y; 3]))
                .first_valid_layer()
                .all_attributes()
                .non_parallel()
                .from_buffered(input)
                .map(|img| img.layer_data.channel_data.pixels)
        })?,
    };
    let Store { width, total, mut px } = store;
    if width != w || total != w * h {
        return Err(IoError::malformed(path, "OpenEXR layer size changed between the header and the pixels"));
    }
    // Blocks missing from the file were rejected by `exr`; trailing rows
    // never touched stay black.
    px.resize(total, [0.0; 3]);
    HdrImage::new(w as u32, h as u32, px).map_err(|e| IoError::malformed(path, e.to_string()))
}
