#![no_main]
// Body: ddrmpc_train::import::fuzz_checks::isd_lite_bytes (also replayed by cargo test).
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // The outcome is for the corpus tests; the fuzzer looks for panics.
    let _ = ddrmpc_train::import::fuzz_checks::isd_lite_bytes(data);
});
