//! The gripper bit must hold for `gripper_debounce_samples` before the capture: a glitch is
//! counted and ignored, a held bit switches at the sample where it has held long enough, and a
//! checkpoint taken mid-run of the bit resumes to the same capture.

mod common;

use estimator_core::checkpoint::{model_fingerprint, CHECKPOINT_CAPACITY};
use estimator_core::{Estimator, Phase, StepError};

fn model(debounce: u32) -> shared_types::ModelFile {
    let mut m = common::model();
    m.estimator.gripper_debounce_samples = debounce;
    m
}

#[test]
fn a_single_sample_glitch_does_not_switch_and_is_counted() {
    let mut samples = common::samples(300, None);
    samples[100].gripper = true;
    let mut est = Estimator::new(&model(3)).unwrap();
    // the same stream without the glitched sample: the glitch is not taken in
    let mut reference = Estimator::new(&model(3)).unwrap();
    for (i, s) in samples.iter().enumerate() {
        let r = est.step(s).unwrap();
        assert!(!r.captured_now, "sample {i}");
        assert_eq!(r.gripper_pending, i == 100, "sample {i}");
        if i != 100 {
            reference.step(s).unwrap();
        }
    }
    assert_eq!(est.phase(), Phase::PreCapture);
    assert_eq!(est.gripper_glitches(), 1);
    assert_eq!(est.estimates(), reference.estimates());
    assert_eq!(est.sigmas(), reference.sigmas());
}

#[test]
fn a_held_bit_switches_where_it_has_held_for_the_debounce_count() {
    for debounce in [1, 2, 3, 7] {
        let samples = common::samples(400, Some(200));
        let mut est = Estimator::new(&model(debounce)).unwrap();
        let mut captured = None;
        for (i, s) in samples.iter().enumerate() {
            let r = est.step(s).unwrap();
            if r.captured_now {
                assert!(captured.is_none());
                captured = Some(i);
            }
            let pending = (200..200 + debounce as usize - 1).contains(&i);
            assert_eq!(
                r.gripper_pending, pending,
                "debounce {debounce}, sample {i}"
            );
        }
        assert_eq!(
            captured,
            Some(200 + debounce as usize - 1),
            "debounce {debounce}"
        );
        assert_eq!(est.phase(), Phase::PostCapture);
        assert_eq!(est.gripper_glitches(), 0);
    }
}

#[test]
fn runs_one_short_of_the_count_are_glitches_a_full_run_captures() {
    let mut samples = common::samples(400, None);
    // runs of 4 (< 5) at 50 and 100, then a run of 5 from 200 on (bit stays set)
    for i in (50..54).chain(100..104).chain(200..400) {
        samples[i].gripper = true;
    }
    let mut est = Estimator::new(&model(5)).unwrap();
    let mut captured = None;
    for (i, s) in samples.iter().enumerate() {
        if est.step(s).unwrap().captured_now {
            captured = Some(i);
        }
    }
    assert_eq!(captured, Some(204));
    assert_eq!(est.gripper_glitches(), 2);
}

#[test]
fn without_post_capture_a_glitch_is_no_error_a_held_bit_is() {
    let mut m = model(3);
    m.estimator.post_capture = None;
    let mut samples = common::samples(40, None);
    samples[10].gripper = true;
    for s in &mut samples[20..] {
        s.gripper = true;
    }
    let mut est = Estimator::new(&m).unwrap();
    for s in &samples[..22] {
        est.step(s).unwrap();
    }
    assert_eq!(
        est.step(&samples[22]),
        Err(StepError::CaptureWithoutPostCapture)
    );
    assert_eq!(est.gripper_glitches(), 1);
}

#[test]
fn a_checkpoint_in_the_middle_of_the_run_resumes_to_the_same_capture() {
    let m = model(4);
    let samples = common::samples(400, Some(200));
    let mut original = Estimator::new(&m).unwrap();
    // two closed samples taken (200, 201), two to go
    for s in &samples[..202] {
        original.step(s).unwrap();
    }
    let mut buf = [0u8; CHECKPOINT_CAPACITY];
    let bytes = original
        .encode_checkpoint(model_fingerprint(&m), 201, samples[201].t, &mut buf)
        .unwrap()
        .to_vec();
    let (mut restored, _) = Estimator::from_checkpoint(&m, &bytes).unwrap();
    for (i, s) in samples.iter().enumerate().skip(202) {
        let (a, b) = (original.step(s).unwrap(), restored.step(s).unwrap());
        assert_eq!(a, b, "sample {i}");
        assert_eq!(a.captured_now, i == 203, "sample {i}");
        assert_eq!(original.estimates(), restored.estimates());
    }
}
