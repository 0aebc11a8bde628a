#![no_main]
//! Fuzz target `bezier`: see `mobivis_fuzz` (fuzz/src/lib.rs) for the contract.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    mobivis_fuzz::run("bezier", data);
});
