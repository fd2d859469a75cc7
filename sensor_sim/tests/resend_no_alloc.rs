//! The simulator's resend ring allocates once, in `ResendBuffer::new`: keeping a published tick
//! (planar or spatial), reading a restarted estimator's status, planning the resend and looking
//! the retained ticks up never allocate (they run in the publisher's loop). Allocations are
//! counted on this test's thread only (libtest's own threads may allocate at any time).

use sensor_sim::resend::{ResendBuffer, RESEND_DEPTH};
use shared_types::messages::{robot_kind, split_spatial_sample, ProcessKind, SensorFrame, Status};

#[test]
fn keeping_and_resending_ticks_allocates_nothing() {
    let mut b = ResendBuffer::new();
    let spatial = {
        let mut s = shared_types::spatial::SpatialSample::zeroed(2);
        s.q[3] = 1.0;
        split_spatial_sample(&s)
    };
    let planar = SensorFrame::zeroed(4, robot_kind::PLANAR);
    let mut first = Status::new(ProcessKind::Estimator);
    first.instance = 1;
    let mut resumed = first;
    (resumed.instance, resumed.resumed, resumed.resume_tick) = (2, 1, 2_999);

    counting_alloc::start_counting();
    let n = 2 * RESEND_DEPTH as u64;
    for tick in 0..n {
        let f = if tick % 3 == 0 { &planar } else { &spatial };
        b.keep(tick, tick as f64 * 0.01, f);
    }
    let none = b.restarted(&first);
    let from = b.restarted(&resumed).unwrap();
    let range = ResendBuffer::range(from, n - 1);
    let (mut sent, mut gone) = (0u64, range.gone());
    for tick in range.ticks() {
        match b.get(tick) {
            Some(r) => {
                assert_eq!(r.tick, tick);
                sent += 1;
            }
            None => gone += 1,
        }
    }
    counting_alloc::stop_counting();

    assert_eq!(none, None);
    assert_eq!(from, 3_000);
    assert_eq!(
        (sent, gone),
        (RESEND_DEPTH as u64, n - from - RESEND_DEPTH as u64)
    );
    assert_eq!(
        counting_alloc::allocations(),
        0,
        "the resend ring allocated"
    );
}
