//! Panics of third-party readers turned into errors.

std::thread_local! {
    /// Set while [`catch_quietly`] runs on this thread: its panics are reported as errors, not
    /// printed.
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `f`; a panic in it becomes `Err` with the panic's message.
///
/// Some readers of untrusted bytes assume well-formed input in places and panic on a corrupt
/// one: arrow-ipc 58 on a corrupt Arrow schema embedded in Parquet (an integer of bit width
/// 0, a type `NONE`), prost-reflect 0.16 on a FileDescriptorSet whose names collide in some
/// ways (an index out of bounds while it builds the error; both found by the fuzz targets).
/// Their panics are caught here, and kept off stderr by a panic hook that stays silent on
/// this thread while `f` runs and defers to the previous hook everywhere else.
pub fn catch_quietly<T>(f: impl FnOnce() -> T) -> std::result::Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                previous(info);
            }
        }));
    });
    let was = QUIET.with(|q| q.replace(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(was));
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
    fn a_panic_becomes_its_message_and_the_hook_is_restored_after() {
        assert_eq!(catch_quietly(|| 3), Ok(3));
        let e = catch_quietly(|| -> u8 { panic!("bad bytes at {}", 7) }).unwrap_err();
        assert_eq!(e, "bad bytes at 7");
        assert!(!QUIET.with(|q| q.get()));
    }
}
