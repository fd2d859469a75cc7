//! The stop signals (own test binary: the flag is process-wide, and would stop the wait sets
//! and clocks of other tests in the same process).

use robot_ipc::signals::{install, signal_name, termination_requested, termination_signal};

/// SIGHUP, SIGTERM and SIGINT set the flag instead of ending the process (SIGHUP's default
/// action would leave every iceoryx2 resource behind); the first one is the one named.
#[test]
fn hup_int_and_term_request_a_stop_and_the_first_is_kept() {
    install().unwrap();
    assert!(!termination_requested());
    assert_eq!(termination_signal(), None);
    // SAFETY: raise(3) runs the installed handler, which only stores atomics
    unsafe { libc::raise(libc::SIGHUP) };
    assert!(termination_requested());
    assert_eq!(termination_signal(), Some(libc::SIGHUP));
    unsafe { libc::raise(libc::SIGTERM) };
    unsafe { libc::raise(libc::SIGINT) };
    assert_eq!(termination_signal(), Some(libc::SIGHUP));
    assert_eq!(signal_name(libc::SIGHUP), "SIGHUP");
    assert_eq!(signal_name(libc::SIGTERM), "SIGTERM");
}
