//! A restored checkpoint continues bit for bit where the original left off; checkpoints of
//! another model, another layout or corrupted bytes are refused with a clear error.

mod common;

#[path = "../benches/support/baselines.rs"]
mod baselines;

use estimator_core::checkpoint::{self, model_fingerprint, CheckpointError, CHECKPOINT_CAPACITY};
use estimator_core::{Estimator, Phase};

#[test]
fn restored_estimator_continues_bit_identically_before_and_after_capture() {
    for model in [
        common::model(),
        common::model_with_prefilter(),
        common::model_with_noise(),
    ] {
        resume_bit_identically(&model);
    }
}

fn resume_bit_identically(model: &shared_types::ModelFile) {
    let model = model.clone();
    let fp = model_fingerprint(&model);
    let samples = common::samples(3000, Some(1500));
    for cut in [700, 2200] {
        let mut original = Estimator::new(&model).unwrap();
        for s in &samples[..cut] {
            original.step(s).unwrap();
        }
        let mut buf = [0u8; CHECKPOINT_CAPACITY];
        let bytes = original
            .encode_checkpoint(fp, cut as u64 - 1, samples[cut - 1].t, &mut buf)
            .unwrap()
            .to_vec();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("estimator.ckpt");
        checkpoint::write_atomic(&path, &bytes).unwrap();
        let (mut restored, c) =
            Estimator::from_checkpoint(&model, &checkpoint::read(&path).unwrap()).unwrap();
        assert_eq!(c.tick, cut as u64 - 1);
        assert_eq!(restored.phase(), original.phase());
        assert_eq!(restored.phase() == Phase::PostCapture, cut > 1500);
        for s in &samples[cut..] {
            original.step(s).unwrap();
            restored.step(s).unwrap();
            assert_eq!(original.estimates(), restored.estimates());
            assert_eq!(original.sigmas(), restored.sigmas());
        }
    }
}

#[test]
fn refuses_another_model_another_version_and_garbage() {
    let model = common::model();
    let est = Estimator::new(&model).unwrap();
    let mut buf = [0u8; CHECKPOINT_CAPACITY];
    let bytes = est
        .encode_checkpoint(model_fingerprint(&model), 0, 0.0, &mut buf)
        .unwrap()
        .to_vec();

    let mut other = model.clone();
    other.estimator.forgetting = 0.98;
    let err = Estimator::from_checkpoint(&other, &bytes).unwrap_err();
    assert!(matches!(err, CheckpointError::WrongModel { .. }), "{err}");

    let mut old = bytes.clone();
    old[0] = 0; // version varint
    let err = Estimator::from_checkpoint(&model, &old).unwrap_err();
    assert!(err.to_string().contains("layout version 0"), "{err}");

    let err = Estimator::from_checkpoint(&model, &bytes[..bytes.len() / 2]).unwrap_err();
    assert!(matches!(err, CheckpointError::Decode(_)), "{err}");
}

/// The largest state fits the fixed checkpoint buffer: 8 links, all 18 parameters unknown,
/// with the noise weighting's accumulators.
#[test]
fn the_largest_noise_weighted_state_fits_the_buffer() {
    let mut model = baselines::robot(8, baselines::Unknowns::All);
    model.estimator.noise = common::model_with_noise().estimator.noise;
    let mut est = Estimator::new(&model).unwrap();
    for s in &baselines::samples(&model, 50) {
        est.step(s).unwrap();
    }
    let mut buf = [0u8; CHECKPOINT_CAPACITY];
    let fp = model_fingerprint(&model);
    let len = est.encode_checkpoint(fp, 49, 0.49, &mut buf).unwrap().len();
    assert!(len > 10_000 && len <= CHECKPOINT_CAPACITY, "{len} bytes");
    let (restored, _) = Estimator::from_checkpoint(&model, &buf[..len]).unwrap();
    assert_eq!(restored.estimates(), est.estimates());
    assert_eq!(restored.sigmas(), est.sigmas());
}
