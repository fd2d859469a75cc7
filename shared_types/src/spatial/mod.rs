//! Spatial (3-D) robots (INTERFACE.md, Extensions, "Spatial (3-D) robots"): a floating base
//! with a unit-quaternion attitude and a serial chain of revolute joints with arbitrary axes,
//! ten inertia parameters per body. The planar types elsewhere in this crate are unchanged; a
//! model file is spatial when it says `kind = "spatial"` ([`model_kind`]).

pub mod model;
pub mod params;
pub mod sample_log;

pub use model::*;
pub use params::*;
pub use sample_log::*;

/// Largest number of revolute joints of a spatial chain (a 7-joint arm).
pub const SPATIAL_MAX_LINKS: usize = 7;
/// Base plus links.
pub const SPATIAL_MAX_BODIES: usize = SPATIAL_MAX_LINKS + 1;
/// Rates of the floating base: v (3, inertial) and w (3, base axes).
pub const SPATIAL_BASE_DOF: usize = 6;
/// Coordinates of the floating base: position (3) and unit quaternion (4).
pub const SPATIAL_BASE_COORDS: usize = 7;
/// Largest number of rates / generalized forces.
pub const SPATIAL_MAX_DOF: usize = SPATIAL_BASE_DOF + SPATIAL_MAX_LINKS;
/// Largest number of coordinates.
pub const SPATIAL_MAX_COORDS: usize = SPATIAL_BASE_COORDS + SPATIAL_MAX_LINKS;

/// Which kind of robot a model file describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// The planar robot of INTERFACE.md (no `kind` key).
    Planar,
    /// `kind = "spatial"`.
    Spatial,
}

/// The `kind` of a model file's TOML text; an unknown kind or a TOML syntax error is an error
/// message (the caller adds the file name).
pub fn model_kind(text: &str) -> Result<ModelKind, String> {
    let value: toml::Table = toml::from_str(text).map_err(|e| e.to_string().trim().to_string())?;
    match value.get("kind") {
        None => Ok(ModelKind::Planar),
        Some(toml::Value::String(s)) if s == "spatial" => Ok(ModelKind::Spatial),
        Some(other) => Err(format!(
            "kind = {other}: must be \"spatial\" (or absent for a planar robot)"
        )),
    }
}
