//! The per-body parameter block: the single definition of which inertia parameters (IPs)
//! each body contributes to the regressor, and in which column order (paper eq. 26).
//!
//! The regressor's column layout is `column(body, param) = body * PARAMS_PER_BODY + param`.
//!
//! A body's block is barycentric (linear in every IP, CoM included): about a body-fixed
//! reference point r (the a-priori CoM in use), the parameters are the mass m, the first
//! moment h = m (c - r) and the moment of inertia about r, izz_r = izz_c + |h|^2 / m. The
//! reported parameters (model files, CSV headers, messages) are mass, CoM c = r + h / m and izz
//! about the CoM: [`BodyParam`] names both; the regressor's theta holds the barycentric form.
//! With the CoM known, h = 0 and izz_r = izz_c: the paper's parameters (eq. 26).

use crate::limits::MAX_BODIES;
use std::fmt;

/// One inertia parameter of a body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum BodyParam {
    /// Mass m_k (kg): multiplies the mass column `Jv_k' a_k`.
    Mass = 0,
    /// Moment of inertia (kg m^2): reported about the body's own CoM; in theta about the
    /// reference point r. Multiplies the inertia column `Jw_k' alpha_k`.
    Izz = 1,
    /// CoM x in the body frame (m); in theta the first moment `m (c_x - r_x)` (kg m).
    ComX = 2,
    /// CoM y in the body frame (m); in theta the first moment `m (c_y - r_y)` (kg m).
    ComY = 3,
}

impl BodyParam {
    /// Every parameter of the block, in column order.
    pub const ALL: [BodyParam; 4] = [
        BodyParam::Mass,
        BodyParam::Izz,
        BodyParam::ComX,
        BodyParam::ComY,
    ];

    /// The name used in model files and CSV headers (`base.mass`, `link4.izz`, `link4.com_x`).
    pub const fn name(self) -> &'static str {
        match self {
            BodyParam::Mass => "mass",
            BodyParam::Izz => "izz",
            BodyParam::ComX => "com_x",
            BodyParam::ComY => "com_y",
        }
    }

    /// A CoM coordinate (enters the equations through the first moment).
    pub const fn is_com(self) -> bool {
        matches!(self, BodyParam::ComX | BodyParam::ComY)
    }

    pub fn from_name(name: &str) -> Option<BodyParam> {
        BodyParam::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Position inside the per-body block.
    pub const fn offset(self) -> usize {
        self as usize
    }
}

/// Number of parameters each body contributes.
pub const PARAMS_PER_BODY: usize = BodyParam::ALL.len();
/// Length of the full parameter vector theta (paper eq. 26) for the largest robot.
pub const MAX_PARAMS: usize = MAX_BODIES * PARAMS_PER_BODY;

/// A parameter of a given body: an index into theta.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ParamId {
    pub body: usize,
    pub param: BodyParam,
}

impl ParamId {
    pub const fn new(body: usize, param: BodyParam) -> Self {
        ParamId { body, param }
    }

    /// Column of this parameter in the full regressor / index in theta.
    pub const fn index(self) -> usize {
        self.body * PARAMS_PER_BODY + self.param.offset()
    }

    pub const fn from_index(index: usize) -> ParamId {
        ParamId {
            body: index / PARAMS_PER_BODY,
            param: BodyParam::ALL[index % PARAMS_PER_BODY],
        }
    }
}

/// `body.param` as written in files, given the body names.
pub struct ParamName<'a> {
    pub body_name: &'a str,
    pub param: BodyParam,
}

impl fmt::Display for ParamName<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.body_name, self.param.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_round_trips_for_every_column() {
        for i in 0..MAX_PARAMS {
            assert_eq!(ParamId::from_index(i).index(), i);
        }
        assert_eq!(ParamId::new(3, BodyParam::Izz).index(), 13);
        assert_eq!(ParamId::new(1, BodyParam::ComY).index(), 7);
    }

    #[test]
    fn names_round_trip() {
        for p in BodyParam::ALL {
            assert_eq!(BodyParam::from_name(p.name()), Some(p));
        }
        assert_eq!(BodyParam::from_name("ixx"), None);
        assert_eq!(BodyParam::from_name("com_x"), Some(BodyParam::ComX));
    }
}
