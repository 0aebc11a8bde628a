//! The real datasets of `$MOBIVIS_DATA` (see its README). Expected values
//! (sums, ranges, probe voxels, DICOM gaps) were computed independently with
//! a few lines of Python's standard library (struct, gzip, zlib, base64)
//! reading the same files.

use std::path::{Path, PathBuf};

use glam::{Mat4, Vec3, Vec4};
use mobivis_data::{Volume, VoxelData, VoxelType};
use mobivis_io::{
    EnvLayout, EnvSource, ReadOptions, read_env_image, read_env_image_with_report, read_environment, read_volume,
};

fn data_dir() -> Option<PathBuf> {
    mobivis_io::test_data("volumes").map(|r| r.path)
}

fn load(rel: &str) -> Option<Volume> {
    let p = data_dir()?.join("volumes").join(rel);
    let v = read_volume(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    println!(
        "{rel}: dims {:?} spacing {:?} {} range {:?}\n  world {:?}",
        v.dims(),
        v.spacing(),
        v.voxel_type(),
        v.range(),
        v.world().to_cols_array_2d()
    );
    Some(v)
}

fn sum(v: &Volume) -> f64 {
    match v.data() {
        VoxelData::U8(d) => d.iter().map(|&x| f64::from(x)).sum(),
        VoxelData::I16(d) => d.iter().map(|&x| f64::from(x)).sum(),
        VoxelData::U16(d) => d.iter().map(|&x| f64::from(x)).sum(),
        VoxelData::F32(d) => d.iter().map(|&x| f64::from(x)).sum(),
        _ => unreachable!(),
    }
}

fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
    (a - b).abs().max_element() <= tol
}

fn assert_world(w: Mat4, cols: [[f32; 3]; 4]) {
    let want = Mat4::from_cols(
        Vec3::from(cols[0]).extend(0.0),
        Vec3::from(cols[1]).extend(0.0),
        Vec3::from(cols[2]).extend(0.0),
        Vec3::from(cols[3]).extend(1.0),
    );
    assert!(w.abs_diff_eq(want, 1e-3), "world {:?} != {:?}", w.to_cols_array_2d(), want.to_cols_array_2d());
}

#[test]
fn cranium_ct_nrrd() {
    let Some(v) = load("cranium_ct.nhdr") else { return };
    assert_eq!(v.dims(), [256, 256, 108]);
    assert_eq!(v.voxel_type(), VoxelType::I16);
    assert!(close(v.spacing(), Vec3::new(0.957_031_2, 0.957_031_2, 1.5), 1e-6));
    let (lo, hi) = v.range();
    assert!(lo >= -1024.0 && hi <= 3033.0, "HU range {lo}…{hi}");
    assert_eq!((lo, hi), (-1024.0, 2986.0));
    assert_eq!(sum(&v), -4_147_325_847.0);
    assert_eq!(v.voxel(128, 128, 54), 3.0);
    assert_world(v.world(), [[0.957_031_2, 0., 0.], [0., 0.957_031_2, 0.], [0., 0., 1.5], [0., 0., 0.]]);
}

#[test]
fn colin27_nifti_sform() {
    let Some(v) = load("ch2.nii.gz") else { return };
    assert_eq!(v.dims(), [181, 217, 181]);
    assert_eq!(v.voxel_type(), VoxelType::U8);
    assert_eq!(v.spacing(), Vec3::ONE);
    assert_eq!(v.range(), (0.0, 254.0));
    assert_eq!(sum(&v), 317_151_210.0);
    // sform (RAS) x = i − 90, y = j − 125, z = k − 71 → LPS negates x, y.
    assert_world(v.world(), [[-1., 0., 0.], [0., -1., 0.], [0., 0., 1.], [90., 125., -71.]]);
    let (anterior, superior) = v.anatomical_axes();
    assert!(close(anterior, Vec3::Y, 1e-6) && close(superior, Vec3::Z, 1e-6));
}

#[test]
fn mni152_nifti() {
    let Some(v) = load("mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz") else { return };
    assert_eq!(v.dims(), [197, 233, 189]);
    assert_eq!(v.voxel_type(), VoxelType::U8);
    assert_eq!(v.range(), (0.0, 255.0));
    assert_eq!(sum(&v), 333_468_829.0);
    assert_world(v.world(), [[-1., 0., 0.], [0., -1., 0.], [0., 0., 1.], [98., 134., -72.]]);
}

#[test]
fn kmeans_nifti_coronal_int16() {
    let Some(v) = load("KmeansTest_T1UCharRaw.nii.gz") else { return };
    assert_eq!(v.dims(), [128, 128, 62]);
    assert_eq!(v.voxel_type(), VoxelType::I16, "datatype 4 despite the file name");
    assert!(close(v.spacing(), Vec3::new(2.0, 2.0, 3.0), 1e-6));
    assert_eq!(v.range(), (0.0, 255.0));
    assert_eq!(sum(&v), 19_533_798.0);
    // sform rows (−2 0 0 0 | 0 0 3 −254 | 0 2 0 0): j runs superior, k anterior.
    assert_world(v.world(), [[2., 0., 0.], [0., 0., 2.], [0., -3., 0.], [0., 254., 0.]]);
}

#[test]
fn mr_brain_dicom_series() {
    let Some(v) = load("dicom_mr_brain") else { return };
    assert_eq!(v.dims(), [256, 256, 20]);
    assert_eq!(v.voxel_type(), VoxelType::I16);
    let s = v.spacing();
    println!(
        "DICOM series z spacing from ImagePositionPatient: {} mm (SliceThickness 5, SpacingBetweenSlices says 2)",
        s.z
    );
    assert!((s.x - 0.859_375).abs() < 1e-6 && (s.y - 0.859_375).abs() < 1e-6);
    // Median of the 19 gaps along the normal (0, −0.134158, 0.99096).
    assert!((s.z - 6.971_78).abs() < 1e-3, "z spacing {}", s.z);
    assert_eq!(v.range(), (0.0, 1059.0));
    assert_eq!(sum(&v), 219_593_921.0);
    // Row 100, column 128 of brain_001, brain_010, brain_020: files sorted by position.
    assert_eq!([v.voxel(128, 100, 0), v.voxel(128, 100, 9), v.voxel(128, 100, 19)], [23.0, 483.0, 224.0]);
    // Voxel 0 sits at brain_001's ImagePositionPatient; z steps along the normal.
    let w = v.world();
    assert!(close(w.w_axis.truncate(), Vec3::new(-110.5, -78.3063, -72.7575), 1e-3));
    let n = Vec3::new(0.0, -0.134_158, 0.990_96).normalize();
    assert!(close(w.z_axis.truncate(), n * s.z, 1e-4));
    let last = w * Vec4::new(0.0, 0.0, 19.0, 1.0);
    let end = Vec3::new(-110.5, -96.2063, 59.0425);
    assert!((last.truncate() - end).dot(n).abs() < 1.0, "last slice {last:?}");
}

#[test]
fn ct_small_single_dicom() {
    let Some(v) = load("CT_small.dcm") else { return };
    assert_eq!(v.dims(), [128, 128, 1]);
    assert_eq!(v.voxel_type(), VoxelType::I16);
    // Raw 128…2191 with intercept −1024.
    assert_eq!(v.range(), (128.0 - 1024.0, 2191.0 - 1024.0));
    assert!(close(v.spacing(), Vec3::new(0.661_468, 0.661_468, 5.0), 1e-6));
    assert!(close(v.world().w_axis.truncate(), Vec3::new(-158.135_8, -179.035_8, -75.7), 1e-3));
}

#[test]
fn heart_vtk_ascii() {
    let Some(v) = load("heart.vtk") else { return };
    assert_eq!(v.dims(), [32, 32, 12]);
    assert_eq!(v.voxel_type(), VoxelType::F32);
    assert_eq!(v.spacing(), Vec3::new(1.0, 1.0, 4.0));
    assert_eq!(v.range(), (0.0, 255.0));
    assert_eq!(sum(&v), 832_283.0);
    assert_eq!(v.voxel(16, 16, 6), 85.0);
}

#[test]
fn frog_vti_zlib_blocks() {
    let Some(v) = load("frog_tissues.vti") else { return };
    assert_eq!(v.dims(), [500, 470, 136]);
    assert_eq!(v.voxel_type(), VoxelType::U8);
    assert_eq!(v.spacing(), Vec3::new(1.0, 1.0, 1.5));
    assert_eq!(v.range(), (0.0, 29.0));
    assert_eq!(sum(&v), 12_244_762.0);
    assert_eq!(v.voxel(250, 235, 68), 6.0);
}

#[test]
fn small_cap_rejects_real_files_before_reading() {
    let Some(dir) = data_dir() else { return };
    let opts = ReadOptions { max_bytes: 1 << 20, raw: None };
    for rel in ["cranium_ct.nhdr", "ch2.nii.gz", "frog_tissues.vti", "dicom_mr_brain"] {
        let p: &Path = &dir.join("volumes").join(rel);
        let e = read_volume(p, &opts).unwrap_err();
        let s = e.to_string();
        assert!(e.is_bad_input() && s.contains("memory cap") && !s.contains('\n'), "{s}");
        println!("{s}");
    }
}

// ---------------------------------------------------------------- environment maps

/// `$MOBIVIS_DATA/hdr`, or `None` (skipped) when missing outside CI.
fn hdr_dir() -> Option<PathBuf> {
    mobivis_io::test_data("hdr").map(|r| r.join("hdr"))
}

/// The studio map. Expected sums, peak and probe pixels were computed with
/// a 40-line RGBE decoder in Python (m · 2^(e−136), the same convention).
#[test]
fn colorful_studio_rgbe() {
    let Some(dir) = hdr_dir() else { return };
    let p = dir.join("colorful_studio_2k.hdr");
    let t = std::time::Instant::now();
    let (img, report) = read_env_image_with_report(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let ms = t.elapsed().as_secs_f64() * 1e3;
    println!(
        "colorful_studio_2k.hdr: {}×{} peak {} clamped {} exposure {:?}, read in {ms:.1} ms",
        img.width(),
        img.height(),
        report.peak,
        report.clamped,
        report.exposure
    );
    assert_eq!((img.width(), img.height()), (2048, 1024));
    assert_eq!(report.peak, 5792.0, "the data README says 5792");
    assert_eq!(report.clamped, 0);
    let px = |x: usize, y: usize| img.pixels()[y * 2048 + x];
    assert_eq!(px(1182, 161)[1], 5792.0);
    assert_eq!(px(0, 0), [0.179_687_5, 0.142_578_13, 0.117_187_5]);
    assert_eq!(px(1024, 512), [0.318_359_38, 0.343_75, 0.347_656_25]);
    assert_eq!(px(2047, 1023), [0.081_054_69, 0.085_937_5, 0.093_261_72]);
    let mut sum = [0f64; 3];
    img.pixels().iter().for_each(|p| (0..3).for_each(|k| sum[k] += f64::from(p[k])));
    let want = [1_994_395.974, 2_108_112.238, 2_118_712.562];
    assert!((0..3).all(|k| (sum[k] - want[k]).abs() < 1e-3), "{sum:?}");
    let env = read_environment(&p, &ReadOptions::default(), EnvLayout::Auto).unwrap();
    assert!(matches!(env, EnvSource::Equirect(ref i) if i == &img));
}

#[test]
fn colorful_studio_truncations_fail_cleanly() {
    let Some(dir) = hdr_dir() else { return };
    let bytes = std::fs::read(dir.join("colorful_studio_2k.hdr")).unwrap();
    let tmp = std::env::temp_dir().join(format!("mobivis-io-studio-cut-{}.hdr", std::process::id()));
    // Every cut in the first 4 KiB (header and first scanlines), then a few later.
    let cuts: Vec<usize> = (0..4096).chain((1..16).map(|i| bytes.len() * i / 16)).collect();
    for cut in cuts {
        std::fs::write(&tmp, &bytes[..cut]).unwrap();
        let e = read_env_image(&tmp, &ReadOptions::default()).expect_err("a truncated file must fail");
        let s = e.to_string();
        assert!(e.is_bad_input() && !s.contains('\n') && s.starts_with(&tmp.display().to_string()), "{s}");
        if cut > 200 {
            assert!(s.contains("ends in scanline"), "cut {cut}: {s}");
        }
    }
    let _ = std::fs::remove_file(&tmp);
}

#[test]
fn blender_exr_dwab() {
    let Some(dir) = hdr_dir() else { return };
    let mut peaks = Vec::new();
    for name in ["city", "courtyard", "forest", "interior", "night", "studio", "sunrise", "sunset"] {
        let p = dir.join("blender").join(format!("{name}.exr"));
        let t = std::time::Instant::now();
        let (img, r) = read_env_image_with_report(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let mean = img.pixels().iter().map(|p| f64::from(p[0] + p[1] + p[2]) / 3.0).sum::<f64>() / (1024.0 * 512.0);
        println!(
            "{name}.exr: {}×{} peak {:.1} mean {mean:.3} clamped {} ({} non-finite, {} negative), {ms:.1} ms",
            img.width(),
            img.height(),
            r.peak,
            r.clamped,
            r.non_finite,
            r.negative
        );
        assert_eq!((img.width(), img.height()), (1024, 512), "{name}");
        assert!(img.pixels().iter().flatten().all(|v| v.is_finite() && *v >= 0.0), "{name}");
        assert!(r.peak > 0.5 && r.peak < 65504.0, "{name}: peak {}", r.peak);
        assert!(mean > 0.001, "{name}: mean {mean}");
        peaks.push(r.peak);
        let env = read_environment(&p, &ReadOptions::default(), EnvLayout::Equirect).unwrap();
        assert!(matches!(env, EnvSource::Equirect(_)));
    }
    let top = peaks.iter().cloned().fold(0.0, f32::max);
    assert!((20_000.0..=40_000.0).contains(&top), "the sunny maps peak near 34,000 (data README); found {top}");
}

#[test]
fn blender_exr_truncations_fail_cleanly() {
    let Some(dir) = hdr_dir() else { return };
    let bytes = std::fs::read(dir.join("blender").join("studio.exr")).unwrap();
    let tmp = std::env::temp_dir().join(format!("mobivis-io-exr-cut-{}.exr", std::process::id()));
    for cut in (0..2048).step_by(13).chain((1..32).map(|i| bytes.len() * i / 32)) {
        std::fs::write(&tmp, &bytes[..cut]).unwrap();
        let e = read_env_image(&tmp, &ReadOptions::default()).expect_err("a truncated file must fail");
        let s = e.to_string();
        assert!(e.is_bad_input() && !s.contains('\n') && s.starts_with(&tmp.display().to_string()), "{s}");
    }
    let _ = std::fs::remove_file(&tmp);
}
