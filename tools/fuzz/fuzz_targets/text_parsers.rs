//! See checks.rs: text_parsers.
#![no_main]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::text_parsers(data));
