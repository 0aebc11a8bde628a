//! The seed corpora of the fuzz targets (`fuzz/`): tiny valid files of
//! every format the targets read, built with the independent writers of
//! the other tests (`io/common.rs`, `mesh_common`) and the crate's own.
//!
//! Each seed is read back here the way its target reads it — in memory,
//! through [`with_memory_files`], under the same names — and must read
//! without error, so a seed the readers refuse (or a target whose file
//! names drift from its seeds') fails this test. With
//! `MOBIVIS_FUZZ_SEEDS=DIR` set, the seeds are also written to
//! `DIR/<target>/<name>`: what `bash fuzz/run.sh` starts from.

// io/common.rs and mesh_common both hold support/temp_dir.rs.
#![allow(clippy::duplicate_mod)]

#[path = "io/common.rs"]
mod common;
#[allow(unused_imports)] // its TempDir, which other tests use
mod mesh_common;

use std::path::{Path, PathBuf};

use glam::Quat;
use mobivis_data::capture::Pinhole;
use mobivis_io::{
    IoError, ManifestFrame, MeshOptions, ReadOptions, read_capture_manifest, read_env_image, read_ktx2_cubemap,
    read_mesh, read_mvol, read_volume, with_memory_files,
};

/// Between the files of a multi-file input: the same bytes as
/// `mobivis_fuzz::SEPARATOR` (fuzz/src/lib.rs).
const SEPARATOR: &[u8] = b"\n--mobivis-fuzz-file--\n";

fn join(parts: &[&[u8]]) -> Vec<u8> {
    parts.join(SEPARATOR)
}

/// Files named as the targets name them, from one joined input.
fn named(names: &[&str], data: &[u8]) -> Vec<(PathBuf, Vec<u8>)> {
    let mut parts: Vec<&[u8]> = Vec::new();
    let mut rest = data;
    while parts.len() + 1 < names.len() {
        let Some(i) = rest.windows(SEPARATOR.len()).position(|w| w == SEPARATOR) else { break };
        parts.push(&rest[..i]);
        rest = &rest[i + SEPARATOR.len()..];
    }
    parts.push(rest);
    names.iter().zip(parts).map(|(n, b)| (PathBuf::from(n), b.to_vec())).collect()
}

const CAP: u64 = 16 << 20;

fn opts() -> ReadOptions {
    ReadOptions { max_bytes: CAP, raw: None }
}

fn mesh_opts() -> MeshOptions {
    MeshOptions { max_bytes: CAP, teapot_subdivisions: 8 }
}

/// How a target reads its input (the same files as `fuzz/src/lib.rs`).
#[derive(Clone, Copy)]
enum Reads {
    Volume(&'static str),
    Detached(&'static str, &'static str),
    Series,
    Mesh(&'static str, Option<&'static str>),
    Env(&'static str),
    Ktx2,
    Mvol,
    Capture,
    Tf,
    Message,
}

fn read(how: Reads, data: &[u8]) -> Result<(), String> {
    let io = |r: Result<(), IoError>| r.map_err(|e| e.to_string());
    match how {
        Reads::Volume(name) => {
            io(with_memory_files(named(&[name], data), || read_volume(Path::new(name), &opts()).map(drop)))
        }
        Reads::Detached(header, data_name) => io(with_memory_files(named(&[header, data_name], data), || {
            read_volume(Path::new(header), &opts()).map(drop)
        })),
        Reads::Series => {
            let names: Vec<String> = (0..8).map(|i| format!("series/{i}.dcm")).collect();
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            io(with_memory_files(named(&names, data), || read_volume(Path::new("series"), &opts()).map(drop)))
        }
        Reads::Mesh(name, extra) => {
            let names: Vec<&str> = std::iter::once(name).chain(extra).collect();
            io(with_memory_files(named(&names, data), || read_mesh(Path::new(name), &mesh_opts()).map(drop)))
        }
        Reads::Env(name) => {
            io(with_memory_files(named(&[name], data), || read_env_image(Path::new(name), &opts()).map(drop)))
        }
        Reads::Ktx2 => {
            io(with_memory_files(named(&["t.ktx2"], data), || read_ktx2_cubemap(Path::new("t.ktx2")).map(drop)))
        }
        Reads::Mvol => io(with_memory_files(named(&["v.mvol/manifest.json", "v.mvol/texels.ktx2"], data), || {
            read_mvol(Path::new("v.mvol")).map(drop)
        })),
        Reads::Capture => {
            let names = ["scan/capture.json", "scan/frame_000.png", "scan/frame_001.png", "scan/frame_002.png"];
            io(with_memory_files(named(&names, data), || {
                read_capture_manifest(Path::new("scan/capture.json"))?.load_images(CAP).map(drop)
            }))
        }
        Reads::Tf => {
            let text = std::str::from_utf8(data).map_err(|e| e.to_string())?;
            mobivis_data::TransferFunction::from_json(text).map(drop).map_err(|e| e.to_string())
        }
        Reads::Message => {
            let text = std::str::from_utf8(data).map_err(|e| e.to_string())?;
            let m = mobivis_data::message::parse_client(text).map_err(|e| e.to_string())?;
            mobivis_data::view::View::default().apply(m.input).map(drop).map_err(|e| e.to_string())
        }
    }
}

/// The seeds written so far, checked as they come.
struct Seeds {
    out: Option<PathBuf>,
    count: usize,
    failures: Vec<String>,
}

impl Seeds {
    fn add(&mut self, target: &str, how: Reads, name: &str, data: Vec<u8>) {
        if let Err(e) = read(how, &data) {
            self.failures.push(format!("{target}/{name}: {e}"));
        }
        if let Some(dir) = &self.out {
            let d = dir.join(target);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join(name), &data).unwrap();
        }
        self.count += 1;
    }
}

fn i16_bytes(v: &[i16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn every_fuzz_target_has_seeds_its_reader_accepts() {
    let out = std::env::var_os("MOBIVIS_FUZZ_SEEDS").map(PathBuf::from);
    let mut s = Seeds { out, count: 0, failures: Vec::new() };
    let vals: Vec<i16> = (0..8).map(|i| i * 100 - 300).collect();
    let data = i16_bytes(&vals);

    // NRRD, attached (raw, gzip, ascii) and detached.
    let head = "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 2\nspacings: 1 1 2\nendian: little\n";
    let raw_nrrd = [format!("{head}encoding: raw\n\n").as_bytes(), &data].concat();
    let gz_nrrd = [format!("{head}encoding: gzip\n\n").as_bytes(), &common::gzip(&data)].concat();
    let ascii_nrrd = format!("{head}encoding: ascii\n\n-300 -200 -100 0 100 200 300 400\n").into_bytes();
    for (n, b) in [("raw.nrrd", &raw_nrrd), ("gzip.nrrd", &gz_nrrd), ("ascii.nrrd", &ascii_nrrd)] {
        s.add("nrrd", Reads::Volume("v.nrrd"), n, b.clone());
        s.add("volume_sniffed", Reads::Volume("volume"), n, b.clone());
    }
    let detached = format!("{head}encoding: raw\ndata file: v.raw\n");
    s.add("nrrd_detached", Reads::Detached("v.nhdr", "v.raw"), "raw.nhdr", join(&[detached.as_bytes(), &data]));

    // NIfTI-1 and -2, plain and gzipped.
    for v2 in [false, true] {
        let mut n = common::Nifti::new([2, 2, 2], 4, 16);
        n.v2 = v2;
        n.vox_offset = if v2 { 544.0 } else { 352.0 };
        n.pixdim = [1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 1.0];
        let b = n.bytes(&data);
        let name = if v2 { "v2.nii" } else { "v1.nii" };
        s.add("nifti", Reads::Volume("v.nii"), name, b.clone());
        s.add("nifti_gz", Reads::Volume("v.nii.gz"), &format!("{name}.gz"), common::gzip(&b));
        s.add("volume_sniffed", Reads::Volume("volume"), name, b);
    }

    // MetaImage, attached and detached.
    let mhd = "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementSpacing = 1 1 2\nElementType = MET_SHORT\n";
    s.add(
        "metaimage",
        Reads::Volume("v.mha"),
        "local.mha",
        [format!("{mhd}ElementDataFile = LOCAL\n").as_bytes(), &data].concat(),
    );
    s.add(
        "metaimage_detached",
        Reads::Detached("v.mhd", "v.raw"),
        "raw.mhd",
        join(&[format!("{mhd}ElementDataFile = v.raw\n").as_bytes(), &data]),
    );

    // DICOM: one file (explicit and implicit VR, RLE), and a series.
    let px: Vec<i16> = (0..16).map(|i| i * 10 - 50).collect();
    let mut one = common::Dcm::new(4, 4, &px);
    s.add("dicom", Reads::Volume("v.dcm"), "explicit.dcm", one.bytes());
    s.add("volume_sniffed", Reads::Volume("volume"), "explicit.dcm", one.bytes());
    one.ts = "1.2.840.10008.1.2";
    s.add("dicom", Reads::Volume("v.dcm"), "implicit.dcm", one.bytes());
    let mut rle = common::Dcm::new(4, 4, &px);
    rle.rle = true;
    rle.ts = "1.2.840.10008.1.2.5";
    s.add("dicom", Reads::Volume("v.dcm"), "rle.dcm", rle.bytes());
    let slices: Vec<Vec<u8>> = (0..3)
        .map(|z| {
            let mut d = common::Dcm::new(4, 4, &px);
            d.instance = z + 1;
            d.position = Some([0.0, 0.0, 2.0 * f64::from(z)]);
            d.orientation = Some([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
            d.bytes()
        })
        .collect();
    let parts: Vec<&[u8]> = slices.iter().map(Vec::as_slice).collect();
    s.add("dicom_series", Reads::Series, "three.dcms", join(&parts));

    // Legacy VTK (ASCII and binary) and VTK ImageData (ASCII and base64).
    let vtk_head = "# vtk DataFile Version 3.0\nfuzz seed\n";
    let vtk_body = "DATASET STRUCTURED_POINTS\nDIMENSIONS 2 2 2\nSPACING 1 1 2\nORIGIN 0 0 0\nPOINT_DATA 8\nSCALARS s short 1\nLOOKUP_TABLE default\n";
    let vtk_ascii = format!("{vtk_head}ASCII\n{vtk_body}-300 -200 -100 0 100 200 300 400\n").into_bytes();
    let be: Vec<u8> = vals.iter().flat_map(|x| x.to_be_bytes()).collect();
    let vtk_binary = [format!("{vtk_head}BINARY\n{vtk_body}").as_bytes(), &be, b"\n"].concat();
    for (n, b) in [("ascii.vtk", vtk_ascii), ("binary.vtk", vtk_binary)] {
        s.add("vtk", Reads::Volume("v.vtk"), n, b.clone());
        s.add("volume_sniffed", Reads::Volume("volume"), n, b);
    }
    let image = "Origin=\"0 0 0\" Spacing=\"1 1 2\"";
    let vti_ascii = common::vti(
        "byte_order=\"LittleEndian\"",
        "0 1 0 1 0 1",
        image,
        "type=\"Int16\" format=\"ascii\"",
        "-300 -200 -100 0 100 200 300 400",
        None,
    );
    let vti_b64 = common::vti(
        "byte_order=\"LittleEndian\" header_type=\"UInt32\"",
        "0 1 0 1 0 1",
        image,
        "type=\"Int16\" format=\"binary\"",
        &common::vti_b64(&(data.len() as u32).to_le_bytes(), &data),
        None,
    );
    for (n, b) in [("ascii.vti", vti_ascii), ("base64.vti", vti_b64)] {
        s.add("vti", Reads::Volume("v.vti"), n, b.clone());
        s.add("volume_sniffed", Reads::Volume("volume"), n, b);
    }

    // Raw: the layout in the first 12 bytes (fuzz/src/lib.rs: `raw`):
    // 2 × 2 × 2, i16 (type 3), spacing 1 (16/16) × 1 × 2, no offset, little-endian.
    let mut layout = Vec::new();
    for d in [2u16, 2, 2] {
        layout.extend(d.to_le_bytes());
    }
    layout.extend([3, 16, 2, 0, 0, 0]);
    s.raw_seed(&layout, &data);

    // Meshes: glTF with its buffer beside it, GLB, OBJ + MTL, PLY, OFF, Bézier.
    let (g, rest) = mesh_common::pyramid_gltf();
    let gltf = serde_json::to_vec(&g.root(rest.clone(), Some("m.bin"))).unwrap();
    s.add("gltf", Reads::Mesh("m.gltf", Some("m.bin")), "pyramid.gltf", join(&[&gltf, &g.bin]));
    s.add("gltf", Reads::Mesh("m.gltf", Some("m.bin")), "embedded.gltf", g.gltf_embedded(rest.clone()));
    s.add("glb", Reads::Mesh("m.glb", None), "pyramid.glb", g.glb(rest));
    let (obj, mtl) = mesh_common::cube_obj("");
    let obj = obj.replace("mtllib cube.mtl", "mtllib m.mtl");
    s.add("obj", Reads::Mesh("m.obj", Some("m.mtl")), "cube.obj", join(&[obj.as_bytes(), mtl.as_bytes()]));
    for (n, e) in
        [("ascii.ply", mesh_common::Enc::Ascii), ("le.ply", mesh_common::Enc::Le), ("be.ply", mesh_common::Enc::Be)]
    {
        s.add("ply", Reads::Mesh("m.ply", None), n, mesh_common::pyramid_ply(e));
    }
    s.add("off", Reads::Mesh("m.off", None), "pyramid.off", mesh_common::pyramid_off("OFF", false));
    s.add("bezier", Reads::Mesh("m.bez", None), "two.bez", mesh_common::bez_text(2).into_bytes());

    // Environment images: RGBE (flat and both RLEs), OpenEXR (none, ZIP, half RGBA).
    let texels = common::rgbe_texels(16 * 4);
    for (n, rle) in [("flat.hdr", common::Rle::Flat), ("new.hdr", common::Rle::New), ("old.hdr", common::Rle::Old)] {
        let b = common::rgbe_file("FORMAT=32-bit_rle_rgbe", "-Y 4 +X 16", &texels, 16, rle);
        s.add("rgbe", Reads::Env("e.hdr"), n, b);
    }
    let f = |x: usize, y: usize| (x as f32 * 0.5, y as f32, 1.0);
    s.add("exr", Reads::Env("e.exr"), "none.exr", common::exr_rgb(8, 4, exr::prelude::Compression::Uncompressed, f));
    s.add("exr", Reads::Env("e.exr"), "zip.exr", common::exr_rgb(8, 4, exr::prelude::Compression::ZIP16, f));
    s.add("exr", Reads::Env("e.exr"), "half.exr", common::exr_rgba_half(8, 4, |x, y| [x as f32, y as f32, 0.5, 1.0]));

    // KTX2 (written by the crate), a baked volume, a capture.
    let tmp = common::TempDir::new("fuzz-seeds");
    let cube = mobivis_data::env::Cubemap::from_fn(4, |d| [d.x.abs(), d.y.abs(), d.z.abs()]);
    for (n, fmt) in [
        ("rgba16f.ktx2", mobivis_io::Ktx2Format::Rgba16Float),
        ("rg11b10.ktx2", mobivis_io::Ktx2Format::Rg11b10Ufloat),
        ("rgb9e5.ktx2", mobivis_io::Ktx2Format::Rgb9e5Ufloat),
    ] {
        let p = tmp.path(n);
        mobivis_io::write_ktx2_cubemap(&p, &cube, fmt).unwrap();
        s.add("ktx2", Reads::Ktx2, n, std::fs::read(&p).unwrap());
    }
    s.add("mvol", Reads::Mvol, "small.mvol", mvol_seed(&tmp.0));
    s.add("capture", Reads::Capture, "two-frames.scan", capture_seed(&tmp.0));

    // Transfer functions (every preset, 1D and 2D) and client messages.
    for name in mobivis_data::transfer::PRESET_NAMES.iter().copied() {
        let tf = mobivis_data::TransferFunction::preset(name).unwrap();
        s.add("transfer_function", Reads::Tf, &format!("{name}.json"), tf.to_json().into_bytes());
    }
    for (n, m) in [
        ("camera", r#"{"type":"camera","azimuth":30,"elevation":10,"distance":1.2,"pan":[0.1,0],"seq":3}"#),
        ("axis", r#"{"type":"camera","azimuth":0,"elevation":0,"view":"+x","ortho":true}"#),
        ("mode", r#"{"type":"mode","mode":"mip"}"#),
        ("preset", r#"{"type":"preset","name":"ct-bone"}"#),
        ("window", r#"{"type":"window","lo":-100,"hi":300}"#),
        ("iso", r#"{"type":"iso","value":250}"#),
        ("clip", r#"{"type":"clip","planes":[[0.5,0.5,0.5,0,0,1]],"crop":[0,1,0,1,0,0.5]}"#),
        ("dataset", r#"{"type":"dataset","name":"cranium_ct"}"#),
        ("quality", r#"{"type":"quality","width":320,"height":240,"target_ms":50,"jpeg_quality":80}"#),
        ("interact", r#"{"type":"interact","active":true}"#),
        ("slice", r#"{"type":"slice","axis":"y","position":0.5,"size":128}"#),
        ("ack", r#"{"type":"ack","frame":7}"#),
    ] {
        s.add("client_message", Reads::Message, &format!("{n}.json"), m.as_bytes().to_vec());
    }
    let tf = mobivis_data::TransferFunction::preset("ct-bone").unwrap().to_json();
    let tf_msg = format!(r#"{{"type":"tf","tf":{tf}}}"#);
    s.add("client_message", Reads::Message, "tf.json", tf_msg.into_bytes());

    assert!(s.failures.is_empty(), "seeds the readers refuse:\n{}", s.failures.join("\n"));
    // 25 targets, each with at least one seed (fuzz/targets.txt).
    let targets =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/targets.txt")).unwrap();
    if let Some(dir) = &s.out {
        for t in targets.lines().filter(|t| !t.is_empty()) {
            assert!(dir.join(t).is_dir(), "fuzz target {t} has no seeds");
        }
    }
    println!("{} seeds for {} targets", s.count, targets.lines().count());
}

impl Seeds {
    fn raw_seed(&mut self, layout: &[u8], data: &[u8]) {
        // The raw target decodes the layout itself; read it the same way.
        let b = [layout, data].concat();
        let opts = ReadOptions {
            max_bytes: CAP,
            raw: Some(mobivis_io::RawParams {
                dims: [2, 2, 2],
                voxel: mobivis_io::RawType::I16,
                spacing: [1.0, 1.0, 2.0],
                offset: 0,
                big_endian: false,
            }),
        };
        let r = with_memory_files(named(&["v.raw"], data), || read_volume(Path::new("v.raw"), &opts));
        if let Err(e) = r {
            self.failures.push(format!("raw/i16.raw: {e}"));
        }
        if let Some(dir) = &self.out {
            std::fs::create_dir_all(dir.join("raw")).unwrap();
            std::fs::write(dir.join("raw/i16.raw"), &b).unwrap();
        }
        self.count += 1;
    }
}

/// A baked 7 × 5 × 6 volume: its manifest and texels, joined.
fn mvol_seed(tmp: &Path) -> Vec<u8> {
    use mobivis_data::gpu_volume::{Compress, VolumeAsset, VolumeCaps, VolumePath, VolumeRequest, plan_volume};
    let dims = [7, 5, 6];
    let vals: Vec<i16> = (0..210).map(|i| (i * 53 % 400) as i16 - 100).collect();
    let vol =
        mobivis_data::Volume::new(dims, glam::Vec3::new(0.5, 0.5, 2.0), mobivis_data::VoxelData::I16(vals)).unwrap();
    let caps = VolumeCaps::target("phone").unwrap();
    let req = VolumeRequest { path: VolumePath::Texture3d, compress: Compress::Auto, budget: None, pack: false };
    let plan = plan_volume(&caps, dims, vol.voxel_type(), &req).unwrap();
    let asset = VolumeAsset::build(&vol, &plan, None).unwrap();
    let src = mobivis_io::MvolSource {
        name: "t.nrrd".into(),
        dims,
        voxel_type: "i16".into(),
        spacing: [0.5, 0.5, 2.0],
        range: [-100.0, 299.0],
        world: vol.world().to_cols_array(),
    };
    let out = tmp.join("small.mvol");
    mobivis_io::write_mvol(&out, &asset, &src).unwrap();
    join(&[&std::fs::read(out.join("manifest.json")).unwrap(), &std::fs::read(out.join("texels.ktx2")).unwrap()])
}

/// A two-frame capture: `capture.json` and two 8 × 6 PNG frames, joined.
fn capture_seed(tmp: &Path) -> Vec<u8> {
    let pinhole = Pinhole { fx: 6.0, fy: 6.0, cx: 4.0, cy: 3.0 };
    let frames: Vec<ManifestFrame> = (0..2)
        .map(|i| ManifestFrame {
            image: format!("frame_{i:03}.png"),
            orientation: Quat::from_rotation_y(0.5 * i as f32),
            pinhole,
            exposure: Some(1.0),
            time: Some(f64::from(i)),
            true_orientation: None,
            true_exposure: None,
        })
        .collect();
    let manifest = tmp.join("capture.json");
    mobivis_io::write_capture_manifest(&manifest, &frames).unwrap();
    let img = mobivis_io::LdrImage {
        width: 8,
        height: 6,
        rgb: (0..48).map(|i| [(i * 5) as u8, (i * 3) as u8, 128]).collect(),
    };
    let png = mobivis_io::encode_png_rgb(&tmp.join("f.png"), &img).unwrap();
    join(&[&std::fs::read(&manifest).unwrap(), &png, &png])
}
