//! SIGINT / SIGTERM / SIGHUP handling: a flag set by the handler, checked by the wait sets.
//! Installed without `SA_RESTART`, so a blocking `poll(2)` returns at once on Ctrl-C.
//!
//! SIGHUP (the terminal was closed) is a stop request like SIGTERM: its default action would
//! end the process without releasing its iceoryx2 resources.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static TERMINATION: AtomicBool = AtomicBool::new(false);
/// The first stop signal received (0: none, or a stop requested by hand).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// The signals that request a stop.
pub const STOP_SIGNALS: [libc::c_int; 3] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP];

extern "C" fn on_signal(sig: libc::c_int) {
    // only the first one is kept: a second Ctrl-C after a SIGHUP does not rename the cause
    let _ = SIGNAL.compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst);
    TERMINATION.store(true, Ordering::SeqCst);
}

/// Installs the handler for SIGINT, SIGTERM and SIGHUP (idempotent).
pub fn install() -> std::io::Result<()> {
    for sig in STOP_SIGNALS {
        // SAFETY: a zeroed sigaction with a handler that only stores atomics is valid.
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

/// Whether SIGINT, SIGTERM or SIGHUP has arrived (or a stop was requested by hand).
pub fn termination_requested() -> bool {
    TERMINATION.load(Ordering::SeqCst)
}

/// The first stop signal that arrived, if the stop came from a signal.
pub fn termination_signal() -> Option<libc::c_int> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// The name of a stop signal (`SIGHUP`), or `signal N`.
pub fn signal_name(sig: libc::c_int) -> String {
    match sig {
        libc::SIGINT => "SIGINT".into(),
        libc::SIGTERM => "SIGTERM".into(),
        libc::SIGHUP => "SIGHUP".into(),
        libc::SIGKILL => "SIGKILL".into(),
        libc::SIGSEGV => "SIGSEGV".into(),
        libc::SIGABRT => "SIGABRT".into(),
        libc::SIGPIPE => "SIGPIPE".into(),
        libc::SIGXFSZ => "SIGXFSZ".into(),
        s => format!("signal {s}"),
    }
}

/// Sets the flag by hand (tests, or a process deciding to stop).
pub fn request_termination() {
    TERMINATION.store(true, Ordering::SeqCst);
}
