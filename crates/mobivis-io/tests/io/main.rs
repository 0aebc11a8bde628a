//! Fixture tests of every reader, the shared error contract and property
//! tests, in one test binary (fixtures are written to a temp folder).

mod common;
mod dicom;
mod env;
mod errors;
mod ktx2_out;
mod memory;
mod metaimage;
mod nifti;
mod nrrd;
mod props;
mod vtk;
