//! DICOM fixtures written by hand (explicit and implicit VR little endian).

use glam::{Vec3, Vec4};
use mobivis_data::{VoxelData, VoxelType};

use crate::common::*;

/// An oblique series: rows along x, columns tilted about x by `tilt`
/// (radians); slice `k` at `origin + k · gap · normal`.
fn series(n: usize, gap: f64, tilt: f64, origin: [f64; 3]) -> Vec<Dcm> {
    let (s, c) = tilt.sin_cos();
    let row = [1.0, 0.0, 0.0];
    let col = [0.0, c, s];
    // normal = row × col
    let normal = [0.0, -s, c];
    (0..n)
        .map(|k| {
            let px: Vec<i16> = (0..6).map(|i| (100 * k + i) as i16).collect();
            let mut d = Dcm::new(2, 3, &px);
            d.instance = k as i32 + 1;
            d.position = Some([0, 1, 2].map(|a| origin[a] + k as f64 * gap * normal[a]));
            d.orientation = Some([row[0], row[1], row[2], col[0], col[1], col[2]]);
            d.pixel_spacing = [0.8, 0.6];
            d.thickness = Some(1.0);
            d
        })
        .collect()
}

#[test]
fn series_sorted_by_position_with_spacing_and_world() {
    let d = TempDir::new("dcm-series");
    let tilt = 0.3f64;
    let slices = series(4, 2.5, tilt, [-10.0, 20.0, 5.0]);
    // Written in a scrambled order and with names unrelated to position.
    for (name, k) in [("x.dcm", 2), ("a.dcm", 0), ("m", 3), ("b.dcm", 1)] {
        d.write(name, &slices[k].bytes());
    }
    d.write("README.txt", b"not dicom");
    d.write(".hidden", b"also ignored");
    d.write("DICOMDIR", b"ignored by name");
    let v = read_ok(&d.0);
    assert_eq!(v.dims(), [3, 2, 4]);
    assert_eq!(v.voxel_type(), VoxelType::I16);
    // Voxel (i, j, k) = 100 k + 3 j + i.
    assert_eq!(v.voxel(2, 1, 3), 305.0);
    assert_eq!(v.voxel(0, 1, 1), 103.0);
    // PixelSpacing = (row spacing = y, column spacing = x).
    let s = v.spacing();
    assert!((s - Vec3::new(0.6, 0.8, 2.5)).abs().max_element() < 1e-5, "{s}");
    let w = v.world();
    let (sn, cs) = (tilt.sin() as f32, tilt.cos() as f32);
    assert!((w.x_axis - Vec4::new(0.6, 0.0, 0.0, 0.0)).abs().max_element() < 1e-5);
    assert!((w.y_axis - Vec4::new(0.0, 0.8 * cs, 0.8 * sn, 0.0)).abs().max_element() < 1e-5);
    assert!((w.z_axis - Vec4::new(0.0, -2.5 * sn, 2.5 * cs, 0.0)).abs().max_element() < 1e-5);
    assert!((w.w_axis - Vec4::new(-10.0, 20.0, 5.0, 1.0)).abs().max_element() < 1e-4);
}

#[test]
fn rescale_integral_gives_i16_and_fractional_or_varying_gives_f32() {
    let d = TempDir::new("dcm-rescale");
    let mut s = series(2, 1.0, 0.0, [0.0; 3]);
    for x in &mut s {
        (x.slope, x.inter) = (Some(1.0), Some(-1024.0));
    }
    let a = TempDir::new("dcm-rescale-a");
    for (i, x) in s.iter().enumerate() {
        a.write(&format!("{i}.dcm"), &x.bytes());
    }
    let v = read_ok(&a.0);
    assert_eq!(v.voxel_type(), VoxelType::I16);
    assert_eq!(v.voxel(1, 0, 1), 101.0 - 1024.0);
    // Per-slice slopes, one fractional.
    s[1].slope = Some(0.5);
    for (i, x) in s.iter().enumerate() {
        d.write(&format!("{i}.dcm"), &x.bytes());
    }
    let v = read_ok(&d.0);
    assert_eq!(v.voxel_type(), VoxelType::F32);
    assert_eq!(v.voxel(1, 0, 0), 1.0 - 1024.0);
    assert_eq!(v.voxel(1, 0, 1), 101.0 * 0.5 - 1024.0);
}

#[test]
fn single_file_implicit_vr_u8_and_trailing_zeros() {
    let d = TempDir::new("dcm-single");
    let mut x = Dcm::new(2, 2, &[]);
    x.ts = "1.2.840.10008.1.2";
    (x.bits, x.stored, x.signed) = (8, 8, false);
    x.pixels = vec![1, 2, 3, 250];
    x.thickness = Some(3.0);
    x.trailing = 4096;
    let p = d.write("one.dcm", &x.bytes());
    let v = read_ok(&p);
    assert_eq!(v.dims(), [2, 2, 1]);
    assert_eq!(v.data(), &VoxelData::U8(vec![1, 2, 3, 250]));
    assert_eq!(v.spacing().z, 3.0);
    // 12 of 16 bits stored, signed: the top bits are masked and the sign extended.
    let mut y = Dcm::new(1, 2, &[]);
    y.stored = 12;
    y.pixels = [0xF800u16 | 0x0FFF, 0x7005].iter().flat_map(|v| v.to_le_bytes()).collect();
    assert_eq!(read_ok(&d.write("twelve.dcm", &y.bytes())).data(), &VoxelData::I16(vec![-1, 5]));
}

#[test]
fn series_errors_name_the_file() {
    let d = TempDir::new("dcm-dup");
    let s = series(3, 2.0, 0.0, [0.0; 3]);
    d.write("a.dcm", &s[0].bytes());
    d.write("b.dcm", &s[1].bytes());
    d.write("c.dcm", &s[1].bytes());
    assert_err(&d.path("c.dcm"), read(&d.0), "same position");

    let d = TempDir::new("dcm-size");
    d.write("a.dcm", &s[0].bytes());
    let mut other = s[1].clone();
    other.cols = 2;
    other.pixels.truncate(8);
    d.write("b.dcm", &other.bytes());
    assert_err(&d.path("b.dcm"), read(&d.0), "differ");

    let d = TempDir::new("dcm-broken");
    d.write("a.dcm", &s[0].bytes());
    let mut broken = s[1].bytes();
    broken.truncate(300);
    d.write("b.dcm", &broken);
    assert_err(&d.path("b.dcm"), read(&d.0), "b.dcm");

    let d = TempDir::new("dcm-empty");
    d.write("notes.txt", b"hello");
    assert_err(&d.0, read(&d.0), "no DICOM files");
}

#[test]
fn largest_series_wins() {
    let d = TempDir::new("dcm-two");
    for (i, x) in series(3, 2.0, 0.0, [0.0; 3]).iter().enumerate() {
        d.write(&format!("big{i}.dcm"), &x.bytes());
    }
    let mut lone = series(1, 1.0, 0.0, [0.0; 3]).remove(0);
    lone.series = "1.2.3.5".into();
    d.write("lone.dcm", &lone.bytes());
    assert_eq!(read_ok(&d.0).dims(), [3, 2, 3]);
}

#[test]
fn unsupported_transfer_syntax_and_pixel_format() {
    let d = TempDir::new("dcm-ts");
    let mut x = Dcm::new(2, 2, &[0; 4]);
    x.ts = "1.2.840.10008.1.2.4.90";
    let p = d.write("j2k.dcm", &x.bytes());
    let e = assert_err(&p, read(&p), "1.2.840.10008.1.2.4.90");
    assert!(e.to_string().contains("JPEG 2000"), "{e}");
    let mut y = Dcm::new(2, 2, &[0; 4]);
    y.bits = 12;
    y.stored = 12;
    let p = d.write("bits.dcm", &y.bytes());
    assert_err(&p, read(&p), "BitsAllocated");
    let p = d.write("nopreamble.dcm", b"just some bytes that are not a DICOM file at all, long enough to pass 132 bytes of header ........................................................................");
    assert_err(&p, read(&p), "DICM");
}

#[test]
fn rle_lossless_multi_frame_file() {
    let d = TempDir::new("dcm-rle");
    // 3 frames of 2×3, value 1000 f + 7 i − 300 (negative values test the
    // byte planes and the sign).
    let px: Vec<i16> = (0..18).map(|i| (1000 * (i / 6) + 7 * (i % 6) - 300) as i16).collect();
    let mut x = Dcm::new(2, 3, &px);
    x.ts = "1.2.840.10008.1.2.5";
    x.rle = true;
    x.frames = Some(3);
    x.thickness = Some(2.5);
    x.position = Some([1.0, 2.0, 3.0]);
    x.orientation = Some([0.0, 1.0, 0.0, 0.0, 0.0, -1.0]);
    let p = d.write("rle.dcm", &x.bytes());
    let v = read_ok(&p);
    assert_eq!(v.dims(), [3, 2, 3]);
    assert_eq!(v.data(), &VoxelData::I16(px));
    assert_eq!(v.spacing(), Vec3::new(1.0, 1.0, 2.5));
    // Rows along +y, columns along −z: the normal is y × −z = −x.
    let w = v.world();
    assert_eq!(w.z_axis, Vec4::new(-2.5, 0.0, 0.0, 0.0));
    assert_eq!(w.w_axis, Vec4::new(1.0, 2.0, 3.0, 1.0));
    // The same data uncompressed reads the same.
    x.rle = false;
    x.ts = "1.2.840.10008.1.2.1";
    assert_eq!(read_ok(&d.write("plain.dcm", &x.bytes())).data(), v.data());
}

#[test]
fn deflated_data_set() {
    let d = TempDir::new("dcm-deflate");
    let px: Vec<i16> = (0..12).map(|i| i * 11 - 40).collect();
    let mut x = Dcm::new(3, 4, &px);
    x.ts = "1.2.840.10008.1.2.1.99";
    x.trailing = 10_000; // zeros inside the deflated stream after Pixel Data
    let p = d.write("z.dcm", &x.bytes());
    assert_eq!(read_ok(&p).data(), &VoxelData::I16(px));
    // A deflate bomb: 80 MiB of zeros in a small file; the inflated data set
    // may take the cap (1 MiB) + 64 MiB for headers, no more.
    x.trailing = 80 << 20;
    let p = d.write("bomb.dcm", &x.bytes());
    assert!(std::fs::metadata(&p).unwrap().len() < 200_000);
    assert_err(&p, read_small(&p), "memory cap");
}

/// `bytes` with `element` inserted just before Pixel Data.
fn with_element_before_pixels(bytes: &[u8], element: &[u8]) -> Vec<u8> {
    let at = bytes.windows(4).rposition(|w| w == [0xE0, 0x7F, 0x10, 0x00]).expect("pixel data");
    [&bytes[..at], element, &bytes[at..]].concat()
}

/// A binary value whose length is not a multiple of its value size (a UL
/// of 2 bytes): `dicom-parser` reads `length / 4` values and goes on 2 bytes
/// early, where the fuzzer found it reading a header that claimed 824 MB
/// (fuzz/regressions/dicom). The walk refuses it first, in explicit VR and
/// in implicit VR (where the VR is the dictionary's).
#[test]
fn binary_values_of_a_length_off_their_size_are_refused() {
    let d = TempDir::new("dcm-misaligned");
    let explicit = Dcm::new(2, 2, &[0; 4]).bytes();
    // (0008,1161) Simple Frame List, UL, 2 bytes.
    let el = [0x08, 0x00, 0x61, 0x11, b'U', b'L', 2, 0, 4, 0];
    let p = d.write("explicit.dcm", &with_element_before_pixels(&explicit, &el));
    assert_err(&p, read(&p), "(0008,1161) at byte");
    let e = read(&p).unwrap_err().to_string();
    assert!(e.contains("UL with 2 bytes, not a multiple of 4"), "{e}");
    let mut implicit = Dcm::new(2, 2, &[0; 4]);
    implicit.ts = "1.2.840.10008.1.2";
    let el = [0x08, 0x00, 0x61, 0x11, 6, 0, 0, 0, 1, 0, 0, 0, 2, 0];
    let p = d.write("implicit.dcm", &with_element_before_pixels(&implicit.bytes(), &el));
    let e = read(&p).unwrap_err().to_string();
    assert!(e.contains("UL with 6 bytes, not a multiple of 4"), "{e}");
    // The same element of a whole number of values reads.
    let el = [0x08, 0x00, 0x61, 0x11, b'U', b'L', 4, 0, 4, 0, 0, 0];
    let p = d.write("fine.dcm", &with_element_before_pixels(&explicit, &el));
    read(&p).expect("a UL of 4 bytes is fine");
}
