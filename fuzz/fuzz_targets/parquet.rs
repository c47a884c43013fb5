//! Fuzz target `parquet`: see `cf_scan::fuzzing::parquet`.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| cf_scan::fuzzing::run("parquet", data));
