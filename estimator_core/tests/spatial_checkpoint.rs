//! The spatial estimator's checkpoint and gripper debounce: a restored estimator continues bit
//! for bit where the original left off (before and after the capture, with and without
//! `[estimator.noise]`, in the middle of a run of the gripper bit); a checkpoint of the other
//! robot kind, another model or corrupted bytes is refused; a bouncing gripper gives one capture.

mod common;
mod spatial_common;

use estimator_core::checkpoint::{self, model_fingerprint, CheckpointError, CHECKPOINT_CAPACITY};
use estimator_core::spatial::checkpoint::{spatial_model_fingerprint, SPATIAL_CHECKPOINT_CAPACITY};
use estimator_core::spatial::SpatialEstimator;
use estimator_core::Estimator;
use shared_types::spatial::{SpatialModelFile, SpatialSample};
use std::path::Path;

/// The small spatial scenario (2 joints, capture at 4 s = sample 400, 801 samples) and its
/// prior model.
fn small() -> (SpatialModelFile, Vec<SpatialSample>) {
    let sc = spatial_common::small_scenario();
    let (samples, _) = spatial_common::simulated(&sc);
    (sc.prior_model, samples)
}

fn with_noise(mut model: SpatialModelFile) -> SpatialModelFile {
    model.estimator.noise = Some(shared_types::NoiseConfig {
        q: 1e-4,
        dq: 1e-4,
        ddq: 1e-4,
        attitude: Some(2e-4),
    });
    model
}

fn encode(est: &SpatialEstimator, model: &SpatialModelFile, tick: u64, t: f64) -> Vec<u8> {
    use estimator_core::checkpoint::EncodeCheckpoint;
    let mut buf = vec![0u8; SPATIAL_CHECKPOINT_CAPACITY];
    est.encode_checkpoint(spatial_model_fingerprint(model), tick, t, &mut buf)
        .unwrap()
        .to_vec()
}

#[test]
fn a_restored_spatial_estimator_continues_bit_identically_before_and_after_capture() {
    let (model, samples) = small();
    let first_closed = samples.iter().position(|s| s.gripper).unwrap();
    for model in [model.clone(), with_noise(model)] {
        // before; in the middle of the debounce run (1 closed sample taken); after the capture
        for cut in [150, first_closed + 1, first_closed + 200] {
            let mut original = SpatialEstimator::new(&model).unwrap();
            for s in &samples[..cut] {
                original.step(s).unwrap();
            }
            let bytes = encode(&original, &model, cut as u64 - 1, samples[cut - 1].t);
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("estimator.ckpt");
            checkpoint::write_atomic(&path, &bytes).unwrap();
            let (mut restored, c) =
                SpatialEstimator::from_checkpoint(&model, &checkpoint::read(&path).unwrap())
                    .unwrap();
            assert_eq!(c.tick, cut as u64 - 1);
            assert_eq!(c.t, samples[cut - 1].t);
            assert_eq!(restored.is_post_capture(), original.is_post_capture());
            assert_eq!(restored.is_post_capture(), cut > first_closed + 2);
            assert_eq!(restored.gripper_run(), original.gripper_run());
            assert_eq!(restored.estimates(), original.estimates());
            assert_eq!(restored.sigmas(), original.sigmas());
            for (i, s) in samples[cut..].iter().enumerate() {
                let a = original.step(s).unwrap();
                let b = restored.step(s).unwrap();
                assert_eq!(a, b, "cut {cut}, sample {}", cut + i);
                assert_eq!(original.estimates(), restored.estimates(), "cut {cut}");
                assert_eq!(original.sigmas(), restored.sigmas(), "cut {cut}");
            }
            assert!(restored.is_post_capture());
        }
    }
}

#[test]
fn a_checkpoint_of_the_other_robot_kind_is_refused_naming_the_file() {
    let (model, samples) = small();
    let mut spatial = SpatialEstimator::new(&model).unwrap();
    spatial.step(&samples[0]).unwrap();
    let spatial_bytes = encode(&spatial, &model, 0, samples[0].t);
    // the planar tests' model (any planar model does)
    let planar_model = common::model();
    let planar = Estimator::new(&planar_model).unwrap();
    let mut buf = [0u8; CHECKPOINT_CAPACITY];
    let planar_bytes = planar
        .encode_checkpoint(model_fingerprint(&planar_model), 0, 0.0, &mut buf)
        .unwrap()
        .to_vec();
    let path = Path::new("/run/estimator.ckpt");

    let err = SpatialEstimator::from_checkpoint(&model, &planar_bytes).unwrap_err();
    assert!(
        !err.is_defect(),
        "an operator's mistake, not a defect: {err}"
    );
    let text = err.in_file(path).to_string();
    assert_eq!(
        text,
        "checkpoint /run/estimator.ckpt: written by the planar robot estimator, but this model \
         is a spatial robot (kind = \"spatial\"): a checkpoint of another robot kind is never \
         restored"
    );
    let err = Estimator::from_checkpoint(&planar_model, &spatial_bytes).unwrap_err();
    assert!(
        matches!(err, CheckpointError::WrongKind { .. }) && !err.is_defect(),
        "{err}"
    );
    assert!(err
        .to_string()
        .contains("written by the spatial robot estimator"));

    // another spatial model: refused as such, not a defect
    let mut other = model.clone();
    other.estimator.forgetting = 0.98;
    let err = SpatialEstimator::from_checkpoint(&other, &spatial_bytes).unwrap_err();
    assert!(
        matches!(err, CheckpointError::WrongModel { .. }) && !err.is_defect(),
        "{err}"
    );
}

#[test]
fn corrupted_truncated_and_bad_valued_spatial_checkpoints_are_refused_as_defects() {
    let (model, samples) = small();
    let mut est = SpatialEstimator::new(&with_noise(model.clone())).unwrap();
    let model = with_noise(model);
    for s in &samples[..30] {
        est.step(s).unwrap();
    }
    let bytes = encode(&est, &model, 29, samples[29].t);
    assert!(SpatialEstimator::from_checkpoint(&model, &bytes).is_ok());
    // a flipped bit every 7 bits (the payload is large)
    for bit in (0..bytes.len() * 8).step_by(7) {
        let mut b = bytes.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        let err = SpatialEstimator::from_checkpoint(&model, &b)
            .map(|_| ())
            .unwrap_err();
        assert!(err.is_defect(), "bit {bit}: {err}");
    }
    for len in (0..bytes.len()).step_by(97) {
        let err = SpatialEstimator::from_checkpoint(&model, &bytes[..len])
            .map(|_| ())
            .unwrap_err();
        assert!(err.is_defect(), "{len}: {err}");
    }
    // a NaN among the values in use, re-sealed with a valid CRC
    let mut payload = bytes[..bytes.len() - checkpoint::CRC_LEN].to_vec();
    let v = est.all_values()[3].to_le_bytes();
    let at = payload.windows(8).position(|w| w == v).unwrap();
    payload[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    let crc = crc32fast::hash(&payload);
    payload.extend_from_slice(&crc.to_le_bytes());
    let err = SpatialEstimator::from_checkpoint(&model, &payload)
        .map(|_| ())
        .unwrap_err();
    assert!(
        err.is_defect() && err.to_string().contains("must be finite"),
        "{err}"
    );
}

#[test]
fn a_bouncing_gripper_in_a_spatial_log_gives_one_capture() {
    let (model, clean) = small();
    assert_eq!(model.estimator.gripper_debounce_samples, 3);
    let first_closed = clean.iter().position(|s| s.gripper).unwrap();
    // contact bounces before the capture: runs of 1 and 2 closed samples
    let bounced = [first_closed - 40, first_closed - 20, first_closed - 19];
    let mut samples = clean.clone();
    for &i in &bounced {
        samples[i].gripper = true;
    }
    let mut est = SpatialEstimator::new(&model).unwrap();
    // the same log without the bounced samples (not taken in) and the capture's first two
    // closed samples (pending), captured at its first closed sample (debounce 1)
    let mut undebounced = model.clone();
    undebounced.estimator.gripper_debounce_samples = 1;
    let mut reference = SpatialEstimator::new(&undebounced).unwrap();
    let mut captures = Vec::new();
    for (i, s) in samples.iter().enumerate() {
        let r = est.step(s).unwrap();
        let pending = bounced.contains(&i) || i == first_closed || i == first_closed + 1;
        assert_eq!(r.gripper_pending, pending, "sample {i}");
        if r.captured {
            captures.push(i);
        }
        if !pending {
            reference.step(s).unwrap();
        }
    }
    assert_eq!(captures, [first_closed + 2]);
    assert_eq!(est.gripper_glitches(), 2);
    assert!(est.is_post_capture());
    assert_eq!(est.estimates(), reference.estimates());
    assert_eq!(est.sigmas(), reference.sigmas());
}

#[test]
fn the_debounce_is_read_validated_and_written_back() {
    let (model, _) = small();
    let text = model.to_toml();
    assert!(!text.contains("gripper_debounce_samples"), "{text}");
    let five = text.replace(
        "forgetting = ",
        "gripper_debounce_samples = 5\nforgetting = ",
    );
    let m = SpatialModelFile::parse(&five, Path::new("m.toml")).unwrap();
    assert_eq!(m.estimator.gripper_debounce_samples, 5);
    assert!(m.to_toml().contains("gripper_debounce_samples = 5"));
    for bad in ["0", "1001"] {
        let t = text.replace(
            "forgetting = ",
            &format!("gripper_debounce_samples = {bad}\nforgetting = "),
        );
        let e = SpatialModelFile::parse(&t, Path::new("m.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!(
                "estimator.gripper_debounce_samples = {bad}: must be in 1..=1000"
            )),
            "{e}"
        );
    }
}

/// `method = "trajectory"`: a checkpoint carries the fit's estimates and phase; the restored
/// fit starts over from them (its window is not saved, as for planar robots) and ends within
/// 3 of its own sigmas of the uninterrupted one.
#[test]
fn a_restored_spatial_trajectory_fit_restarts_from_the_saved_estimates() {
    let (mut model, samples) = small();
    model.estimator.method = shared_types::EstimationMethod::Trajectory;
    let model = with_noise(model);
    let first_closed = samples.iter().position(|s| s.gripper).unwrap();
    for cut in [300, first_closed + 150] {
        let mut original = SpatialEstimator::new(&model).unwrap();
        for s in &samples[..cut] {
            original.step(s).unwrap();
        }
        let bytes = encode(&original, &model, cut as u64 - 1, samples[cut - 1].t);
        let (mut restored, _) = SpatialEstimator::from_checkpoint(&model, &bytes).unwrap();
        assert_eq!(restored.is_post_capture(), original.is_post_capture());
        assert_eq!(restored.all_values(), original.all_values(), "cut {cut}");
        assert_eq!(restored.estimates(), original.estimates(), "cut {cut}");
        for s in &samples[cut..] {
            original.step(s).unwrap();
            restored.step(s).unwrap();
        }
        // the restored fit has fewer samples: it agrees within its own sigma
        let sigmas = restored.sigmas();
        for ((a, b), sd) in original
            .estimates()
            .iter()
            .zip(restored.estimates())
            .zip(sigmas)
        {
            assert!(
                sd.is_finite() && (a - b).abs() <= 3.0 * sd,
                "cut {cut}: uninterrupted {a}, restored {b}, restored sigma {sd}"
            );
        }
    }
}
