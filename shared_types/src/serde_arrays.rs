//! Deserializers for fixed-length float arrays (`com = [x, y]`, `velocity = [vx, vy, w]`) that
//! reject a wrong number of elements. serde's `[f64; N]` over toml 0.8 silently drops extra
//! elements (`com = [1.0, 2.0, 3.0]` read as `[1.0, 2.0]`); found by `tests/prop_model.rs`.
//! Use with `#[serde(deserialize_with = "...")]` (plus `default` on optional fields).

use serde::de::{Deserialize, Deserializer, Error};
use std::collections::BTreeMap;

fn exact<E: Error, const N: usize>(v: Vec<f64>) -> Result<[f64; N], E> {
    let len = v.len();
    v.try_into()
        .map_err(|_| E::invalid_length(len, &format!("an array of exactly {N} numbers").as_str()))
}

/// `[f64; N]`, exactly N elements.
pub fn array<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    exact(Vec::<f64>::deserialize(d)?)
}

/// `Option<[f64; N]>`, exactly N elements when given.
pub fn option_array<'de, D: Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<Option<[f64; N]>, D::Error> {
    Option::<Vec<f64>>::deserialize(d)?.map(exact).transpose()
}

/// `BTreeMap<String, [f64; N]>`, exactly N elements in every entry.
pub fn map_array<'de, D: Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<BTreeMap<String, [f64; N]>, D::Error> {
    BTreeMap::<String, Vec<f64>>::deserialize(d)?
        .into_iter()
        .map(|(k, v)| Ok((k, exact(v)?)))
        .collect()
}
