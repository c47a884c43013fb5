//! Panics of third-party readers turned into errors.

use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How many [`catch_quietly`] calls are running, on any thread.
static QUIET: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// How many [`catch_quietly`] calls are running on this thread.
    static QUIET_HERE: Cell<usize> = const { Cell::new(0) };
}

/// Whether a panic on the current thread is kept off stderr: the thread runs a
/// [`catch_quietly`], or it is a thread of polars' pool (named `polars-N`, or after
/// `POLARS_THREAD_NAME`) while some thread runs one. Any other thread's panic is printed, also
/// while a reader runs beside it (the scan reads one input ahead of the scoring).
fn quiet_here() -> bool {
    if QUIET_HERE.with(Cell::get) > 0 {
        return true;
    }
    if QUIET.load(Ordering::SeqCst) == 0 {
        return false;
    }
    let pool = std::env::var("POLARS_THREAD_NAME").unwrap_or_else(|_| "polars".into());
    std::thread::current()
        .name()
        .and_then(|n| n.strip_prefix(pool.as_str()))
        .is_some_and(|rest| rest.starts_with('-'))
}

/// Runs `f`; a panic in it becomes `Err` with the panic's message.
///
/// Some readers of untrusted bytes assume well-formed input in places and panic on a corrupt
/// one: arrow-ipc 58 on a corrupt Arrow schema embedded in Parquet (an integer of bit width
/// 0, a type `NONE`), prost-reflect 0.16 on a FileDescriptorSet whose names collide in some
/// ways (an index out of bounds while it builds the error; both found by the fuzz targets).
/// polars 0.55's CSV reader panics on some malformed numbers (a slice index out of range in
/// `parse_bytes`, found by the `pair_table` target) on a thread of its pool, and the pool
/// hands the panic on to the caller. Their panics are caught here, and kept off stderr by a
/// panic hook that stays silent on the thread that runs `catch_quietly` and, while one runs,
/// on the threads of polars' pool ([`quiet_here`]), and defers to the previous hook
/// otherwise.
pub fn catch_quietly<T>(f: impl FnOnce() -> T) -> std::result::Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !quiet_here() {
                previous(info);
            }
        }));
    });
    QUIET.fetch_add(1, Ordering::SeqCst);
    QUIET_HERE.with(|q| q.set(q.get() + 1));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET_HERE.with(|q| q.set(q.get() - 1));
    QUIET.fetch_sub(1, Ordering::SeqCst);
    r.map_err(|p| {
        p.downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "the reader failed".into())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_its_message_also_from_a_thread_of_the_reader() {
        assert_eq!(catch_quietly(|| 3), Ok(3));
        let e = catch_quietly(|| -> u8 { panic!("bad bytes at {}", 7) }).unwrap_err();
        assert_eq!(e, "bad bytes at 7");
        // A reader's worker thread panics; the scope hands it on to the caller.
        let e = catch_quietly(|| {
            std::thread::scope(|s| {
                std::thread::Builder::new()
                    .name("polars-0".into())
                    .spawn_scoped(s, || panic!("in a worker"))
                    .unwrap();
            })
        })
        .unwrap_err();
        assert!(e.contains("panicked"), "{e}");
    }

    #[test]
    fn only_the_catching_thread_and_the_pool_of_polars_are_quiet() {
        let on = |name: &str| {
            std::thread::Builder::new()
                .name(name.into())
                .spawn(quiet_here)
                .unwrap()
                .join()
                .unwrap()
        };
        assert!(!quiet_here());
        let (here, pool, other, prefixed) = catch_quietly(|| {
            (
                quiet_here(),
                on("polars-3"),
                on("cf-scan-read"),
                on("polarsx-1"),
            )
        })
        .unwrap();
        assert!(here && pool && !other && !prefixed);
        assert!(!quiet_here());
    }
}
