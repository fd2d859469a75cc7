//! Capture of a payload by the outmost link: the lumped rigid body arm + payload and the
//! velocity jump by conservation of generalized momentum.

use crate::dynamics::{
    generalized_momentum, mass_matrix, solve_mass, sub, Dof, DynamicsError, Kinematics, Robot,
};
use shared_types::MAX_DOF;

/// The captured body, rigidly attached to the outmost link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// kg
    pub mass: f64,
    /// kg m^2 about the payload's own CoM
    pub izz: f64,
    /// payload CoM in the outmost link's frame (m)
    pub com: [f64; 2],
    /// payload velocity just before capture in I: [vx, vy, omega] (m/s, m/s, rad/s)
    pub velocity: [f64; 3],
}

/// Mass, CoM and izz (about the combined CoM, parallel-axis theorem) of two bodies in one frame.
pub fn lump(
    m1: f64,
    izz1: f64,
    c1: [f64; 2],
    m2: f64,
    izz2: f64,
    c2: [f64; 2],
) -> (f64, f64, [f64; 2]) {
    let m = m1 + m2;
    let c = [(m1 * c1[0] + m2 * c2[0]) / m, (m1 * c1[1] + m2 * c2[1]) / m];
    let d1 = sub(c1, c);
    let d2 = sub(c2, c);
    let izz =
        izz1 + m1 * (d1[0] * d1[0] + d1[1] * d1[1]) + izz2 + m2 * (d2[0] * d2[0] + d2[1] * d2[1]);
    (m, izz, c)
}

/// The robot with its outmost link replaced by the lumped body link + payload.
pub fn lumped_robot(robot: &Robot, p: &Payload) -> Robot {
    let n = robot.n_links;
    let (m, izz, c) = lump(
        robot.mass[n],
        robot.izz[n],
        robot.com[n],
        p.mass,
        p.izz,
        p.com,
    );
    let mut out = *robot;
    out.mass[n] = m;
    out.izz[n] = izz;
    out.com[n] = c;
    out
}

/// The payload's own generalized momentum `Jv_p' m_p v_p + Jw_p' I_p w_p`, with `Jv_p`, `Jw_p`
/// the Jacobians of the payload CoM as a point of the outmost link.
pub fn payload_generalized_momentum(robot: &Robot, kin: &Kinematics, p: &Payload) -> Dof {
    let n = robot.n_links;
    let jv = kin.point_jacobian(n, kin.point(n, p.com));
    let jw = kin.angular_jacobian(n);
    let mut out = [0.0; MAX_DOF];
    for (i, o) in out.iter_mut().enumerate().take(robot.n_dof()) {
        *o = p.mass * (jv[0][i] * p.velocity[0] + jv[1][i] * p.velocity[1])
            + p.izz * jw[i] * p.velocity[2];
    }
    out
}

/// Rates just after capture: `M_new(q) dq+ = M_old(q) dq- + Jv_p' m_p v_p + Jw_p' I_p w_p`.
/// Returns the lumped robot and `dq+`; `t` only labels errors.
pub fn capture(
    robot: &Robot,
    p: &Payload,
    q: &Dof,
    dq_minus: &Dof,
    t: f64,
) -> Result<(Robot, Dof), DynamicsError> {
    let kin_old = Kinematics::new(robot, q);
    let mut h = generalized_momentum(robot, &kin_old, dq_minus);
    let hp = payload_generalized_momentum(robot, &kin_old, p);
    for (a, b) in h.iter_mut().zip(hp) {
        *a += b;
    }
    let new = lumped_robot(robot, p);
    let kin_new = Kinematics::new(&new, q);
    let m_new = mass_matrix(&new, &kin_new);
    let dq_plus = solve_mass(&m_new, &h, new.n_dof(), t)?;
    Ok((new, dq_plus))
}
