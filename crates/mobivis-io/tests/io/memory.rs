//! Volumes read from files in memory (what a page fetched or the user
//! dropped) equal the same files read from disk.

use mobivis_data::VoxelType;
use mobivis_io::{ReadOptions, VolumeFiles, read_volume_files};

use crate::common::*;

fn from_memory(files: &[(&str, Vec<u8>)]) -> Result<(String, VolumeFiles), mobivis_io::IoError> {
    let files = files.iter().map(|(n, b)| (n.to_string(), b.clone())).collect();
    read_volume_files(files, &ReadOptions::default())
}

fn volume(r: Result<(String, VolumeFiles), mobivis_io::IoError>) -> (String, mobivis_data::Volume) {
    match r.unwrap() {
        (name, VolumeFiles::Volume(v)) => (name, v),
        (_, VolumeFiles::Baked(..)) => panic!("a volume, not a baked one"),
    }
}

#[test]
fn a_detached_header_reads_its_data_file_from_memory() {
    let d = TempDir::new("mem-nhdr");
    let vals: Vec<f64> = (0..24).map(|i| f64::from(i * 1000 - 5000)).collect();
    let data = gzip(&Ty::I32.encode(&vals, true));
    let hdr =
        "NRRD0005\ntype: int32\ndimension: 3\nsizes: 4 3 2\nendian: big\nencoding: gzip\ndata file: sub/data.raw.gz\n";
    d.write("sub/data.raw.gz", &data);
    let disk = read_ok(&d.write("h.nhdr", hdr.as_bytes()));
    let (name, mem) = volume(from_memory(&[("sub/data.raw.gz", data.clone()), ("h.nhdr", hdr.as_bytes().to_vec())]));
    assert_eq!(name, "h.nhdr");
    assert_eq!(mem.voxel_type(), VoxelType::I16);
    assert_eq!(values(&mem), values(&disk));
    assert_eq!(mem.world(), disk.world());
    // Without the data file the error names the header and what is missing.
    let e = from_memory(&[("h.nhdr", hdr.as_bytes().to_vec())]).unwrap_err();
    let msg = e.to_string();
    assert!(msg.starts_with("h.nhdr") && msg.contains("not found"), "{msg}");
    assert!(e.is_bad_input());
}

#[test]
fn a_gzipped_nifti_and_a_dicom_series_read_from_memory() {
    let d = TempDir::new("mem-nii");
    let vals: Vec<f64> = (0..24).map(f64::from).collect();
    let h = Nifti::new([4, 3, 2], 4, 16);
    let nii = gzip(&h.bytes(&Ty::I16.encode(&vals, false)));
    let disk = read_ok(&d.write("a.nii.gz", &nii));
    let (name, mem) = volume(from_memory(&[("a.nii.gz", nii)]));
    assert_eq!(name, "a.nii.gz");
    assert_eq!((values(&mem), mem.world()), (values(&disk), disk.world()));
    // Several files without a header: one DICOM series (junk skipped).
    let dir = TempDir::new("mem-dcm");
    let mut files = vec![("README.txt", b"not dicom".to_vec())];
    let names = ["x.dcm", "a.dcm", "m", "b.dcm"];
    for (k, name) in names.iter().enumerate() {
        let px: Vec<i16> = (0..6).map(|i| (100 * k + i) as i16).collect();
        let mut s = Dcm::new(2, 3, &px);
        s.instance = k as i32 + 1;
        s.position = Some([0.0, 0.0, 2.5 * k as f64]);
        let bytes = s.bytes();
        dir.write(name, &bytes);
        files.push((name, bytes));
    }
    dir.write("README.txt", b"not dicom");
    let disk = read_ok(&dir.0);
    let (name, mem) = volume(from_memory(&files));
    assert_eq!(name, "series");
    assert_eq!(mem.dims(), [3, 2, 4]);
    assert_eq!((values(&mem), mem.spacing(), mem.world()), (values(&disk), disk.spacing(), disk.world()));
}

#[test]
fn names_that_leave_the_folder_are_refused() {
    for bad in ["../x.nrrd", "/etc/passwd", ""] {
        let e = from_memory(&[(bad, vec![0; 8])]).unwrap_err();
        assert!(e.is_bad_input() && e.to_string().contains("relative"), "{bad}: {e}");
    }
    assert!(read_volume_files(vec![], &ReadOptions::default()).unwrap_err().is_bad_input());
}
