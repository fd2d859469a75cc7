//! The per-body parameter block: the single definition of which inertia parameters (IPs)
//! each body contributes to the regressor, and in which column order (paper eq. 26).
//!
//! The regressor's column layout is `column(body, param) = body * PARAMS_PER_BODY + param`.
//! Growing the block (e.g. barycentric `m*cx`, `m*cy` for centre-of-mass identification)
//! means adding a variant here and its column in the regressor; nothing else is sized by hand.

use crate::limits::MAX_BODIES;
use std::fmt;

/// One inertia parameter of a body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum BodyParam {
    /// Mass m_k (kg): multiplies the mass column `Jv_k' a_k`.
    Mass = 0,
    /// Moment of inertia about the body's own CoM, Izz (kg m^2): multiplies the inertia
    /// column `Jw_k' alpha_k`.
    Izz = 1,
}

impl BodyParam {
    /// Every parameter of the block, in column order.
    pub const ALL: [BodyParam; 2] = [BodyParam::Mass, BodyParam::Izz];

    /// The name used in model files and CSV headers (`base.mass`, `link4.izz`).
    pub const fn name(self) -> &'static str {
        match self {
            BodyParam::Mass => "mass",
            BodyParam::Izz => "izz",
        }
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
        assert_eq!(ParamId::new(3, BodyParam::Izz).index(), 7);
    }

    #[test]
    fn names_round_trip() {
        for p in BodyParam::ALL {
            assert_eq!(BodyParam::from_name(p.name()), Some(p));
        }
        assert_eq!(BodyParam::from_name("ixx"), None);
    }
}
