#![no_main]
//! Fuzz target `gltf`: see `mobivis_fuzz` (fuzz/src/lib.rs) for the contract.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    mobivis_fuzz::run("gltf", data);
});
