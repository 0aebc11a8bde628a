#![no_main]
//! Fuzz target `metaimage_detached`: see `mobivis_fuzz` (fuzz/src/lib.rs) for the contract.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    mobivis_fuzz::run("metaimage_detached", data);
});
