//! Fuzz target `pair_table`: see `cf_scan::fuzzing::pair_table`.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| cf_scan::fuzzing::run("pair_table", data));
