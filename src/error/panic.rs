//! Panics of third-party readers turned into errors.

use std::sync::atomic::{AtomicUsize, Ordering};

/// How many [`catch_quietly`] calls are running, on any thread.
static QUIET: AtomicUsize = AtomicUsize::new(0);

/// Runs `f`; a panic in it becomes `Err` with the panic's message.
///
/// Some readers of untrusted bytes assume well-formed input in places and panic on a corrupt
/// one: arrow-ipc 58 on a corrupt Arrow schema embedded in Parquet (an integer of bit width
/// 0, a type `NONE`), prost-reflect 0.16 on a FileDescriptorSet whose names collide in some
/// ways (an index out of bounds while it builds the error; both found by the fuzz targets).
/// polars 0.55's CSV reader panics on some malformed numbers (a slice index out of range in
/// `parse_bytes`, found by the `pair_table` target) on a thread of its pool, and the pool
/// hands the panic on to the caller. Their panics are caught here, and kept off stderr by a
/// panic hook that stays silent while any `catch_quietly` runs and defers to the previous
/// hook otherwise: silent on every thread, because a reader's pool threads panic on threads
/// of their own. A panic elsewhere in the meantime still reaches whoever joins its thread; only
/// its printed message is lost.
pub fn catch_quietly<T>(f: impl FnOnce() -> T) -> std::result::Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if QUIET.load(Ordering::SeqCst) == 0 {
                previous(info);
            }
        }));
    });
    QUIET.fetch_add(1, Ordering::SeqCst);
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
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
                s.spawn(|| panic!("in a worker"));
            })
        })
        .unwrap_err();
        assert!(e.contains("panicked"), "{e}");
    }
}
