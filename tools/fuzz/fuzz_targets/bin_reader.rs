//! See checks.rs: bin_reader.
#![no_main]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::bin_reader(data));
