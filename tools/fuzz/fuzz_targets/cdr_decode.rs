//! See checks.rs: cdr_decode.
#![no_main]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::cdr_decode(data));
