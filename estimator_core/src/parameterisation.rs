//! The coordinates in which the output-error fit (`output_error`, `trajectory`, `crb`) moves the
//! unknown parameters: a chart of the physically consistent barycentric parameters.
//!
//! theta is barycentric per body (`barycentric`): m, izz_r about the reference point r and the
//! first moment h = m d (d = c - r). Consistent are m > 0 and `m izz_r - |h|^2 > 0` (izz about
//! the CoM > 0). The fit's coordinates of a body's unknowns are
//!
//! - `ln m` (mass unknown),
//! - `d_x = h_x / m`, `d_y = h_y / m` in metres (CoM unknown: the CoM's offset from r),
//! - `ln izz_c`, `izz_c = izz_r - |h|^2 / m` (izz unknown: the izz about the CoM),
//!
//! and back `m = e^(ln m)`, `h = m d`, `izz_r = e^(ln izz_c) + |h|^2 / m`. Why this one: every
//! point of R^p maps to a consistent body and every consistent body has one point (a
//! diffeomorphism onto the consistent set; the planar case of the log-Cholesky form of the
//! pseudo-inertia, Rucker & Wensing 2022), so a Gauss-Newton step can never leave the set and
//! needs no projection or clipping. Logs of m and izz_r (the chart with the CoM known) cannot hold
//! a signed h that starts at 0 (the CoM guess is r); h itself as a coordinate could step to
//! `m izz_r < |h|^2`. The offset d, not h, is the CoM coordinate: the reported CoM is `r + d`
//! and its scale (metres) does not depend on the mass, which after a capture is 170x off.
//! With the CoM known (h = 0) the chart is `ln m`, `ln izz_r`: relative, as before.
//!
//! A CoM is estimated only with its body's izz (`shared_types` refuses the model otherwise);
//! should izz_r be known with h unknown, `izz_r` stays as given and consistency is only flagged
//! (`barycentric::is_consistent`). Sigmas: the covariance of z mapped to theta first-order by
//! [`Chart::jacobian`], then to the reported values by `barycentric::reported_gradient`.

use crate::barycentric;
use nalgebra::SMatrix;
use shared_types::{BodyParam, MAX_BODIES, MAX_PARAMS};

/// One body with unknowns: its index and the slot in z of its (m, izz, h_x, h_y) unknowns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct BodySlots {
    body: usize,
    slots: [Option<usize>; 4],
}

/// A p x p matrix over the unknowns' slots (`dtheta_u / dz`, covariances).
pub type SlotMatrix = SMatrix<f64, MAX_PARAMS, MAX_PARAMS>;

/// The chart of the unknowns `unknown` (theta columns, in the order of z).
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    bodies: heapless::Vec<BodySlots, MAX_BODIES>,
    /// body of each slot
    body_of: [usize; MAX_PARAMS],
    p: usize,
}

impl Chart {
    pub fn new(unknown: &[usize]) -> Chart {
        let mut chart = Chart {
            bodies: heapless::Vec::new(),
            body_of: [0; MAX_PARAMS],
            p: unknown.len().min(MAX_PARAMS),
        };
        for (j, &c) in unknown.iter().enumerate().take(MAX_PARAMS) {
            let id = shared_types::ParamId::from_index(c);
            chart.body_of[j] = id.body;
            let at = match chart.bodies.iter().position(|b| b.body == id.body) {
                Some(at) => at,
                None => {
                    // at most MAX_BODIES distinct bodies (validated columns)
                    let _ = chart.bodies.push(BodySlots {
                        body: id.body,
                        slots: [None; 4],
                    });
                    chart.bodies.len() - 1
                }
            };
            if let Some(b) = chart.bodies.get_mut(at) {
                b.slots[id.param.offset()] = Some(j);
            }
        }
        chart
    }

    /// Number of coordinates.
    pub fn p(&self) -> usize {
        self.p
    }

    fn slots_of(&self, body: usize) -> Option<&BodySlots> {
        self.bodies.iter().find(|b| b.body == body)
    }

    /// z of the unknowns of `theta`; false when a body with unknowns is not consistent there
    /// (m <= 0, or izz about the CoM <= 0 with the izz unknown), z then undefined.
    pub fn to_z(&self, theta: &[f64], z: &mut [f64]) -> bool {
        for b in &self.bodies {
            let [m, izz_r, hx, hy] = barycentric::body_params(theta, b.body);
            if !(m > 0.0 && m.is_finite()) {
                return false;
            }
            if let Some(j) = b.slots[0] {
                z[j] = m.ln();
            }
            for (a, h) in [(2, hx), (3, hy)] {
                if let Some(j) = b.slots[a] {
                    z[j] = h / m;
                }
            }
            if let Some(j) = b.slots[1] {
                let izz_c = izz_r - (hx * hx + hy * hy) / m;
                if izz_c.is_nan() || izz_c <= 0.0 {
                    return false;
                }
                z[j] = izz_c.ln();
            }
        }
        z[..self.p].iter().all(|v| v.is_finite())
    }

    /// The unknown columns of `theta` at `z` (the known columns as they are).
    pub fn to_theta(&self, z: &[f64], theta: &mut [f64]) {
        for b in &self.bodies {
            let cols = barycentric::columns(b.body);
            let m = match b.slots[0] {
                Some(j) => z[j].exp(),
                None => theta[cols[0]],
            };
            theta[cols[0]] = m;
            for a in [2, 3] {
                if let Some(j) = b.slots[a] {
                    theta[cols[a]] = m * z[j];
                }
            }
            if let Some(j) = b.slots[1] {
                let (hx, hy) = (theta[cols[2]], theta[cols[3]]);
                theta[cols[1]] = z[j].exp() + (hx * hx + hy * hy) / m;
            }
        }
    }

    /// Column `j` of `dtheta / dz` at `theta`: the changes of the body's (m, izz_r, h_x, h_y)
    /// (`barycentric::columns` of the returned body) per unit of z_j.
    pub fn direction(&self, theta: &[f64], j: usize) -> (usize, [f64; 4]) {
        let body = self.body_of[j];
        let Some(b) = self.slots_of(body) else {
            return (body, [0.0; 4]);
        };
        let [m, izz_r, hx, hy] = barycentric::body_params(theta, body);
        let is = |a: usize| b.slots[a] == Some(j);
        let dm = if is(0) { m } else { 0.0 };
        let mut dh = [0.0; 2];
        for (a, h) in [(0, hx), (1, hy)] {
            if b.slots[2 + a].is_some() {
                // h = m d: through m (d fixed) and through d
                dh[a] = dm * h / m + if is(2 + a) { m } else { 0.0 };
            }
        }
        let di = if b.slots[1].is_some() {
            let h2 = hx * hx + hy * hy;
            let izz_c = izz_r - h2 / m;
            (if is(1) { izz_c } else { 0.0 }) + 2.0 * (hx * dh[0] + hy * dh[1]) / m
                - h2 * dm / (m * m)
        } else {
            0.0
        };
        (body, [dm, di, dh[0], dh[1]])
    }

    /// `J = dtheta_u / dz` at `theta` (rows and columns in slot order).
    pub fn jacobian(&self, theta: &[f64], out: &mut SlotMatrix) {
        out.fill(0.0);
        for j in 0..self.p {
            let (body, v) = self.direction(theta, j);
            if let Some(b) = self.slots_of(body) {
                for a in 0..4 {
                    if let Some(row) = b.slots[a] {
                        out[(row, j)] = v[a];
                    }
                }
            }
        }
    }

    /// `Cov_theta = J Cov_z J'` (first order) at `theta`, `p x p` blocks.
    pub fn covariance(
        &self,
        theta: &[f64],
        cov_z: &SlotMatrix,
        jacobian: &mut SlotMatrix,
        out: &mut SlotMatrix,
    ) {
        let p = self.p;
        self.jacobian(theta, jacobian);
        out.fill(0.0);
        for a in 0..p {
            for b in 0..=a {
                let mut v = 0.0;
                for j in 0..p {
                    let ja = jacobian[(a, j)];
                    if ja == 0.0 {
                        continue;
                    }
                    for k in 0..p {
                        v += ja * cov_z[(j, k)] * jacobian[(b, k)];
                    }
                }
                out[(a, b)] = v;
                out[(b, a)] = v;
            }
        }
    }

    /// Is `j` a CoM offset coordinate (metres, not a log)?
    pub fn is_offset(&self, j: usize) -> bool {
        self.slots_of(self.body_of[j]).is_some_and(|b| {
            b.slots[BodyParam::ComX.offset()] == Some(j)
                || b.slots[BodyParam::ComY.offset()] == Some(j)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::ParamId;

    fn col(body: usize, p: BodyParam) -> usize {
        ParamId::new(body, p).index()
    }

    /// Body 1 with every parameter unknown, body 0 with mass and izz (CoM known).
    fn chart() -> (Chart, [f64; MAX_PARAMS]) {
        let unknown = [
            col(0, BodyParam::Mass),
            col(1, BodyParam::ComX),
            col(0, BodyParam::Izz),
            col(1, BodyParam::Mass),
            col(1, BodyParam::Izz),
            col(1, BodyParam::ComY),
        ];
        let mut theta = [0.0; MAX_PARAMS];
        let (m, d, izz_c) = (3822.45, [1.5, 0.8], 8700.0);
        theta[col(0, BodyParam::Mass)] = 2552.0;
        theta[col(0, BodyParam::Izz)] = 7087.0;
        theta[col(1, BodyParam::Mass)] = m;
        theta[col(1, BodyParam::ComX)] = m * d[0];
        theta[col(1, BodyParam::ComY)] = m * d[1];
        theta[col(1, BodyParam::Izz)] = izz_c + m * (d[0] * d[0] + d[1] * d[1]);
        (Chart::new(&unknown), theta)
    }

    #[test]
    fn the_chart_inverts_and_reads_mass_offset_and_izz_about_the_com() {
        let (chart, theta) = chart();
        let mut z = [0.0; MAX_PARAMS];
        assert!(chart.to_z(&theta, &mut z));
        assert!((z[3] - 3822.45f64.ln()).abs() < 1e-12);
        assert!((z[1] - 1.5).abs() < 1e-12 && (z[5] - 0.8).abs() < 1e-12);
        assert!((z[4] - 8700.0f64.ln()).abs() < 1e-12);
        let mut back = [0.0; MAX_PARAMS];
        chart.to_theta(&z, &mut back);
        for c in 0..8 {
            assert!(
                (back[c] - theta[c]).abs() < 1e-9 * theta[c].abs().max(1.0),
                "column {c}"
            );
        }
    }

    #[test]
    fn every_point_of_the_chart_is_a_consistent_body() {
        let (chart, _) = chart();
        let mut theta = [0.0; MAX_PARAMS];
        // far corners: masses 7 g .. 160 t, izz about the CoM 1e-4 .. 2e5 kg m^2, CoM offsets
        // of +-10 m (in floating point izz_r holds m |d|^2 + izz_c: beyond these ranges the
        // rounding of that sum, ~1e-16 m |d|^2, would reach izz_c)
        for (k, lm) in [-5.0, 0.0, 11.0].into_iter().enumerate() {
            for li in [-7.0, 0.0, 12.0] {
                for d in [-10.0, 0.0, 1e-3, 10.0] {
                    let z = [lm, d, li, lm + 1.0, li - 2.0, -d * (k as f64)];
                    chart.to_theta(&z, &mut theta);
                    assert!(barycentric::is_consistent(&theta, 0));
                    assert!(barycentric::is_consistent(&theta, 1), "{z:?}");
                }
            }
        }
    }

    #[test]
    fn inconsistent_parameters_have_no_coordinates() {
        let (chart, mut theta) = chart();
        let mut z = [0.0; MAX_PARAMS];
        let izz = col(1, BodyParam::Izz);
        // izz about r less than the parallel-axis term m |d|^2
        theta[izz] = 0.5 * 3822.45 * (1.5f64 * 1.5 + 0.8 * 0.8);
        assert!(!chart.to_z(&theta, &mut z));
        theta[izz] = 1e6;
        theta[col(1, BodyParam::Mass)] = -1.0;
        assert!(!chart.to_z(&theta, &mut z));
    }

    #[test]
    fn the_jacobian_equals_finite_differences_of_the_inverse_map() {
        let (chart, theta) = chart();
        let mut z = [0.0; MAX_PARAMS];
        assert!(chart.to_z(&theta, &mut z));
        let mut j = SlotMatrix::zeros();
        chart.jacobian(&theta, &mut j);
        let unknown = [
            col(0, BodyParam::Mass),
            col(1, BodyParam::ComX),
            col(0, BodyParam::Izz),
            col(1, BodyParam::Mass),
            col(1, BodyParam::Izz),
            col(1, BodyParam::ComY),
        ];
        for k in 0..6 {
            let h = 1e-6;
            let (mut zp, mut zm) = (z, z);
            zp[k] += h;
            zm[k] -= h;
            let (mut tp, mut tm) = (theta, theta);
            chart.to_theta(&zp, &mut tp);
            chart.to_theta(&zm, &mut tm);
            for (row, &c) in unknown.iter().enumerate() {
                let fd = (tp[c] - tm[c]) / (2.0 * h);
                assert!(
                    (j[(row, k)] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                    "d theta[{c}] / d z{k}: {} vs {fd}",
                    j[(row, k)]
                );
            }
        }
    }

    #[test]
    fn with_the_com_known_the_chart_is_the_log_of_mass_and_izz() {
        let unknown = [col(2, BodyParam::Mass), col(2, BodyParam::Izz)];
        let chart = Chart::new(&unknown);
        let mut theta = [0.0; MAX_PARAMS];
        theta[unknown[0]] = 22.45;
        theta[unknown[1]] = 3.75;
        let mut z = [0.0; MAX_PARAMS];
        assert!(chart.to_z(&theta, &mut z));
        assert_eq!((z[0], z[1]), (22.45f64.ln(), 3.75f64.ln()));
        assert_eq!(chart.direction(&theta, 0), (2, [22.45, 0.0, 0.0, 0.0]));
        assert_eq!(chart.direction(&theta, 1), (2, [0.0, 3.75, 0.0, 0.0]));
        assert!(!chart.is_offset(0) && !chart.is_offset(1));
    }
}
