#![no_main]
//! Fuzz target `transfer_function`: see `mobivis_fuzz` (fuzz/src/lib.rs) for the contract.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    mobivis_fuzz::run("transfer_function", data);
});
