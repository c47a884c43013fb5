//! Fuzz target `fleet`: see `cf_scan::fuzzing::fleet`.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| cf_scan::fuzzing::run("fleet", data));
