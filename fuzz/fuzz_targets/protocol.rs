#![no_main]
// Body: ddrmpc_online::fuzz_checks::protocol_bytes (also replayed by cargo test).
libfuzzer_sys::fuzz_target!(|data: &[u8]| ddrmpc_online::fuzz_checks::protocol_bytes(data));
