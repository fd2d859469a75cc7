//! The estimation process (paper Fig. 2) on an exactly consistent sample stream: pre-capture
//! convergence of all IPs, the switch at capture, post-capture re-convergence, and rejected
//! samples leaving the state untouched.

mod common;

use estimator_core::{Estimator, Phase, StepError};
use shared_types::{BodyParam, ParamId};

fn rel_err(est: &Estimator, truth: &[f64]) -> Vec<f64> {
    est.reported_params()
        .iter()
        .zip(est.estimates())
        .map(|(id, e)| ((e - truth[id.index()]) / truth[id.index()]).abs())
        .collect()
}

/// After the capture link1's mass is held at its refined pre-capture value: reported with
/// sigma 0.
fn assert_link1_mass_held(est: &Estimator) {
    let held = est
        .reported_params()
        .iter()
        .position(|id| *id == ParamId::new(1, BodyParam::Mass))
        .unwrap();
    assert_eq!(est.sigmas()[held], 0.0);
}

#[test]
fn converges_before_and_after_capture() {
    let samples = common::samples(6000, Some(3000));
    let mut est = Estimator::new(&common::model()).unwrap();
    for s in &samples[..3000] {
        est.step(s).unwrap();
    }
    assert_eq!(est.phase(), Phase::PreCapture);
    let pre = rel_err(&est, &common::truth(false));
    // measured 1.4e-12 (exact data)
    assert!(pre.iter().all(|e| *e < 1e-11), "pre-capture errors {pre:?}");

    // the gripper closes at 3000; the capture is where it has held for the default 3 samples
    for s in &samples[3000..3002] {
        assert!(est.step(s).unwrap().gripper_pending);
    }
    let report = est.step(&samples[3002]).unwrap();
    assert!(report.captured_now);
    assert_eq!(est.phase(), Phase::PostCapture);
    assert_eq!(est.geometry().com[3], [0.9, 0.3]);
    for s in &samples[3003..] {
        assert!(!est.step(s).unwrap().captured_now);
    }
    let post = rel_err(&est, &common::truth(true));
    // link1 and link2 were held at their refined pre-capture values
    assert!(
        post.iter().all(|e| *e < 1e-11),
        "post-capture errors {post:?}"
    );
    assert_link1_mass_held(&est);
}

/// F[tau] = F[Y] theta: the prefilter keeps noise-free data exact, through a capture.
#[test]
fn prefilter_keeps_exact_data_exact() {
    let samples = common::samples(6000, Some(3000));
    let mut est = Estimator::new(&common::model_with_prefilter()).unwrap();
    for s in &samples[..3000] {
        est.step(s).unwrap();
    }
    let pre = rel_err(&est, &common::truth(false));
    // measured 1.4e-12 (exact data)
    assert!(pre.iter().all(|e| *e < 1e-11), "pre-capture errors {pre:?}");
    for s in &samples[3000..] {
        est.step(s).unwrap();
    }
    let post = rel_err(&est, &common::truth(true));
    assert!(
        post.iter().all(|e| *e < 1e-11),
        "post-capture errors {post:?}"
    );
}

/// With `[estimator.noise]` on exact data the compensation removes a bias that is not there,
/// so the estimate moves by about B / A: within its own sigma, which is small; through a
/// capture, and held parameters report sigma 0.
#[test]
fn noise_weighting_stays_within_its_sigma_on_exact_data_through_a_capture() {
    let samples = common::samples(6000, Some(3000));
    let mut est = Estimator::new(&common::model_with_noise()).unwrap();
    let within = |est: &Estimator, truth: &[f64]| {
        for (j, id) in est.reported_params().iter().enumerate() {
            let (e, sigma) = (est.estimates()[j] - truth[id.index()], est.sigmas()[j]);
            if sigma > 0.0 {
                // measured |e| / sigma <= 0.06, sigma <= 3.7e-4 of the value
                assert!(e.abs() < 0.3 * sigma, "param {j}: error {e} sigma {sigma}");
                assert!(sigma < 1e-3 * truth[id.index()], "param {j}: sigma {sigma}");
            }
        }
    };
    for s in &samples[..3000] {
        est.step(s).unwrap();
    }
    within(&est, &common::truth(false));
    assert!(est.bias_compensation().unwrap().compensated());
    for s in &samples[3000..] {
        est.step(s).unwrap();
    }
    within(&est, &common::truth(true));
    assert_link1_mass_held(&est);
}

#[test]
fn noise_weighting_and_prefilter_together_are_refused() {
    let mut model = common::model_with_noise();
    model.estimator.prefilter = common::model_with_prefilter().estimator.prefilter;
    let err = Estimator::new(&model).unwrap_err().to_string();
    assert!(
        err.contains("estimator.prefilter and [estimator.noise]"),
        "{err}"
    );
}

#[test]
fn rejected_sample_leaves_state_untouched() {
    let samples = common::samples(200, None);
    let mut clean = Estimator::new(&common::model()).unwrap();
    let mut poisoned = clean.clone();
    for (i, s) in samples.iter().enumerate() {
        clean.step(s).unwrap();
        if i % 10 == 3 {
            let mut bad = *s;
            bad.tau[3] = f64::INFINITY;
            let err = poisoned.step(&bad).unwrap_err();
            assert!(matches!(err, StepError::NonFinite { dof: 3, .. }));
            assert_eq!(err.to_string(), "tau1 = inf is not finite");
            let mut wrong = *s;
            wrong.n_links = 2;
            assert!(matches!(
                poisoned.step(&wrong),
                Err(StepError::LinkCount {
                    got: 2,
                    expected: 3
                })
            ));
        }
        poisoned.step(s).unwrap();
    }
    assert_eq!(clean.estimates(), poisoned.estimates());
    assert_eq!(clean.sigmas(), poisoned.sigmas());
}

/// A sample beyond `[estimator.sensor_range]` is refused like a NaN one: the error names the
/// column, value and key, and the state is as if the sample never came.
#[test]
fn out_of_range_sample_is_refused_and_leaves_state_untouched() {
    let samples = common::samples(200, None);
    let max_rate = samples
        .iter()
        .flat_map(|s| s.dq[3..s.n_dof()].iter().map(|v| v.abs()))
        .fold(0.0, f64::max);
    assert!(max_rate > 0.0);
    let mut model = common::model();
    model.estimator.sensor_range.joint_rate = Some(1.5 * max_rate);
    let mut clean = Estimator::new(&model).unwrap();
    let mut poisoned = clean.clone();
    for (i, s) in samples.iter().enumerate() {
        clean.step(s).unwrap();
        if i % 10 == 3 {
            let mut saturated = *s;
            saturated.dq[4] = -2.0 * max_rate;
            let err = poisoned.step(&saturated).unwrap_err();
            assert!(
                matches!(err, StepError::OutOfRange(v) if v.dof == 4 && v.field == "joint_rate"),
                "{err:?}"
            );
            assert!(
                err.to_string().starts_with("dq2 = -")
                    && err
                        .to_string()
                        .ends_with("(estimator.sensor_range.joint_rate)"),
                "{err}"
            );
        }
        poisoned.step(s).unwrap();
    }
    assert_eq!(clean.estimates(), poisoned.estimates());
    assert_eq!(clean.sigmas(), poisoned.sigmas());
}

#[test]
fn capture_without_post_capture_config_is_an_error() {
    let mut model = common::model();
    model.estimator.post_capture = None;
    let mut est = Estimator::new(&model).unwrap();
    let samples = common::samples(20, Some(10));
    for s in &samples[..10] {
        est.step(s).unwrap();
    }
    est.step(&samples[10]).unwrap();
    est.step(&samples[11]).unwrap();
    assert_eq!(
        est.step(&samples[12]),
        Err(StepError::CaptureWithoutPostCapture)
    );
    assert_eq!(est.phase(), Phase::PreCapture);
}

#[test]
fn non_physical_estimates_are_counted() {
    // tau of the wrong sign makes every mass and inertia come out negative
    let mut samples = common::samples(400, None);
    for s in &mut samples {
        for v in &mut s.tau {
            *v = -*v;
        }
    }
    let mut est = Estimator::new(&common::model()).unwrap();
    let mut last = None;
    for s in &samples {
        last = Some(est.step(s).unwrap());
    }
    let last = last.unwrap();
    assert_eq!(last.non_physical, 8);
    assert!(!last.covariance_reset);
    assert!(est.rls().is_positive_definite());
    let clean = Estimator::new(&common::model()).unwrap();
    assert_eq!(clean.non_physical(), 0);
}

/// Ten minutes at rest with no torque (no excitation at all) between two excited phases,
/// lambda = 0.99: P stays bounded (each variance <= 1e3 p0 / lambda, positive definite), the
/// estimates do not move, and estimation resumes normally afterwards.
#[test]
fn ten_minute_zero_excitation_hold_neither_winds_up_nor_moves_estimates() {
    let model = common::model();
    let cap =
        estimator_core::rls::WINDUP_CAP_FACTOR * model.estimator.p0 / model.estimator.forgetting;
    let moving = common::samples(3000, None);
    let mut est = Estimator::new(&model).unwrap();
    for s in &moving[..1500] {
        est.step(s).unwrap();
    }
    let before = est.estimates().to_vec();
    let mut rest = moving[1499];
    rest.dq = [0.0; shared_types::MAX_DOF];
    rest.ddq = [0.0; shared_types::MAX_DOF];
    rest.tau = [0.0; shared_types::MAX_DOF];
    for i in 0..60_000 {
        rest.t = 15.0 + i as f64 * 0.01;
        est.step(&rest).unwrap();
    }
    assert_eq!(est.estimates(), &before[..]);
    let p = est.rls().covariance();
    for i in 0..est.rls().len() {
        assert!(
            p[(i, i)] <= cap * (1.0 + 1e-12),
            "P[{i},{i}] = {:e}",
            p[(i, i)]
        );
    }
    assert!(est.rls().is_positive_definite());
    assert_eq!(est.rls().covariance_resets(), 0);
    for s in &moving[1500..] {
        est.step(s).unwrap();
    }
    let err = rel_err(&est, &common::truth(false));
    // measured 4.5e-14
    assert!(err.iter().all(|e| *e < 5e-13), "after the hold: {err:?}");
}

/// The CoM of the captured body as an unknown (barycentric parameters): from a wrong guess
/// the mass, the izz about the CoM and the CoM itself converge to the truth, reported in those
/// terms, with sigmas mapped from the first moments.
#[test]
fn an_unknown_com_after_capture_converges_from_a_wrong_guess() {
    let text = common::model_text_with_link3_com_unknown([0.5, 0.0]);
    let model = shared_types::ModelFile::parse(&text, std::path::Path::new("com.toml")).unwrap();
    let samples = common::samples(6000, Some(3000));
    let mut est = Estimator::new(&model).unwrap();
    // the capture takes effect once the gripper bit has held `gripper_debounce_samples` (3)
    let captured = 3000 + 3;
    for s in &samples[..captured] {
        est.step(s).unwrap();
    }
    let reported = est.reported_params().to_vec();
    let slot = |p| {
        reported
            .iter()
            .position(|id| *id == ParamId::new(3, p))
            .unwrap()
    };
    let (cx, cy) = (slot(BodyParam::ComX), slot(BodyParam::ComY));
    // the guess is the reference point; the estimate moves off it from the first sample on
    assert_eq!(est.geometry().com[3], [0.5, 0.0]);
    assert!(est.sigmas()[cx] > 0.0 && est.sigmas()[cy] > 0.0);
    for s in &samples[captured..] {
        est.step(s).unwrap();
    }
    let mut truth = common::truth(true);
    truth[ParamId::new(3, BodyParam::ComX).index()] = 0.9;
    truth[ParamId::new(3, BodyParam::ComY).index()] = 0.3;
    let err = rel_err(&est, &truth);
    // measured below 1e-9 (exact data)
    assert!(err.iter().all(|e| *e < 1e-8), "post-capture errors {err:?}");
    assert_eq!(est.non_physical(), 0);
    for j in [cx, cy, slot(BodyParam::Izz)] {
        assert!(est.sigmas()[j] > 0.0 && est.sigmas()[j] < 1e-6, "sigma {j}");
    }
}

/// A set of unknowns no motion identifies (link2's and link3's CoM unknown together: a point
/// mass at joint 3 belongs to either) is refused naming the combination; one CoM alone is not.
#[test]
fn an_unidentifiable_set_of_unknowns_is_refused_naming_the_combination() {
    let pre = "estimate = [\"base.mass\", \"base.izz\", \"link1.mass\", \"link1.izz\", \
               \"link2.mass\", \"link2.izz\", \"link3.mass\", \"link3.izz\"]";
    let text = common::MODEL.replace(
        pre,
        "estimate = [\"link2.mass\", \"link2.izz\", \"link2.com_x\", \"link2.com_y\", \
         \"link3.mass\", \"link3.izz\", \"link3.com_x\", \"link3.com_y\"]",
    );
    let model = shared_types::ModelFile::parse(&text, std::path::Path::new("u.toml")).unwrap();
    let e = Estimator::new(&model).unwrap_err().to_string();
    assert!(
        e.contains("estimator.estimate")
            && e.contains("link2.mass")
            && e.contains("link3.mass")
            && e.contains("no motion can identify"),
        "{e}"
    );
    let one = common::MODEL.replace(
        pre,
        "estimate = [\"link2.mass\", \"link2.izz\", \"link3.mass\", \"link3.izz\", \
         \"link3.com_x\", \"link3.com_y\"]",
    );
    let model = shared_types::ModelFile::parse(&one, std::path::Path::new("o.toml")).unwrap();
    assert!(Estimator::new(&model).is_ok());
}

/// Excitation online: a robot at rest with no force gives exact, consistent equations (0 = 0)
/// and so a residual-based sigma of 0, yet teaches nothing: every unknown stays flagged not
/// excited. The well-excited stream leaves none flagged.
#[test]
fn unexcited_parameters_are_flagged_and_excited_ones_are_not() {
    let model = common::model();
    let mut est = Estimator::new(&model).unwrap();
    let n = est.reported_params().len();
    let all = (1u64 << n) - 1;
    assert_eq!(est.not_excited_mask(), all);
    let mut rest = shared_types::Sample::zeroed(3);
    for i in 0..1000 {
        rest.t = i as f64 * 0.01;
        let report = est.step(&rest).unwrap();
        assert_eq!(report.not_excited, n);
    }
    assert_eq!(est.not_excited_mask(), all);
    assert!(est.sigmas().iter().all(|s| *s == 0.0));

    let samples = common::samples(3000, None);
    let mut est = Estimator::new(&model).unwrap();
    let mut first_excited = None;
    for (i, s) in samples.iter().enumerate() {
        if est.step(s).unwrap().not_excited == 0 && first_excited.is_none() {
            first_excited = Some(i);
        }
    }
    assert_eq!(est.not_excited_mask(), 0);
    // every parameter excited within the first samples (the prior share drops below 0.5)
    assert!(first_excited.is_some_and(|i| i < 300), "{first_excited:?}");
}

/// A base that only translates, joints fixed: no body ever turns, so no izz enters the
/// equations, while the joint torques that carry the arm along inform every mass. Each izz is
/// flagged not excited (the data leave it to the prior, however exact they are), every mass
/// is cleared, and the unexcited combinations are exactly the izz directions.
#[test]
fn a_translation_only_motion_leaves_every_izz_not_excited_and_clears_the_masses() {
    use shared_types::{BodyParam, BASE_DOF};
    let model = common::model();
    let g = model.robot.geometry();
    let truth = common::truth(false);
    let mut reg = estimator_core::regressor::Regressor::new();
    let mut est = Estimator::new(&model).unwrap();
    for i in 0..3000 {
        let t = i as f64 * 0.01;
        let mut s = shared_types::Sample::zeroed(3);
        s.t = t;
        for (d, w) in [(0, 0.9), (1, 1.3)] {
            s.q[d] = 0.2 * (w * t).sin();
            s.dq[d] = 0.2 * w * (w * t).cos();
            s.ddq[d] = -0.2 * w * w * (w * t).sin();
        }
        s.q[2] = 0.3;
        for k in 0..3 {
            s.q[BASE_DOF + k] = 0.4 + 0.2 * k as f64;
        }
        reg.build(&g, &s);
        reg.generalized_forces(&truth, &mut s.tau);
        est.step(&s).unwrap();
    }
    let mask = est.not_excited_mask();
    for (i, id) in est.reported_params().iter().enumerate() {
        let flagged = mask >> i & 1 == 1;
        assert_eq!(
            flagged,
            id.param == BodyParam::Izz,
            "{id:?}: mask {mask:#x}"
        );
    }
    let combos = est.unexcited_combinations();
    assert_eq!(combos.len(), 4, "{combos:?}");
    let izz: Vec<usize> = (0..4)
        .map(|k| shared_types::ParamId::new(k, BodyParam::Izz).index())
        .collect();
    for (share, direction) in &combos {
        assert!(*share > 0.99, "{share}");
        let on_izz: f64 = direction
            .iter()
            .filter(|(c, _)| izz.contains(c))
            .map(|(_, a)| a * a)
            .sum();
        assert!((on_izz - 1.0).abs() < 1e-9, "{direction:?}");
    }
}

/// The `Estimator` is moved by value (`new`, `from_checkpoint`, embedders' threads): its large
/// workspaces (noise weighting, the trajectory window) live behind a `Box` allocated in `new`,
/// so it fits comfortably on a small thread stack. (It once grew to 195 KiB and overflowed a
/// 2 MiB test thread in a debug build when restored from a checkpoint.)
#[test]
fn the_estimator_is_small_enough_to_move_on_a_thread_stack() {
    let size = std::mem::size_of::<Estimator>();
    assert!(size < 96 * 1024, "Estimator is {size} bytes");
}
