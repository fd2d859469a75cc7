//! Strategies shared by the parser property tests (also included by `sensor_sim/tests` through
//! `#[path]`): floats spread over every binade, subnormals, signed zeros and the exact limits.

#![allow(dead_code)]

use proptest::prelude::*;

const MANTISSA: u64 = (1 << 52) - 1;

/// Positive finite f64 in (0, max], every binade equally likely, plus the edge values.
pub fn pos_upto(max: f64) -> BoxedStrategy<f64> {
    let max_exp = (max.to_bits() >> 52) & 0x7ff;
    prop_oneof![
        1 => Just(f64::from_bits(1)), // smallest subnormal
        1 => Just(f64::MIN_POSITIVE),
        1 => Just(max),
        1 => Just(1.0),
        8 => (0..=max_exp, any::<u64>()).prop_map(move |(e, m)| {
            let v = f64::from_bits((e << 52) | (m & MANTISSA));
            if v == 0.0 {
                f64::from_bits(1)
            } else {
                v.min(max)
            }
        }),
    ]
    .boxed()
}

/// Finite f64 in [-max, max]: both zeros, subnormals, the limits, every binade.
pub fn signed_upto(max: f64) -> BoxedStrategy<f64> {
    prop_oneof![
        1 => Just(0.0),
        1 => Just(-0.0),
        1 => Just(-max),
        10 => (pos_upto(max), any::<bool>()).prop_map(|(v, neg)| if neg { -v } else { v }),
    ]
    .boxed()
}

/// Values no parser may accept where a finite bounded number is expected (TOML spelling).
pub const BAD_TOML_NUMBERS: &[&str] = &["nan", "inf", "-inf", "+nan", "1e300", "-1e300"];

/// 256 cases (a few seconds in CI); `PROPTEST_CASES=100000` for a longer local hunt.
pub fn cases() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(256),
        ..ProptestConfig::default()
    }
}

/// A valid file's random byte edits for the never-panics tests: 1 to 7 of (where, byte, what:
/// 0 insert, 1 remove, else replace).
pub fn byte_edits() -> impl Strategy<Value = Vec<(prop::sample::Index, u8, u8)>> {
    prop::collection::vec((any::<prop::sample::Index>(), any::<u8>(), 0..3u8), 1..8)
}

/// `bytes` with `edits` ([`byte_edits`]) applied in order; a removal or replacement past the
/// end does nothing.
pub fn edited(mut bytes: Vec<u8>, edits: &[(prop::sample::Index, u8, u8)]) -> Vec<u8> {
    for &(at, b, op) in edits {
        let i = at.index(bytes.len() + 1);
        match op {
            0 => bytes.insert(i, b),
            1 if i < bytes.len() => {
                bytes.remove(i);
            }
            _ if i < bytes.len() => bytes[i] = b,
            _ => {}
        }
    }
    bytes
}
