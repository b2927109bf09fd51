//! Small helpers every service shares for I/O it does outside Zenoh.

use std::time::{Duration, Instant};

use tokio_util::sync::CancellationToken;

/// Whether a read or write error only means "not now" (a timeout, an interrupted call, a
/// non-blocking device that is not ready) rather than a device that is gone.
pub fn is_transient(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::TimedOut
            | std::io::ErrorKind::WouldBlock
            | std::io::ErrorKind::Interrupted
    )
}

/// Host time now, ns since the Unix epoch (0 if the clock is before 1970).
pub fn unix_ns_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Sleep the current (blocking) thread until `due`, waking every 20 ms to check `cancel`;
/// false if cancelled first.
pub fn sleep_until(due: Instant, cancel: &CancellationToken) -> bool {
    loop {
        if cancel.is_cancelled() {
            return false;
        }
        let now = Instant::now();
        if now >= due {
            return true;
        }
        std::thread::sleep((due - now).min(Duration::from_millis(20)));
    }
}

/// Sleep the current (blocking) thread for `d`, waking early if `cancel` fires; false if
/// cancelled.
pub fn sleep_cancellable(d: Duration, cancel: &CancellationToken) -> bool {
    sleep_until(Instant::now() + d, cancel)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_not_now_errors_are_transient() {
        use std::io::{Error, ErrorKind};
        for kind in [
            ErrorKind::TimedOut,
            ErrorKind::WouldBlock,
            ErrorKind::Interrupted,
        ] {
            assert!(is_transient(&Error::from(kind)), "{kind:?}");
        }
        for kind in [
            ErrorKind::BrokenPipe,
            ErrorKind::NotFound,
            ErrorKind::UnexpectedEof,
        ] {
            assert!(!is_transient(&Error::from(kind)), "{kind:?}");
        }
    }

    #[test]
    fn a_cancelled_sleep_returns_early() {
        let cancel = CancellationToken::new();
        cancel.cancel();
        let t = Instant::now();
        assert!(!sleep_cancellable(Duration::from_secs(5), &cancel));
        assert!(t.elapsed() < Duration::from_secs(1));
        assert!(sleep_cancellable(
            Duration::from_millis(1),
            &CancellationToken::new()
        ));
    }
}
