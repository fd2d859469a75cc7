//! Spatial kinematics of the floating base and the revolute chain, in the inertial frame.
//!
//! Body k's frame is its parent's frame moved to `joint_pos_k` and turned by `q_k` about
//! `joint_axis_k`: `R_k = R_{k-1} Rot(axis_k, q_k)`, `p_k = p_{k-1} + R_{k-1} joint_pos_k`.
//! The rates are `u = [v, w, dq]` (v: base origin velocity, inertial; w: base angular velocity,
//! base axes), so the base's columns of the Jacobians are `R_0` on the angular side.

use glam::{DMat3, DQuat, DVec3};
use shared_types::spatial::{SpatialRobot, SpatialSample, SPATIAL_MAX_BODIES};

/// The chain's constant geometry in a fixed-size, `Copy` form for the per-sample path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialGeometry {
    pub n_links: usize,
    /// body k's joint position in its parent's frame (k >= 1)
    pub joint_pos: [DVec3; SPATIAL_MAX_BODIES],
    /// body k's unit joint axis (k >= 1)
    pub joint_axis: [DVec3; SPATIAL_MAX_BODIES],
}

impl SpatialGeometry {
    pub fn new(robot: &SpatialRobot) -> Self {
        let mut g = SpatialGeometry {
            n_links: robot.n_links(),
            joint_pos: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            joint_axis: [DVec3::ZERO; SPATIAL_MAX_BODIES],
        };
        for (k, b) in robot.bodies.iter().enumerate() {
            g.joint_pos[k] = DVec3::from_array(b.joint_pos);
            g.joint_axis[k] = DVec3::from_array(b.joint_axis);
        }
        g
    }
    pub const fn n_bodies(&self) -> usize {
        self.n_links + 1
    }
    pub const fn n_dof(&self) -> usize {
        6 + self.n_links
    }
}

/// Per-sample kinematic workspace (every vector inertial unless named otherwise).
#[derive(Debug, Clone)]
pub struct SpatialKinematics {
    /// body-to-inertial rotation of each body
    pub rot: [DMat3; SPATIAL_MAX_BODIES],
    /// origin of each body frame (= its joint position for k >= 1)
    pub origin: [DVec3; SPATIAL_MAX_BODIES],
    /// joint axis of body k in the inertial frame
    pub axis: [DVec3; SPATIAL_MAX_BODIES],
    /// angular velocity of each body
    pub omega: [DVec3; SPATIAL_MAX_BODIES],
    /// angular acceleration of each body
    pub alpha: [DVec3; SPATIAL_MAX_BODIES],
    /// acceleration of each body's origin
    pub accel: [DVec3; SPATIAL_MAX_BODIES],
    /// body k's origin from its parent's (`R_{k-1} joint_pos_k`; zero for the base)
    pub lever: [DVec3; SPATIAL_MAX_BODIES],
    n_links: usize,
}

impl Default for SpatialKinematics {
    fn default() -> Self {
        Self::new()
    }
}

/// The unit quaternion `[qw, qx, qy, qz]` of a sample as a rotation (either sign).
pub fn base_attitude(q: &[f64]) -> DQuat {
    DQuat::from_xyzw(q[4], q[5], q[6], q[3]).normalize()
}

impl SpatialKinematics {
    pub fn new() -> Self {
        SpatialKinematics {
            rot: [DMat3::IDENTITY; SPATIAL_MAX_BODIES],
            origin: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            axis: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            omega: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            alpha: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            accel: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            lever: [DVec3::ZERO; SPATIAL_MAX_BODIES],
            n_links: 0,
        }
    }

    /// Poses, velocities and accelerations of every body for the sample (forward recursion).
    pub fn update(&mut self, g: &SpatialGeometry, s: &SpatialSample) {
        self.update_pose(g, &s.q);
        self.update_rates(g, &s.dq, &s.ddq);
    }

    /// The poses of every body at the coordinates `q` (the rates left as they are).
    pub fn update_pose(&mut self, g: &SpatialGeometry, q: &[f64]) {
        self.n_links = g.n_links;
        let r0 = DMat3::from_quat(base_attitude(q));
        self.rot[0] = r0;
        self.origin[0] = DVec3::new(q[0], q[1], q[2]);
        self.axis[0] = DVec3::ZERO;
        self.lever[0] = DVec3::ZERO;
        for k in 1..g.n_bodies() {
            let rp = self.rot[k - 1];
            let r = rp * g.joint_pos[k];
            self.rot[k] = rp * DMat3::from_axis_angle(g.joint_axis[k], q[6 + k]);
            self.origin[k] = self.origin[k - 1] + r;
            self.axis[k] = rp * g.joint_axis[k];
            self.lever[k] = r;
        }
    }

    /// The velocities and accelerations of every body for the rates `dq` and accelerations
    /// `ddq` at the poses of the last [`Self::update_pose`].
    pub fn update_rates(&mut self, g: &SpatialGeometry, dq: &[f64], ddq: &[f64]) {
        let v3 = |a: &[f64], i: usize| DVec3::new(a[i], a[i + 1], a[i + 2]);
        let r0 = self.rot[0];
        self.omega[0] = r0 * v3(dq, 3);
        self.alpha[0] = r0 * v3(ddq, 3);
        self.accel[0] = v3(ddq, 0);
        for k in 1..g.n_bodies() {
            let (wp, ap) = (self.omega[k - 1], self.alpha[k - 1]);
            let (r, z) = (self.lever[k], self.axis[k]);
            let (dqk, ddqk) = (dq[5 + k], ddq[5 + k]);
            self.omega[k] = wp + z * dqk;
            self.alpha[k] = ap + z * ddqk + wp.cross(z) * dqk;
            self.accel[k] = self.accel[k - 1] + ap.cross(r) + wp.cross(wp.cross(r));
        }
    }

    /// Number of rates that move body k: the base's six and joints 1..k.
    pub const fn n_dof_of(k: usize) -> usize {
        6 + k
    }

    /// Column `dof` of body k's Jacobians: (origin velocity, angular velocity), inertial.
    /// Zero for the joints beyond k.
    pub fn jacobian_column(&self, k: usize, dof: usize) -> (DVec3, DVec3) {
        match dof {
            0..=2 => (DVec3::AXES[dof], DVec3::ZERO),
            3..=5 => {
                let e = self.rot[0].col(dof - 3);
                (e.cross(self.origin[k] - self.origin[0]), e)
            }
            _ => {
                let j = dof - 5;
                if j > k {
                    (DVec3::ZERO, DVec3::ZERO)
                } else {
                    let z = self.axis[j];
                    (z.cross(self.origin[k] - self.origin[j]), z)
                }
            }
        }
    }

    pub fn n_dof(&self) -> usize {
        6 + self.n_links
    }

    /// The same Jacobian column as [`Self::jacobian_column`] for a point fixed in body k
    /// at `point` (body frame): used for a payload's attachment and for CoM velocities.
    pub fn point_jacobian_column(&self, k: usize, point: DVec3, dof: usize) -> (DVec3, DVec3) {
        let (v, w) = self.jacobian_column(k, dof);
        (v + w.cross(self.rot[k] * point), w)
    }
}
