//! The `cf-scan` command line: a thin layer over the `cf_scan` library.

mod cli;

fn main() -> std::process::ExitCode {
    // Rust ignores SIGPIPE, which turns a closed pipe (`cf-scan ... | head`) into a panic in
    // println!; the default action ends the process quietly, as for any Unix filter.
    #[cfg(unix)]
    // SAFETY: called first thing in main, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    cli::run()
}
