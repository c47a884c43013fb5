//! Fuzz target `highd`: see `cf_scan::fuzzing::highd`.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| cf_scan::fuzzing::run("highd", data));
