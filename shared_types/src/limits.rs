//! Fixed maximum sizes. Every per-sample buffer in the system is sized from these.

/// Largest number of revolute links in the serial chain.
pub const MAX_LINKS: usize = 8;
/// Base plus links.
pub const MAX_BODIES: usize = MAX_LINKS + 1;
/// Generalized coordinates of the planar floating base: x, y, theta.
pub const BASE_DOF: usize = 3;
/// Largest number of generalized coordinates `q = [x, y, theta, q1..qn]`.
pub const MAX_DOF: usize = BASE_DOF + MAX_LINKS;
