//! Spatial rigid-body dynamics of the floating base and its revolute chain, formulated
//! independently of the estimator's regressor: recursive Newton-Euler about each body's centre
//! of mass (forward pass of velocities and accelerations, backward pass of the wrenches
//! transmitted across the joints), the mass matrix column by column from it (composite inertia
//! by unit accelerations), `H(q) du = tau - c(q, u)` solved by Cholesky, classical RK4 with the
//! base quaternion renormalised after every step, and the capture of a tumbling payload by
//! conservation of generalized momentum.
//!
//! Rates `u = [v, w, dq]`: v the base origin velocity (inertial), w the base angular velocity
//! in base axes; forces `[f, m, tau]`: f at the base origin (inertial), m about the base origin
//! in base axes (INTERFACE.md Extensions).

use glam::{DMat3, DQuat, DVec3};
use nalgebra::{SMatrix, SVector};
use shared_types::spatial::{SpatialRobot, SPATIAL_MAX_BODIES, SPATIAL_MAX_DOF, SPATIAL_MAX_LINKS};

/// A vector of rates or generalized forces (leading `6 + n` entries in use).
pub type Rates = [f64; SPATIAL_MAX_DOF];
type Square = SMatrix<f64, SPATIAL_MAX_DOF, SPATIAL_MAX_DOF>;

/// Mass properties of one body: mass, CoM (body frame), inertia about the CoM (body axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    pub mass: f64,
    pub com: DVec3,
    pub inertia: DMat3,
}

impl MassProperties {
    /// From the model-file form `[ixx, iyy, izz, ixy, ixz, iyz]`.
    pub fn new(mass: f64, com: [f64; 3], inertia: [f64; 6]) -> Self {
        MassProperties {
            mass,
            com: DVec3::from_array(com),
            inertia: tensor(inertia),
        }
    }

    /// `[ixx, iyy, izz, ixy, ixz, iyz]` of the inertia about the CoM.
    pub fn inertia_components(&self) -> [f64; 6] {
        let i = self.inertia;
        [
            i.x_axis.x, i.y_axis.y, i.z_axis.z, i.y_axis.x, i.z_axis.x, i.z_axis.y,
        ]
    }

    /// The rigid lump of two bodies given in the same frame (parallel-axis theorem).
    pub fn lump(&self, other: &MassProperties) -> MassProperties {
        let mass = self.mass + other.mass;
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |b: &MassProperties| {
            let d = b.com - com;
            b.inertia + (DMat3::IDENTITY * d.length_squared() - outer(d, d)) * b.mass
        };
        MassProperties {
            mass,
            com,
            inertia: shift(self) + shift(other),
        }
    }
}

/// The symmetric tensor of `[xx, yy, zz, xy, xz, yz]`.
pub fn tensor(c: [f64; 6]) -> DMat3 {
    let [xx, yy, zz, xy, xz, yz] = c;
    DMat3::from_cols(
        DVec3::new(xx, xy, xz),
        DVec3::new(xy, yy, yz),
        DVec3::new(xz, yz, zz),
    )
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// The robot's constant geometry and (time-varying, for fuel burn and capture) mass properties.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialChain {
    pub n_links: usize,
    pub joint_pos: [DVec3; SPATIAL_MAX_BODIES],
    pub joint_axis: [DVec3; SPATIAL_MAX_BODIES],
    pub bodies: [MassProperties; SPATIAL_MAX_BODIES],
    /// where a payload attaches, in the last body's frame
    pub tool: DVec3,
}

/// Position and attitude of the base, joint angles, and the rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialState {
    pub position: DVec3,
    /// base-to-inertial
    pub attitude: DQuat,
    pub q: [f64; SPATIAL_MAX_LINKS],
    pub u: Rates,
}

impl SpatialState {
    pub fn at_rest() -> Self {
        SpatialState {
            position: DVec3::ZERO,
            attitude: DQuat::IDENTITY,
            q: [0.0; SPATIAL_MAX_LINKS],
            u: [0.0; SPATIAL_MAX_DOF],
        }
    }
}

/// Body poses of a state (inertial).
#[derive(Debug, Clone, Copy)]
pub struct Frames {
    pub attitude: [DQuat; SPATIAL_MAX_BODIES],
    /// frame origin (= joint position for links)
    pub origin: [DVec3; SPATIAL_MAX_BODIES],
    /// joint axis of body k (k >= 1)
    pub axis: [DVec3; SPATIAL_MAX_BODIES],
    /// centre of mass
    pub com: [DVec3; SPATIAL_MAX_BODIES],
}

/// Velocities of every body: CoM velocity and angular velocity (inertial).
#[derive(Debug, Clone, Copy)]
pub struct Velocities {
    pub com: [DVec3; SPATIAL_MAX_BODIES],
    pub omega: [DVec3; SPATIAL_MAX_BODIES],
}

/// A rigid payload grasped at capture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// mass, CoM and inertia in the last body's frame at the grasp
    pub properties: MassProperties,
    /// its CoM velocity just before capture (inertial)
    pub velocity: DVec3,
    /// its angular velocity just before capture (inertial)
    pub omega: DVec3,
}

impl SpatialChain {
    pub fn new(robot: &SpatialRobot) -> Self {
        let mut c = SpatialChain {
            n_links: robot.n_links(),
            joint_pos: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            joint_axis: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            bodies: [MassProperties::new(0.0, [0.0; 3], [0.0; 6]); SPATIAL_MAX_BODIES],
            tool: DVec3::ZERO,
        };
        for (k, b) in robot.bodies.iter().enumerate() {
            c.joint_pos[k] = DVec3::from_array(b.joint_pos);
            c.joint_axis[k] = DVec3::from_array(b.joint_axis);
            c.bodies[k] = MassProperties::new(b.mass, b.com, b.inertia);
        }
        c.tool = DVec3::from_array(robot.bodies[robot.n_links()].tool);
        c
    }

    pub const fn n_dof(&self) -> usize {
        6 + self.n_links
    }

    pub fn frames(&self, s: &SpatialState) -> Frames {
        let mut f = Frames {
            attitude: [DQuat::IDENTITY; SPATIAL_MAX_BODIES],
            origin: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            axis: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            com: [DVec3::ZERO; SPATIAL_MAX_BODIES],
        };
        f.attitude[0] = s.attitude;
        f.origin[0] = s.position;
        for k in 1..=self.n_links {
            let parent = f.attitude[k - 1];
            f.origin[k] = f.origin[k - 1] + parent * self.joint_pos[k];
            f.axis[k] = parent * self.joint_axis[k];
            f.attitude[k] =
                (parent * DQuat::from_axis_angle(self.joint_axis[k], s.q[k - 1])).normalize();
        }
        for k in 0..=self.n_links {
            f.com[k] = f.origin[k] + f.attitude[k] * self.bodies[k].com;
        }
        f
    }

    /// CoM velocities and angular velocities for rates u.
    pub fn velocities(&self, f: &Frames, u: &Rates) -> Velocities {
        let mut v = Velocities {
            com: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            omega: [DVec3::ZERO; SPATIAL_MAX_BODIES],
        };
        let mut origin_v = DVec3::new(u[0], u[1], u[2]);
        let mut omega = f.attitude[0] * DVec3::new(u[3], u[4], u[5]);
        for k in 0..=self.n_links {
            if k > 0 {
                origin_v += omega.cross(f.origin[k] - f.origin[k - 1]);
                omega += f.axis[k] * u[5 + k];
            }
            v.omega[k] = omega;
            v.com[k] = origin_v + omega.cross(f.com[k] - f.origin[k]);
        }
        v
    }

    /// Inverse dynamics by recursive Newton-Euler about the CoMs: the generalized forces that
    /// give rates u the derivative du (velocity terms dropped when `with_velocity` is false).
    pub fn inverse_dynamics(
        &self,
        f: &Frames,
        u: &Rates,
        du: &Rates,
        with_velocity: bool,
    ) -> Rates {
        let n = self.n_links;
        let vel = if with_velocity { 1.0 } else { 0.0 };
        let mut force = [DVec3::ZERO; SPATIAL_MAX_BODIES];
        let mut moment = [DVec3::ZERO; SPATIAL_MAX_BODIES];
        // forward: angular velocity w, angular acceleration al, origin acceleration a
        let r0 = f.attitude[0];
        let mut w = r0 * DVec3::new(u[3], u[4], u[5]) * vel;
        let mut al = r0 * DVec3::new(du[3], du[4], du[5]);
        let mut a = DVec3::new(du[0], du[1], du[2]);
        for k in 0..=n {
            if k > 0 {
                let r = f.origin[k] - f.origin[k - 1];
                a += al.cross(r) + w.cross(w.cross(r));
                let z = f.axis[k];
                let dq = u[5 + k] * vel;
                al += z * du[5 + k] + w.cross(z * dq);
                w += z * dq;
            }
            let b = &self.bodies[k];
            let c = f.com[k] - f.origin[k];
            let a_com = a + al.cross(c) + w.cross(w.cross(c));
            let rot = DMat3::from_quat(f.attitude[k]);
            let inertia = rot * b.inertia * rot.transpose();
            force[k] = a_com * b.mass;
            moment[k] = inertia * al + w.cross(inertia * w);
        }
        // backward: wrench each body receives through its joint, moments about the joint
        let mut out = [0.0; SPATIAL_MAX_DOF];
        let mut f_child = DVec3::ZERO;
        let mut n_child = DVec3::ZERO;
        for k in (0..=n).rev() {
            let fk = force[k] + f_child;
            let mut nk = moment[k] + (f.com[k] - f.origin[k]).cross(force[k]) + n_child;
            if k < n {
                nk += (f.origin[k + 1] - f.origin[k]).cross(f_child);
            }
            if k > 0 {
                out[5 + k] = f.axis[k].dot(nk);
            } else {
                out[..3].copy_from_slice(&fk.to_array());
                out[3..6].copy_from_slice(&(r0.inverse() * nk).to_array());
            }
            f_child = fk;
            n_child = nk;
        }
        out
    }

    /// The mass matrix H(q): column i is the inverse dynamics of a unit acceleration of rate i
    /// at rest. Rows and columns beyond `6 + n` hold the identity (so the fixed-size Cholesky
    /// covers every chain length).
    pub fn mass_matrix(&self, f: &Frames) -> Square {
        let mut h = Square::identity();
        let zero = [0.0; SPATIAL_MAX_DOF];
        for i in 0..self.n_dof() {
            let mut e = zero;
            e[i] = 1.0;
            let col = self.inverse_dynamics(f, &zero, &e, false);
            for r in 0..self.n_dof() {
                h[(r, i)] = col[r];
            }
        }
        // symmetric by construction up to rounding; make it exact for the factorization
        let ht = h.transpose();
        (h + ht) * 0.5
    }

    /// Forward dynamics: du with `H du = tau - c(q, u)`.
    pub fn accelerations(&self, s: &SpatialState, tau: &Rates) -> Rates {
        let f = self.frames(s);
        let bias = self.inverse_dynamics(&f, &s.u, &[0.0; SPATIAL_MAX_DOF], true);
        let mut rhs = SVector::<f64, SPATIAL_MAX_DOF>::zeros();
        for i in 0..self.n_dof() {
            rhs[i] = tau[i] - bias[i];
        }
        let h = self.mass_matrix(&f);
        let du = h
            .cholesky()
            .expect("the mass matrix of positive masses and inertias is positive definite")
            .solve(&rhs);
        let mut out = [0.0; SPATIAL_MAX_DOF];
        out[..self.n_dof()].copy_from_slice(&du.as_slice()[..self.n_dof()]);
        out
    }

    /// Generalized momentum `H u` (rows 0..3: total linear momentum, inertial; 3..6: angular
    /// momentum about the base origin, base axes).
    pub fn generalized_momentum(&self, s: &SpatialState) -> Rates {
        let f = self.frames(s);
        let h = self.mass_matrix(&f);
        let mut out = [0.0; SPATIAL_MAX_DOF];
        for r in 0..self.n_dof() {
            out[r] = (0..self.n_dof()).map(|c| h[(r, c)] * s.u[c]).sum();
        }
        out
    }

    /// Total linear momentum and angular momentum about the inertial origin (inertial).
    pub fn momentum(&self, s: &SpatialState) -> (DVec3, DVec3) {
        let f = self.frames(s);
        let v = self.velocities(&f, &s.u);
        let (mut p, mut l) = (DVec3::ZERO, DVec3::ZERO);
        for k in 0..=self.n_links {
            let b = &self.bodies[k];
            let rot = DMat3::from_quat(f.attitude[k]);
            p += v.com[k] * b.mass;
            l += f.com[k].cross(v.com[k] * b.mass) + rot * b.inertia * rot.transpose() * v.omega[k];
        }
        (p, l)
    }

    pub fn kinetic_energy(&self, s: &SpatialState) -> f64 {
        let f = self.frames(s);
        let v = self.velocities(&f, &s.u);
        (0..=self.n_links)
            .map(|k| {
                let b = &self.bodies[k];
                let wb = f.attitude[k].inverse() * v.omega[k];
                0.5 * b.mass * v.com[k].length_squared() + 0.5 * wb.dot(b.inertia * wb)
            })
            .sum()
    }

    /// The time derivative of the state: (position rate, quaternion rate, joint rates, du).
    fn derivative(&self, s: &SpatialState, tau: &Rates) -> (DVec3, DQuat, Rates, Rates) {
        let w = DVec3::new(s.u[3], s.u[4], s.u[5]);
        let dquat = s.attitude * DQuat::from_xyzw(w.x, w.y, w.z, 0.0) * 0.5;
        let mut dq = [0.0; SPATIAL_MAX_DOF];
        dq[..self.n_links].copy_from_slice(&s.u[6..6 + self.n_links]);
        (
            DVec3::new(s.u[0], s.u[1], s.u[2]),
            dquat,
            dq,
            self.accelerations(s, tau),
        )
    }

    fn advance(&self, s: &SpatialState, d: &(DVec3, DQuat, Rates, Rates), h: f64) -> SpatialState {
        let mut out = *s;
        out.position += d.0 * h;
        out.attitude = s.attitude + d.1 * h;
        for j in 0..self.n_links {
            out.q[j] += d.2[j] * h;
        }
        for i in 0..self.n_dof() {
            out.u[i] += d.3[i] * h;
        }
        out
    }

    /// One classical RK4 step of length h from t; `tau(t)` gives the forces and `chain(t)` the
    /// mass properties in force (fuel burn). The quaternion is renormalised at the end.
    pub fn rk4_step(
        s: &SpatialState,
        t: f64,
        h: f64,
        chain: &dyn Fn(f64) -> SpatialChain,
        tau: &dyn Fn(f64) -> Rates,
    ) -> SpatialState {
        let c1 = chain(t);
        let k1 = c1.derivative(s, &tau(t));
        let c2 = chain(t + 0.5 * h);
        let k2 = c2.derivative(&c1.advance(s, &k1, 0.5 * h), &tau(t + 0.5 * h));
        let k3 = c2.derivative(&c2.advance(s, &k2, 0.5 * h), &tau(t + 0.5 * h));
        let c4 = chain(t + h);
        let k4 = c4.derivative(&c2.advance(s, &k3, h), &tau(t + h));
        let mut out = *s;
        out.position += (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (h / 6.0);
        out.attitude =
            (s.attitude + (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (h / 6.0)).normalize();
        for j in 0..c1.n_links {
            out.q[j] += (k1.2[j] + 2.0 * k2.2[j] + 2.0 * k3.2[j] + k4.2[j]) * (h / 6.0);
        }
        for i in 0..c1.n_dof() {
            out.u[i] += (k1.3[i] + 2.0 * k2.3[i] + 2.0 * k3.3[i] + k4.3[i]) * (h / 6.0);
        }
        out
    }

    /// The generalized momentum a payload moving freely carries as a point of the last body:
    /// `Jv_p' m_p v_p + Jw_p' L_p`.
    fn payload_momentum(&self, s: &SpatialState, p: &Payload) -> Rates {
        let f = self.frames(s);
        let last = self.n_links;
        let rot = DMat3::from_quat(f.attitude[last]);
        let com = f.origin[last] + rot * p.properties.com;
        let angular = rot * p.properties.inertia * rot.transpose() * p.omega;
        let linear = p.velocity * p.properties.mass;
        let mut out = [0.0; SPATIAL_MAX_DOF];
        for i in 0..self.n_dof() {
            let mut e = [0.0; SPATIAL_MAX_DOF];
            e[i] = 1.0;
            let v = self.velocities(&f, &e);
            let jv = v.com[last] + v.omega[last].cross(com - f.com[last]);
            out[i] = jv.dot(linear) + v.omega[last].dot(angular);
        }
        out
    }

    /// Rigid capture of a payload by the last body: its mass properties become the lump, and
    /// the rates jump by conservation of generalized momentum,
    /// `H_new u+ = H_old u- + Jv_p' m_p v_p + Jw_p' L_p`, which conserves the total linear and
    /// angular momentum of robot + payload. Returns the new chain and state.
    pub fn capture(&self, s: &SpatialState, p: &Payload) -> (SpatialChain, SpatialState) {
        let mut rhs = self.generalized_momentum(s);
        let extra = self.payload_momentum(s, p);
        for i in 0..self.n_dof() {
            rhs[i] += extra[i];
        }
        let mut chain = self.clone();
        chain.bodies[self.n_links] = self.bodies[self.n_links].lump(&p.properties);
        let f = chain.frames(s);
        let h = chain.mass_matrix(&f);
        let mut b = SVector::<f64, SPATIAL_MAX_DOF>::zeros();
        b.as_mut_slice()[..self.n_dof()].copy_from_slice(&rhs[..self.n_dof()]);
        let u = h.cholesky().expect("positive definite").solve(&b);
        let mut out = *s;
        out.u[..self.n_dof()].copy_from_slice(&u.as_slice()[..self.n_dof()]);
        (chain, out)
    }
}
