//! A restored checkpoint continues bit for bit where the original left off; checkpoints of
//! another model, another layout or corrupted bytes are refused with a clear error.

mod common;

#[path = "../benches/support/baselines.rs"]
mod baselines;

use estimator_core::checkpoint::{self, model_fingerprint, CheckpointError, CHECKPOINT_CAPACITY};
use estimator_core::{Estimator, Phase};

#[test]
fn restored_estimator_continues_bit_identically_before_and_after_capture() {
    // with link3's CoM unknown after the capture: its RLS prior is scaled to the body's size
    // (not in the checkpoint, re-derived on restore)
    // a guess 0.6 m off, 1.53 m from the origin: L^2 = 2.34
    let com = common::model_text_with_link3_com_unknown([1.5, 0.3]);
    assert!(com.contains("[1.5, 0.3]"));
    let com = shared_types::ModelFile::parse(&com, std::path::Path::new("com.toml")).unwrap();
    for model in [
        common::model(),
        common::model_with_prefilter(),
        common::model_with_noise(),
        com,
    ] {
        resume_bit_identically(&model);
    }
}

fn resume_bit_identically(model: &shared_types::ModelFile) {
    let model = model.clone();
    let fp = model_fingerprint(&model);
    let samples = common::samples(3000, Some(1500));
    // 100: the forgotten prior not yet at the windup cap (its variance is re-derived on restore)
    for cut in [100, 700, 1600, 2200] {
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
        let com_unknown = restored
            .unknown()
            .iter()
            .any(|&c| shared_types::ParamId::from_index(c).param.is_com());
        let scaled = (0..restored.rls().len()).any(|j| restored.rls().prior_scale(j) != 1.0);
        assert_eq!(scaled, com_unknown && model.estimator.noise.is_none());
        for s in &samples[cut..] {
            original.step(s).unwrap();
            restored.step(s).unwrap();
            assert_eq!(original.estimates(), restored.estimates());
            assert_eq!(original.sigmas(), restored.sigmas());
            assert_eq!(original.not_excited_mask(), restored.not_excited_mask());
            for j in 0..original.rls().len() {
                let (a, b) = (
                    original.rls().prior_variance(j),
                    restored.rls().prior_variance(j),
                );
                assert!(
                    (a - b).abs() <= 1e-9 * a,
                    "cut {cut}: prior variance {a} vs {b}"
                );
                assert_eq!(original.rls().prior_scale(j), restored.rls().prior_scale(j));
            }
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
    assert!(matches!(err, CheckpointError::Corrupt { .. }), "{err}");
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

/// A small checkpoint (2 links, pre-capture) and its model.
fn small() -> (shared_types::ModelFile, Estimator, Vec<u8>) {
    let model = common::model();
    let mut est = Estimator::new(&model).unwrap();
    for s in &common::samples(20, None) {
        est.step(s).unwrap();
    }
    let mut buf = [0u8; CHECKPOINT_CAPACITY];
    let bytes = est
        .encode_checkpoint(model_fingerprint(&model), 19, 0.19, &mut buf)
        .unwrap()
        .to_vec();
    (model, est, bytes)
}

#[test]
fn every_single_bit_flip_is_refused() {
    let (model, _, bytes) = small();
    assert!(Estimator::from_checkpoint(&model, &bytes).is_ok());
    for bit in 0..bytes.len() * 8 {
        let mut b = bytes.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        match Estimator::from_checkpoint(&model, &b) {
            Err(CheckpointError::Corrupt { .. }) => {}
            // a flip in the version varint that reads as an older version is told as such
            Err(CheckpointError::Version { found }) if bit < 8 => assert!(found < 5),
            other => panic!("bit {bit}: {:?}", other.map(|(_, c)| c.tick)),
        }
    }
}

#[test]
fn every_truncation_is_refused() {
    let (model, _, bytes) = small();
    for len in 0..bytes.len() {
        let err = Estimator::from_checkpoint(&model, &bytes[..len]).unwrap_err();
        assert!(
            matches!(
                err,
                CheckpointError::Truncated { .. } | CheckpointError::Corrupt { .. }
            ),
            "{len}: {err}"
        );
    }
    let err = Estimator::from_checkpoint(&model, &bytes[..2]).unwrap_err();
    assert!(err.to_string().contains("truncated: 2 bytes"), "{err}");
}

/// Replaces the first occurrence of `from` (8 bytes of an f64) in the payload and re-seals the
/// CRC: a state that passes the integrity check but holds a bad value.
fn reseal_with(bytes: &[u8], from: f64, to: f64) -> Vec<u8> {
    let mut payload = bytes[..bytes.len() - checkpoint::CRC_LEN].to_vec();
    let at = payload
        .windows(8)
        .position(|w| w == from.to_le_bytes())
        .expect("value in the payload");
    payload[at..at + 8].copy_from_slice(&to.to_le_bytes());
    let crc = crc32fast::hash(&payload);
    payload.extend_from_slice(&crc.to_le_bytes());
    payload
}

#[test]
fn non_finite_values_and_a_non_positive_d_are_refused_with_their_field() {
    let (model, est, bytes) = small();
    let theta0 = est.rls().state().theta[0];
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let err = Estimator::from_checkpoint(&model, &reseal_with(&bytes, theta0, bad))
            .unwrap_err()
            .to_string();
        assert!(err.contains("must be finite"), "{err}");
    }
    let d0 = est.rls().state().d[0];
    for bad in [0.0, -1.0, -0.0, f64::NAN] {
        let err = Estimator::from_checkpoint(&model, &reseal_with(&bytes, d0, bad))
            .unwrap_err()
            .to_string();
        assert!(err.contains("rls_d[0] = "), "{bad}: {err}");
    }
    // bytes after the payload, with a valid CRC over all of them
    let mut long = bytes[..bytes.len() - checkpoint::CRC_LEN].to_vec();
    long.push(0);
    let crc = crc32fast::hash(&long);
    long.extend_from_slice(&crc.to_le_bytes());
    let err = Estimator::from_checkpoint(&model, &long).unwrap_err();
    assert!(matches!(err, CheckpointError::Trailing(1)), "{err}");
}

#[test]
fn an_error_in_a_file_names_the_file() {
    let (model, _, bytes) = small();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("estimator.ckpt");
    let mut b = bytes.clone();
    b[10] ^= 4;
    checkpoint::write_atomic(&path, &b).unwrap();
    let err = Estimator::from_checkpoint(&model, &checkpoint::read(&path).unwrap())
        .unwrap_err()
        .in_file(&path)
        .to_string();
    assert!(
        err.starts_with(&format!("checkpoint {}: corrupted: CRC-32", path.display())),
        "{err}"
    );
}

mod arbitrary {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Any bytes: an error, never a panic, never an estimator.
        #[test]
        fn arbitrary_bytes_are_refused(bytes in prop::collection::vec(any::<u8>(), 0..2000)) {
            let model = common::model();
            prop_assert!(Estimator::from_checkpoint(&model, &bytes).is_err());
        }

        /// 1-8 random edits (overwrite, insert, delete) of a valid checkpoint: refused.
        #[test]
        fn edited_checkpoints_are_refused(
            edits in prop::collection::vec((0u8..3, any::<prop::sample::Index>(), any::<u8>()), 1..8),
        ) {
            let (model, _, bytes) = small();
            let mut b = bytes.clone();
            for (kind, at, v) in edits {
                let i = at.index(b.len().max(1));
                match kind {
                    0 if !b.is_empty() => b[i] = v,
                    1 => b.insert(i.min(b.len()), v),
                    _ if !b.is_empty() => { b.remove(i); }
                    _ => {}
                }
            }
            prop_assume!(b != bytes);
            prop_assert!(Estimator::from_checkpoint(&model, &b).is_err());
        }
    }
}
