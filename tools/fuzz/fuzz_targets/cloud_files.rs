//! See checks.rs: cloud_files.
#![no_main]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::cloud_files(data));
