//! Fuzz target `mcap`: see `cf_scan::fuzzing::mcap`.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| cf_scan::fuzzing::run("mcap", data));
