//! The per-sample path (regressor + known/unknown split + RLS + capture switch, with the
//! prefilter or the noise weighting; or the trajectory fit) allocates nothing, and neither does encoding a
//! checkpoint: counted with a global allocator over thousands of samples, on the test's own
//! thread only (the test harness's threads allocate whenever they like).

mod common;

use estimator_core::Estimator;
use shared_types::ModelFile;

#[test]
fn estimator_step_allocates_nothing_over_thousands_of_samples() {
    // with the regressor prefilter, so its path is counted too
    allocates_nothing(&common::model_with_prefilter());
}

#[test]
fn noise_weighted_step_allocates_nothing_over_thousands_of_samples() {
    allocates_nothing(&common::model_with_noise());
}

#[test]
fn step_with_an_unknown_com_allocates_nothing_over_thousands_of_samples() {
    // the first-moment columns, the re-centring at capture, the mapped sigmas and the
    // excitation mask, with and without the noise weighting
    for noise in ["", common::NOISE] {
        let text = common::MODEL.replace(
            "estimate = [\"base.mass\", \"base.izz\", \"link3.mass\", \"link3.izz\"]",
            "estimate = [\"base.mass\", \"base.izz\", \"link3.mass\", \"link3.izz\", \
             \"link3.com_x\", \"link3.com_y\"]",
        );
        let model =
            ModelFile::parse(&format!("{text}{noise}"), std::path::Path::new("com.toml")).unwrap();
        allocates_nothing(&model);
    }
}

#[test]
fn trajectory_step_allocates_nothing_over_thousands_of_samples() {
    // the moving-horizon fit: bootstrap passes, window slides, the capture restart and its
    // start search (`start_scan`)
    allocates_nothing(&common::model_with_trajectory());
}

#[test]
fn trajectory_step_with_an_unknown_com_allocates_nothing_over_thousands_of_samples() {
    // the chart of the first moments, the mapped covariance, the re-centring at capture
    let text = format!("{}{}", common::MODEL, common::NOISE)
        .replace(
            "forgetting = 0.99\n",
            "forgetting = 0.99\nmethod = \"trajectory\"\n",
        )
        .replace(
            "estimate = [\"base.mass\", \"base.izz\", \"link3.mass\", \"link3.izz\"]",
            "estimate = [\"base.mass\", \"base.izz\", \"link3.mass\", \"link3.izz\", \
             \"link3.com_x\", \"link3.com_y\"]",
        );
    let model = ModelFile::parse(&text, std::path::Path::new("trajectory-com.toml")).unwrap();
    assert!(
        model
            .estimator
            .post_capture
            .as_ref()
            .unwrap()
            .estimate
            .len()
            == 6
    );
    allocates_nothing(&model);
}

fn allocates_nothing(model: &ModelFile) {
    let samples = common::samples(6000, Some(3000));
    // a clone, as the campaign runs one per draw: it keeps every buffer's capacity (a derived
    // clone of the trajectory window had none and grew, restarting the fit at each doubling)
    let mut est = Estimator::new(model).unwrap().clone();
    let mut poisoned = samples[10];
    poisoned.ddq[4] = f64::NAN;

    let fingerprint = estimator_core::checkpoint::model_fingerprint(model);
    let mut checkpoint = vec![0u8; estimator_core::checkpoint::CHECKPOINT_CAPACITY];

    let before = counting_alloc::allocations();
    counting_alloc::start_counting();
    let mut captures = 0;
    let mut rejected = 0;
    let mut checkpoint_bytes = 0;
    for (tick, s) in samples.iter().enumerate() {
        captures += usize::from(est.step(s).unwrap().captured_now);
        let _ = est.not_excited_mask();
        rejected += usize::from(est.step(&poisoned).is_err());
        if tick % 100 == 0 {
            checkpoint_bytes = est
                .encode_checkpoint(fingerprint, tick as u64, s.t, &mut checkpoint)
                .unwrap()
                .len();
        }
    }
    counting_alloc::stop_counting();
    let allocations = counting_alloc::allocations() - before;

    assert_eq!(allocations, 0, "allocations in the per-sample path");
    assert_eq!(captures, 1);
    assert!(checkpoint_bytes > 100);
    assert_eq!(rejected, samples.len());
    assert_eq!(est.phase(), estimator_core::Phase::PostCapture);
    if let Some(fit) = est.trajectory() {
        // the start search of the unknowns the capture restarted ran on the counted path
        assert!(fit.scans() >= 1, "no start search after the capture");
    }
}

/// The counter is the binary's allocator and sees an allocation of the counting thread: the
/// zero counts above are measured, not vacuous.
#[test]
fn the_counting_allocator_sees_an_allocation() {
    counting_alloc::take_allocations();
    counting_alloc::start_counting();
    let v = std::hint::black_box(vec![1u8; 64]);
    counting_alloc::stop_counting();
    drop(v);
    assert!(counting_alloc::allocations() >= 1);
}
