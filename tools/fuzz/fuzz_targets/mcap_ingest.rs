//! See checks.rs: mcap_ingest.
#![no_main]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::mcap_ingest(data));
