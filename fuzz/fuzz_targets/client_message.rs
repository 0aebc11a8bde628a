#![no_main]
//! Fuzz target `client_message`: see `mobivis_fuzz` (fuzz/src/lib.rs) for the contract.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    mobivis_fuzz::run("client_message", data);
});
