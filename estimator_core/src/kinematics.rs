//! Planar forward kinematics of the free-floating chain (INTERFACE.md convention): body angles,
//! rates and accelerations, frame origins, CoM positions, the CoM Jacobians `Jv_k`, `Jw_k` and
//! the CoM accelerations `a_k = Jv_k qddot + dJv_k/dt qdot` the regressor needs (paper eq. 26).

use shared_types::{Geometry, Sample, BASE_DOF, MAX_BODIES};

/// z x r in the plane.
#[inline]
pub fn perp(r: [f64; 2]) -> [f64; 2] {
    [-r[1], r[0]]
}

/// R(angle) * r
#[inline]
pub fn rotate(angle_cos: f64, angle_sin: f64, r: [f64; 2]) -> [f64; 2] {
    [
        angle_cos * r[0] - angle_sin * r[1],
        angle_sin * r[0] + angle_cos * r[1],
    ]
}

/// Per-sample kinematic workspace (Pinocchio-style `Data`): sized once, refilled every step.
#[derive(Debug, Clone, Copy)]
pub struct KinematicsData {
    pub n_links: usize,
    /// body angle phi_k = theta + q1 + ... + qk (phi_0 = theta)
    pub angle: [f64; MAX_BODIES],
    /// cos and sin of `angle`
    pub cos_sin: [[f64; 2]; MAX_BODIES],
    /// body angular rate w_k = Jw_k qdot
    pub omega: [f64; MAX_BODIES],
    /// body angular acceleration alpha_k = Jw_k qddot
    pub alpha: [f64; MAX_BODIES],
    /// frame origin of body k: the base position for k = 0, joint k otherwise
    pub origin: [[f64; 2]; MAX_BODIES],
    /// CoM position of body k in the inertial frame
    pub com: [[f64; 2]; MAX_BODIES],
    /// CoM acceleration a_k in the inertial frame
    pub com_acc: [[f64; 2]; MAX_BODIES],
}

impl KinematicsData {
    pub const fn new() -> Self {
        KinematicsData {
            n_links: 0,
            angle: [0.0; MAX_BODIES],
            cos_sin: [[1.0, 0.0]; MAX_BODIES],
            omega: [0.0; MAX_BODIES],
            alpha: [0.0; MAX_BODIES],
            origin: [[0.0; 2]; MAX_BODIES],
            com: [[0.0; 2]; MAX_BODIES],
            com_acc: [[0.0; 2]; MAX_BODIES],
        }
    }

    /// Fills every field from the generalized coordinates, rates and accelerations of `s`.
    pub fn update(&mut self, g: &Geometry, s: &Sample) {
        let n = g.n_links;
        self.n_links = n;
        let (mut phi, mut w, mut al) = (s.q[2], s.dq[2], s.ddq[2]);
        let mut origin = [s.q[0], s.q[1]];
        let mut origin_acc = [s.ddq[0], s.ddq[1]];
        for k in 0..=n {
            if k > 0 {
                phi += s.q[BASE_DOF + k - 1];
                w += s.dq[BASE_DOF + k - 1];
                al += s.ddq[BASE_DOF + k - 1];
            }
            let (sn, cs) = phi.sin_cos();
            self.angle[k] = phi;
            self.cos_sin[k] = [cs, sn];
            self.omega[k] = w;
            self.alpha[k] = al;
            self.origin[k] = origin;
            let rc = rotate(cs, sn, g.com[k]);
            self.com[k] = [origin[0] + rc[0], origin[1] + rc[1]];
            self.com_acc[k] = point_acc(origin_acc, al, w, rc);
            // the next body's frame origin is this body's joint point
            let rj = rotate(cs, sn, g.joint[k]);
            origin = [origin[0] + rj[0], origin[1] + rj[1]];
            origin_acc = point_acc(origin_acc, al, w, rj);
        }
    }

    /// [`KinematicsData::update`] for a sample at the positions `q` of the last update (only its
    /// rates and accelerations differ): the angles, their cos and sin, the origins and CoMs are
    /// kept, the rates and accelerations recomputed by the same expressions (the same bits as a
    /// full update).
    pub fn update_motion(&mut self, g: &Geometry, s: &Sample) {
        let n = g.n_links;
        let (mut w, mut al) = (s.dq[2], s.ddq[2]);
        let mut origin_acc = [s.ddq[0], s.ddq[1]];
        for k in 0..=n {
            if k > 0 {
                w += s.dq[BASE_DOF + k - 1];
                al += s.ddq[BASE_DOF + k - 1];
            }
            let [cs, sn] = self.cos_sin[k];
            self.omega[k] = w;
            self.alpha[k] = al;
            let rc = rotate(cs, sn, g.com[k]);
            self.com_acc[k] = point_acc(origin_acc, al, w, rc);
            let rj = rotate(cs, sn, g.joint[k]);
            origin_acc = point_acc(origin_acc, al, w, rj);
        }
    }

    /// Column `dof` of the CoM Jacobian Jv_k (d com_k / d q_dof).
    #[inline]
    pub fn com_jacobian_column(&self, k: usize, dof: usize) -> [f64; 2] {
        match dof {
            0 => [1.0, 0.0],
            1 => [0.0, 1.0],
            _ => {
                // theta rotates everything about the base origin; q_i about joint i
                let pivot = dof - 2;
                if pivot > k {
                    [0.0, 0.0]
                } else {
                    let o = self.origin[pivot];
                    perp([self.com[k][0] - o[0], self.com[k][1] - o[1]])
                }
            }
        }
    }

    /// Entry `dof` of the angular Jacobian Jw_k: 1 for theta and q1..qk, 0 otherwise.
    #[inline]
    pub fn angular_jacobian(&self, k: usize, dof: usize) -> f64 {
        if dof >= 2 && dof - 2 <= k {
            1.0
        } else {
            0.0
        }
    }
}

impl Default for KinematicsData {
    fn default() -> Self {
        Self::new()
    }
}

/// Acceleration of a point fixed on a body at offset r from a reference point of that body.
#[inline]
fn point_acc(ref_acc: [f64; 2], alpha: f64, omega: f64, r: [f64; 2]) -> [f64; 2] {
    [
        ref_acc[0] - alpha * r[1] - omega * omega * r[0],
        ref_acc[1] + alpha * r[0] - omega * omega * r[1],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> Geometry {
        let mut g = Geometry {
            n_links: 3,
            com: [[0.0; 2]; MAX_BODIES],
            joint: [[0.0; 2]; MAX_BODIES],
        };
        g.com[..4].copy_from_slice(&[[0.1, -0.2], [0.7, 0.1], [0.5, -0.3], [1.2, 0.4]]);
        g.joint[..4].copy_from_slice(&[[0.85, 0.3], [1.5, 0.0], [1.1, 0.2], [1.9, 0.0]]);
        g
    }

    fn state(t: f64) -> Sample {
        // q(t) = q0 + v t + 1/2 a t^2, so qdot and qddot are exact derivatives of q
        let mut s = Sample::zeroed(3);
        let q0 = [0.3, -0.2, 0.4, 0.36, -0.5, 1.1];
        let v = [0.02, -0.01, 0.03, 0.2, -0.15, 0.1];
        let a = [0.05, 0.02, -0.04, 0.3, 0.2, -0.25];
        for i in 0..6 {
            s.q[i] = q0[i] + v[i] * t + 0.5 * a[i] * t * t;
            s.dq[i] = v[i] + a[i] * t;
            s.ddq[i] = a[i];
        }
        s
    }

    #[test]
    fn jacobians_equal_finite_differences_of_com_positions() {
        let g = geometry();
        let s = state(0.7);
        let mut d = KinematicsData::new();
        d.update(&g, &s);
        let h = 1e-6;
        for dof in 0..g.n_dof() {
            let (mut sp, mut sm) = (s, s);
            sp.q[dof] += h;
            sm.q[dof] -= h;
            let (mut dp, mut dm) = (KinematicsData::new(), KinematicsData::new());
            dp.update(&g, &sp);
            dm.update(&g, &sm);
            for k in 0..g.n_bodies() {
                let jv = d.com_jacobian_column(k, dof);
                for c in 0..2 {
                    let fd = (dp.com[k][c] - dm.com[k][c]) / (2.0 * h);
                    assert!(
                        (jv[c] - fd).abs() < 1e-8,
                        "Jv_{k}[{c},{dof}] {} vs {fd}",
                        jv[c]
                    );
                }
                let fd = (dp.angle[k] - dm.angle[k]) / (2.0 * h);
                assert!((d.angular_jacobian(k, dof) - fd).abs() < 1e-8);
            }
        }
    }

    #[test]
    fn com_accelerations_equal_second_time_derivative_of_positions() {
        let g = geometry();
        let h = 1e-4;
        let t = 0.9;
        let mut d = [KinematicsData::new(); 3];
        for (i, dt) in [-h, 0.0, h].into_iter().enumerate() {
            d[i].update(&g, &state(t + dt));
        }
        for k in 0..g.n_bodies() {
            for c in 0..2 {
                let fd = (d[2].com[k][c] - 2.0 * d[1].com[k][c] + d[0].com[k][c]) / (h * h);
                let a = d[1].com_acc[k][c];
                assert!(
                    (a - fd).abs() < 1e-5 * (1.0 + a.abs()),
                    "a_{k}[{c}] {a} vs {fd}"
                );
            }
        }
    }
}
