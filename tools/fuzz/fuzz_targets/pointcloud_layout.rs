//! See checks.rs: pointcloud_layout.
#![no_main]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::pointcloud_layout(data));
