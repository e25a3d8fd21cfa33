#![no_main]
// Body: ddrmpc_train::import::fuzz_checks::nsrdb_bytes (also replayed by cargo test).
libfuzzer_sys::fuzz_target!(|data: &[u8]| ddrmpc_train::import::fuzz_checks::nsrdb_bytes(data));
