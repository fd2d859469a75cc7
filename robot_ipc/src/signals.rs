//! SIGINT / SIGTERM handling: a flag set by the handler, checked by the wait sets. Installed
//! without `SA_RESTART`, so a blocking `poll(2)` returns at once on Ctrl-C.

use std::sync::atomic::{AtomicBool, Ordering};

static TERMINATION: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    TERMINATION.store(true, Ordering::SeqCst);
}

/// Installs the handler for SIGINT and SIGTERM (idempotent).
pub fn install() -> std::io::Result<()> {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction with a handler that only stores an atomic is valid.
        let rc = unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(sig, &action, std::ptr::null_mut())
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Whether SIGINT or SIGTERM has arrived.
pub fn termination_requested() -> bool {
    TERMINATION.load(Ordering::SeqCst)
}

/// Sets the flag by hand (tests, or a process deciding to stop).
pub fn request_termination() {
    TERMINATION.store(true, Ordering::SeqCst);
}
