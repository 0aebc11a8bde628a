#![no_main]
//! Fuzz target `ktx2`: see `mobivis_fuzz` (fuzz/src/lib.rs) for the contract.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    mobivis_fuzz::run("ktx2", data);
});
