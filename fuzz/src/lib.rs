//! The fuzz harness of mobivis: every reader of `mobivis-io`, the transfer
//! functions and the remote protocol's client messages, each fed bytes by
//! libFuzzer (`fuzz_targets/`, one line each) through the same in-memory
//! files a browser page uses ([`mobivis_io::with_memory_files`]), so no
//! target touches the disk.
//!
//! The contract every target asserts:
//! - no panic (libFuzzer reports one as a crash);
//! - every `Err` is bad input ([`IoError::is_bad_input`]) and its message
//!   is one line;
//! - memory bounded by the cap: the readers run with [`CAP`] as their
//!   `max_bytes`, and the allocator below aborts on any single allocation
//!   over [`MAX_ALLOC`] or more than [`MAX_LIVE`] bytes live — a reader
//!   that allocates what a header claims before checking it is a crash.
//!
//! Inputs of several files (a detached header and its data, a DICOM
//! series, OBJ + MTL, glTF + its buffer, a baked volume, a capture) are the
//! files joined by [`SEPARATOR`]; `crates/mobivis-io/tests/fuzz_seeds.rs`
//! writes the seed corpora in this form (`bash fuzz/run.sh` runs it).

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use mobivis_io::{IoError, MeshOptions, ReadOptions, with_memory_files};

/// The readers' memory cap under fuzzing (`max_bytes`).
pub const CAP: u64 = 16 << 20;
/// The largest single allocation allowed: several times the cap (a reader
/// may hold the file, its decoded samples and the output at once).
pub const MAX_ALLOC: usize = 8 * CAP as usize;
/// The most bytes live at once.
pub const MAX_LIVE: usize = 1 << 30;
/// Between the files of a multi-file input (and in the seed writer).
pub const SEPARATOR: &[u8] = b"\n--mobivis-fuzz-file--\n";

/// The system allocator with the harness's bounds.
pub struct Capped;

static LIVE: AtomicUsize = AtomicUsize::new(0);

fn over(what: &[u8], n: usize) -> ! {
    // No allocation here: the message is written as bytes.
    let mut e = std::io::stderr();
    let _ = e.write_all(b"mobivis-fuzz: ");
    let _ = e.write_all(what);
    let mut digits = [0u8; 20];
    let mut i = digits.len();
    let mut v = n;
    loop {
        i -= 1;
        digits[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    let _ = e.write_all(&digits[i..]);
    let _ = e.write_all(b" bytes: a reader allocated past its cap\n");
    std::process::abort()
}

fn admit(n: usize) {
    if n > MAX_ALLOC {
        over(b"one allocation of ", n);
    }
    let live = LIVE.fetch_add(n, Ordering::Relaxed) + n;
    if live > MAX_LIVE {
        over(b"live allocations reached ", live);
    }
}

// SAFETY: every call is forwarded to `System` with the same layout; the
// counters have no effect on the memory handed out.
unsafe impl GlobalAlloc for Capped {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        admit(l.size());
        // SAFETY: forwarded as is.
        unsafe { System.alloc(l) }
    }

    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        admit(l.size());
        // SAFETY: forwarded as is.
        unsafe { System.alloc_zeroed(l) }
    }

    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        // SAFETY: forwarded as is.
        unsafe { System.dealloc(p, l) }
    }

    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        admit(new);
        // SAFETY: forwarded as is.
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static ALLOCATOR: Capped = Capped;

/// Runs the target `name` (a line of `fuzz/targets.txt`) on `data`;
/// `false` when there is no such target. The fuzz targets and the
/// regression test of saved crashes
/// (`crates/mobivis-io/tests/fuzz_regressions.rs`) both come through here.
pub fn run(name: &str, data: &[u8]) -> bool {
    match name {
        "nrrd" => volume("v.nrrd", data),
        "nrrd_detached" => volume_detached("v.nhdr", "v.raw", data),
        "nifti" => volume("v.nii", data),
        "nifti_gz" => volume("v.nii.gz", data),
        "metaimage" => volume("v.mha", data),
        "metaimage_detached" => volume_detached("v.mhd", "v.raw", data),
        "dicom" => volume("v.dcm", data),
        "dicom_series" => dicom_series(data),
        "vtk" => volume("v.vtk", data),
        "vti" => volume("v.vti", data),
        "volume_sniffed" => volume("volume", data),
        "raw" => raw(data),
        "gltf" => mesh("m.gltf", &["m.bin"], data),
        "glb" => mesh("m.glb", &[], data),
        "obj" => mesh("m.obj", &["m.mtl"], data),
        "ply" => mesh("m.ply", &[], data),
        "off" => mesh("m.off", &[], data),
        "bezier" => mesh("m.bez", &[], data),
        "rgbe" => env_image("e.hdr", data),
        "exr" => env_image("e.exr", data),
        "ktx2" => ktx2(data),
        "mvol" => mvol(data),
        "capture" => capture(data),
        "transfer_function" => transfer_function(data),
        "client_message" => client_message(data),
        _ => return false,
    }
    true
}

/// The files of a multi-file input, at most `n` (the last keeps the rest).
pub fn split(data: &[u8], n: usize) -> Vec<&[u8]> {
    let mut out = Vec::new();
    let mut rest = data;
    while out.len() + 1 < n {
        match rest.windows(SEPARATOR.len()).position(|w| w == SEPARATOR) {
            Some(i) => {
                out.push(&rest[..i]);
                rest = &rest[i + SEPARATOR.len()..];
            }
            None => break,
        }
    }
    out.push(rest);
    out
}

/// Asserts the error contract on a result.
pub fn check<T>(what: &str, r: Result<T, IoError>) -> Option<T> {
    match r {
        Ok(v) => Some(v),
        Err(e) => {
            let msg = e.to_string();
            assert!(e.is_bad_input(), "{what}: an error that is not bad input: {msg}");
            assert!(!msg.contains('\n') && !msg.contains('\r'), "{what}: a message of more than one line: {msg:?}");
            None
        }
    }
}

fn files(names: &[&str], parts: &[&[u8]]) -> Vec<(PathBuf, Vec<u8>)> {
    names.iter().zip(parts).map(|(n, b)| (PathBuf::from(n), b.to_vec())).collect()
}

fn read_opts() -> ReadOptions {
    ReadOptions { max_bytes: CAP, raw: None }
}

/// A volume file named `name` (its extension picks the reader; without
/// one the first bytes do).
pub fn volume(name: &str, data: &[u8]) {
    let r = with_memory_files(files(&[name], &[data]), || mobivis_io::read_volume(Path::new(name), &read_opts()));
    check(name, r);
}

/// A header and the data file beside it: `header` names `data` (the seeds
/// do; a mutated name is a missing file, which is bad input too).
pub fn volume_detached(header: &str, data_name: &str, data: &[u8]) {
    let parts = split(data, 2);
    let r = with_memory_files(files(&[header, data_name], &parts), || {
        mobivis_io::read_volume(Path::new(header), &read_opts())
    });
    check(header, r);
}

/// A DICOM series: up to 8 files in one folder.
pub fn dicom_series(data: &[u8]) {
    let parts = split(data, 8);
    let names: Vec<String> = (0..parts.len()).map(|i| format!("series/{i}.dcm")).collect();
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
    let r = with_memory_files(files(&names, &parts), || mobivis_io::read_volume(Path::new("series"), &read_opts()));
    check("series", r);
}

/// A raw volume: the first 12 bytes give the layout (dimensions as three
/// u16 of at most 64, the sample type, the offset, the byte order), the
/// rest is the file.
pub fn raw(data: &[u8]) {
    if data.len() < 12 {
        return;
    }
    let d = |i: usize| u32::from(u16::from_le_bytes([data[i], data[i + 1]]) % 65);
    let voxel = [
        mobivis_io::RawType::U8,
        mobivis_io::RawType::I8,
        mobivis_io::RawType::U16,
        mobivis_io::RawType::I16,
        mobivis_io::RawType::F32,
    ][usize::from(data[6]) % 5];
    let spacing = [f32::from(data[7]) / 16.0, 1.0, if data[8] == 0 { f32::NAN } else { f32::from(data[8]) }];
    let raw = mobivis_io::RawParams {
        dims: [d(0), d(2), d(4)],
        voxel,
        spacing,
        offset: u64::from(data[9]),
        big_endian: data[10] & 1 == 1,
    };
    let opts = ReadOptions { max_bytes: CAP, raw: Some(raw) };
    let r = with_memory_files(files(&["v.raw"], &[&data[12..]]), || mobivis_io::read_volume(Path::new("v.raw"), &opts));
    check("v.raw", r);
}

/// A mesh file named `name`, with up to `extra` more files beside it (an
/// OBJ's MTL, a glTF's buffer) named `extra_names`.
pub fn mesh(name: &str, extra_names: &[&str], data: &[u8]) {
    let parts = split(data, 1 + extra_names.len());
    let mut names = vec![name];
    names.extend_from_slice(extra_names);
    let opts = MeshOptions { max_bytes: CAP, teapot_subdivisions: 8 };
    let r = with_memory_files(files(&names, &parts), || mobivis_io::read_mesh(Path::new(name), &opts));
    check(name, r);
}

/// An environment image (RGBE `.hdr`, OpenEXR `.exr`).
pub fn env_image(name: &str, data: &[u8]) {
    let r = with_memory_files(files(&[name], &[data]), || mobivis_io::read_env_image(Path::new(name), &read_opts()));
    check(name, r);
}

/// A KTX2 file read back as a cubemap, and as the RG16F 2D table.
pub fn ktx2(data: &[u8]) {
    with_memory_files(files(&["t.ktx2"], &[data]), || {
        check("t.ktx2", mobivis_io::read_ktx2_cubemap(Path::new("t.ktx2")));
        check("t.ktx2", mobivis_io::read_ktx2_rg16f(Path::new("t.ktx2")));
    });
}

/// A baked volume (`.mvol`): `manifest.json`, then `texels.ktx2`.
pub fn mvol(data: &[u8]) {
    let parts = split(data, 2);
    let r = with_memory_files(files(&["v.mvol/manifest.json", "v.mvol/texels.ktx2"], &parts), || {
        mobivis_io::read_mvol(Path::new("v.mvol"))
    });
    check("v.mvol", r);
}

/// A capture: `capture.json`, then up to three frame images named
/// `frame_000.png`…`frame_002.png`, loaded within the cap.
pub fn capture(data: &[u8]) {
    let parts = split(data, 4);
    let names = ["scan/capture.json", "scan/frame_000.png", "scan/frame_001.png", "scan/frame_002.png"];
    with_memory_files(files(&names[..parts.len()], &parts), || {
        if let Some(m) = check("capture.json", mobivis_io::read_capture_manifest(Path::new("scan/capture.json"))) {
            check("capture.json", m.load_images(CAP));
        }
    });
}

/// A transfer function (1D and 2D), rasterized when it parses.
pub fn transfer_function(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(mut tf) = mobivis_data::TransferFunction::from_json(text) else { return };
    let range = (-1024.0, 3071.0);
    let _ = tf.lut(range, 256, 1.0);
    let _ = tf.table2d(range, 0.5);
    let _ = tf.gradient_table();
    let _ = tf.analytic(range, 1.0);
    let (w, c) = tf.window_level();
    let _ = tf.set_window_level(w * 0.5 + 1.0, c);
    let back = tf.to_json();
    assert!(
        mobivis_data::TransferFunction::from_json(&back).is_ok(),
        "a function that parsed does not parse again: {back}"
    );
}

/// One client message of the remote protocol, applied to a view.
pub fn client_message(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(m) = mobivis_data::message::parse_client(text) {
        let mut view = mobivis_data::view::View::default();
        let _ = view.apply(m.input);
    }
}
