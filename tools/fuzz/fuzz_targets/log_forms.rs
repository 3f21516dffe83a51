//! See checks.rs: log_forms.
#![no_main]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::log_forms(data));
