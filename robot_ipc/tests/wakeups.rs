//! Lost wake-ups (`robot_ipc::wakeups`): a notifier fires without pause while a listener drains
//! its wake-ups, as the simulator's tick-complete event and the estimator do. After a drain, a
//! notification sent wholly after it must leave the listener's file descriptor readable;
//! iceoryx2 0.10's `try_wait` alone loses that when a notification lands inside it
//! (RELIABILITY.md, "Lost wake-ups").
//!
//! To make that interleaving frequent, the listener shares one CPU with a thread that only
//! spins (the scheduler preempts the listener at arbitrary points, also inside `try_wait`) while
//! the notifier runs on the other CPU. No timing is asserted: the descriptor is checked only
//! after two notifications completed after the drain (the second began after the drain ended),
//! which no scheduling delay can make unreadable with a correct wake-up.

use iceoryx2::prelude::FileDescriptorBased;
use robot_ipc::{create_node, IpcSettings, TickListener, TickNotifier};
use shared_types::messages::ProcessKind;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Drains checked (each one after at least two notifications).
const DRAINS: u64 = 40_000;

/// Pins the calling thread to `cpu` if the process may run there (false: left unpinned).
fn pin(cpu: usize) -> bool {
    // SAFETY: plain libc calls on a zeroed cpu_set_t owned here.
    unsafe {
        let mut allowed: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut allowed) != 0 {
            return false;
        }
        let Some(target) = (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &allowed))
            .nth(cpu)
        else {
            return false;
        };
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(target, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

fn readable(fd: i32) -> bool {
    let mut p = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    loop {
        // SAFETY: one pollfd owned here, zero timeout.
        let n = unsafe { libc::poll(&mut p, 1, 0) };
        if n >= 0 {
            return n == 1 && p.revents & libc::POLLIN != 0;
        }
        if std::io::Error::last_os_error().kind() != std::io::ErrorKind::Interrupted {
            panic!("poll: {}", std::io::Error::last_os_error());
        }
    }
}

#[test]
fn a_listener_drained_while_notified_is_woken_by_every_later_notification() {
    let settings = IpcSettings {
        prefix: format!("rt_{}_wakeups", std::process::id()),
        config_file: None,
    };
    let cfg = settings.config().unwrap();
    let node = create_node(&cfg, ProcessKind::Estimator).unwrap();
    let listener = TickListener::new(&node).unwrap();
    // SAFETY: the descriptor is only polled while `listener` lives.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let completed = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let notifier = {
        let (completed, stop) = (completed.clone(), stop.clone());
        std::thread::spawn(move || {
            pin(1);
            let cfg = settings.config().unwrap();
            let node = create_node(&cfg, ProcessKind::SensorSim).unwrap();
            let tick = TickNotifier::new(&node).unwrap();
            let mut i = 0u64;
            while !stop.load(Ordering::Relaxed) {
                tick.complete().unwrap();
                i += 1;
                completed.store(i, Ordering::SeqCst);
                // vary the phase against the listener's drain
                for _ in 0..(i % 13) * 30 {
                    std::hint::spin_loop();
                }
            }
        })
    };
    let hog = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            pin(0);
            while !stop.load(Ordering::Relaxed) {
                std::hint::spin_loop();
            }
        })
    };
    pin(0);
    let (mut checked, mut lost, mut stalled) = (0u64, 0u64, false);
    while checked < DRAINS && lost == 0 {
        // the first drain takes the pending wake-ups; the second finds none pending and races
        // the notifier's next notification (iceoryx2's path that resets the state by a store)
        listener.drain().unwrap();
        listener.drain().unwrap();
        let after = completed.load(Ordering::SeqCst);
        // a notifier that stopped making progress (it failed): end, do not hang
        let since = Instant::now();
        while completed.load(Ordering::SeqCst) < after + 2 {
            if notifier.is_finished() || since.elapsed() > Duration::from_secs(60) {
                stalled = true;
                break;
            }
            std::hint::spin_loop();
        }
        if stalled {
            break;
        }
        checked += 1;
        if !readable(fd) {
            lost += 1;
        }
    }
    stop.store(true, Ordering::Relaxed);
    notifier.join().unwrap();
    hog.join().unwrap();
    assert!(!stalled, "the notifier stopped after {checked} drains");
    assert_eq!(
        lost, 0,
        "after drain {checked} two notifications followed and the listener's descriptor was not \
         readable: the wake-up was lost"
    );
}
