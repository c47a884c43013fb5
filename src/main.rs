//! The `cf-scan` command line: a thin layer over the `cf_scan` library.

mod cli;

fn main() -> std::process::ExitCode {
    cli::run()
}
