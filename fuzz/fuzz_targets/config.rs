//! Fuzz target `config`: see `cf_scan::fuzzing::config`.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| cf_scan::fuzzing::run("config", data));
