//! The ten inertia parameters of a spatial body, in two forms with the same order:
//! - reported (model files, `estimate` lists, estimates.csv): mass, CoM, inertia about the CoM;
//! - barycentric (the regressor's columns, linear in the dynamics): mass m, first moment
//!   h = m c, inertia about the body frame origin I_O = I_C + m (|c|^2 1 - c c').
//!
//! Inertia components are tensor elements, `[I00, I11, I22, I01, I02, I12]` with
//! `I01 = -integral x y dm` (MuJoCo / URDF).

use super::SPATIAL_MAX_BODIES;
use std::fmt;

/// One parameter of a spatial body (reported form; the barycentric column at the same offset
/// is `m`, `m c_x`, .., `I_O,xx`, ..).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum SpatialParam {
    Mass = 0,
    ComX = 1,
    ComY = 2,
    ComZ = 3,
    Ixx = 4,
    Iyy = 5,
    Izz = 6,
    Ixy = 7,
    Ixz = 8,
    Iyz = 9,
}

impl SpatialParam {
    pub const ALL: [SpatialParam; 10] = [
        SpatialParam::Mass,
        SpatialParam::ComX,
        SpatialParam::ComY,
        SpatialParam::ComZ,
        SpatialParam::Ixx,
        SpatialParam::Iyy,
        SpatialParam::Izz,
        SpatialParam::Ixy,
        SpatialParam::Ixz,
        SpatialParam::Iyz,
    ];

    /// The name in model files and CSV headers (`link7.com_x`, `base.ixy`).
    pub const fn name(self) -> &'static str {
        match self {
            SpatialParam::Mass => "mass",
            SpatialParam::ComX => "com_x",
            SpatialParam::ComY => "com_y",
            SpatialParam::ComZ => "com_z",
            SpatialParam::Ixx => "ixx",
            SpatialParam::Iyy => "iyy",
            SpatialParam::Izz => "izz",
            SpatialParam::Ixy => "ixy",
            SpatialParam::Ixz => "ixz",
            SpatialParam::Iyz => "iyz",
        }
    }

    /// The barycentric column at the same offset, for reports of regressor directions.
    pub const fn barycentric_name(self) -> &'static str {
        match self {
            SpatialParam::Mass => "m",
            SpatialParam::ComX => "m*com_x",
            SpatialParam::ComY => "m*com_y",
            SpatialParam::ComZ => "m*com_z",
            SpatialParam::Ixx => "ixx_O",
            SpatialParam::Iyy => "iyy_O",
            SpatialParam::Izz => "izz_O",
            SpatialParam::Ixy => "ixy_O",
            SpatialParam::Ixz => "ixz_O",
            SpatialParam::Iyz => "iyz_O",
        }
    }

    pub fn from_name(name: &str) -> Option<SpatialParam> {
        SpatialParam::ALL.into_iter().find(|p| p.name() == name)
    }

    pub const fn offset(self) -> usize {
        self as usize
    }

    /// Mass and inertia entries must be positive (the CoM and products may have any sign).
    pub const fn is_com(self) -> bool {
        matches!(
            self,
            SpatialParam::ComX | SpatialParam::ComY | SpatialParam::ComZ
        )
    }

    pub const fn is_inertia(self) -> bool {
        (self as usize) >= 4
    }
}

/// Parameters per spatial body.
pub const SPATIAL_PARAMS_PER_BODY: usize = SpatialParam::ALL.len();
/// Length of the full spatial parameter vector for the largest robot.
pub const SPATIAL_MAX_PARAMS: usize = SPATIAL_MAX_BODIES * SPATIAL_PARAMS_PER_BODY;

/// A parameter of a given body: an index into theta (column `body * 10 + offset`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SpatialParamId {
    pub body: usize,
    pub param: SpatialParam,
}

impl SpatialParamId {
    pub const fn new(body: usize, param: SpatialParam) -> Self {
        SpatialParamId { body, param }
    }
    pub const fn index(self) -> usize {
        self.body * SPATIAL_PARAMS_PER_BODY + self.param.offset()
    }
    pub const fn from_index(index: usize) -> Self {
        SpatialParamId {
            body: index / SPATIAL_PARAMS_PER_BODY,
            param: SpatialParam::ALL[index % SPATIAL_PARAMS_PER_BODY],
        }
    }
}

/// `body.param` as written in files.
pub struct SpatialParamName<'a> {
    pub body_name: &'a str,
    pub param: SpatialParam,
}

impl fmt::Display for SpatialParamName<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.body_name, self.param.name())
    }
}

/// `|c|^2 1 - c c'` as `[xx, yy, zz, xy, xz, yz]`: the parallel-axis shift per unit mass.
pub fn parallel_axis(c: [f64; 3]) -> [f64; 6] {
    let [x, y, z] = c;
    [
        y * y + z * z,
        x * x + z * z,
        x * x + y * y,
        -x * y,
        -x * z,
        -y * z,
    ]
}

/// Reported `[m, c(3), I_C(6)]` to barycentric `[m, m c(3), I_O(6)]`.
pub fn to_barycentric(reported: &[f64; 10]) -> [f64; 10] {
    let m = reported[0];
    let c = [reported[1], reported[2], reported[3]];
    let s = parallel_axis(c);
    let mut out = [0.0; 10];
    out[0] = m;
    for i in 0..3 {
        out[1 + i] = m * c[i];
    }
    for i in 0..6 {
        out[4 + i] = reported[4 + i] + m * s[i];
    }
    out
}

/// Barycentric `[m, m c(3), I_O(6)]` to reported `[m, c(3), I_C(6)]` (m must not be 0).
pub fn from_barycentric(bary: &[f64; 10]) -> [f64; 10] {
    let m = bary[0];
    let c = [bary[1] / m, bary[2] / m, bary[3] / m];
    let s = parallel_axis(c);
    let mut out = [0.0; 10];
    out[0] = m;
    out[1..4].copy_from_slice(&c);
    for i in 0..6 {
        out[4 + i] = bary[4 + i] - m * s[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_indices_round_trip() {
        for p in SpatialParam::ALL {
            assert_eq!(SpatialParam::from_name(p.name()), Some(p));
        }
        for i in 0..SPATIAL_MAX_PARAMS {
            assert_eq!(SpatialParamId::from_index(i).index(), i);
        }
        assert_eq!(SPATIAL_MAX_PARAMS, 80);
    }

    #[test]
    fn barycentric_round_trip_and_parallel_axis() {
        let r = [3.0, 0.5, -0.2, 1.5, 1.0, 2.0, 2.5, 0.1, -0.05, 0.02];
        let b = to_barycentric(&r);
        // a point mass at c: I_O,xx = m (y^2 + z^2)
        assert!((b[4] - (1.0 + 3.0 * (0.04 + 2.25))).abs() < 1e-12);
        assert!((b[7] - (0.1 - 3.0 * 0.5 * -0.2)).abs() < 1e-12);
        let back = from_barycentric(&b);
        for i in 0..10 {
            assert!((back[i] - r[i]).abs() < 1e-12, "{i}");
        }
    }
}
