//! `[estimator.noise]` on spatial robots: the equation error of eq. 31 from the noise of a
//! spatial sample's coordinates, through the generic linearization and whitening of
//! [`crate::noise`] (the planar robot's, the same code).
//!
//! The noisy coordinates (INTERFACE.md, spatial `[estimator.noise]`): the base attitude as a
//! small rotation vector in base axes (`attitude`, else `q`), the joint angles (`q`), every
//! rate (`dq`) and every acceleration (`ddq`). The base position drops out of the regressor
//! (translation invariance: only differences of body origins and the measured acceleration
//! enter), so its noise does not enter the equations. `Y` is a quadratic form in the rates
//! (no linear term) with the accelerations zero, and linear in the accelerations, so those
//! derivatives are exact; the attitude and joint angles by central differences.

use super::kinematics::SpatialGeometry;
use super::regressor::SpatialRegressor;
#[cfg(test)]
use super::regressor::SpatialRegressorMatrix;
use crate::noise::{EquationNoiseN, UnknownColumns, ANGLE_STEP};
use glam::{DQuat, DVec3};
use nalgebra::SMatrix;
use shared_types::spatial::{
    SpatialSample, SPATIAL_MAX_DOF, SPATIAL_MAX_LINKS, SPATIAL_MAX_PARAMS,
};
use shared_types::NoiseConfig;

/// Largest number of noisy coordinates of a spatial sample: the attitude's three, the joint
/// angles, every rate and every acceleration.
pub const SPATIAL_MAX_NOISY: usize = 3 + SPATIAL_MAX_LINKS + 2 * SPATIAL_MAX_DOF;

/// The spatial unknowns' covariance shape.
pub type SpatialCovariance = SMatrix<f64, SPATIAL_MAX_PARAMS, SPATIAL_MAX_PARAMS>;

/// The spatial robot's equation noise (model: the noise levels; data: the derivative
/// workspace of [`EquationNoiseN`] and three regressors, sized in `new`).
#[derive(Debug, Clone)]
pub struct SpatialEquationNoise {
    config: NoiseConfig,
    core: EquationNoiseN<SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS, SPATIAL_MAX_NOISY>,
    center: SpatialRegressor,
    perturbed: SpatialRegressor,
    minus: SpatialRegressor,
}

/// `s` with the base attitude turned by the rotation vector `phi` (base axes).
fn rotated(s: &SpatialSample, phi: DVec3) -> SpatialSample {
    let mut out = *s;
    let q = DQuat::from_xyzw(s.q[4], s.q[5], s.q[6], s.q[3]) * DQuat::from_scaled_axis(phi);
    out.q[3..7].copy_from_slice(&[q.w, q.x, q.y, q.z]);
    out
}

impl SpatialEquationNoise {
    pub fn new(config: &NoiseConfig) -> Self {
        SpatialEquationNoise {
            config: *config,
            core: EquationNoiseN::new(),
            center: SpatialRegressor::new(),
            perturbed: SpatialRegressor::new(),
            minus: SpatialRegressor::new(),
        }
    }

    pub fn config(&self) -> &NoiseConfig {
        &self.config
    }

    /// Fills `D_j` for every noisy coordinate of `s` and factors the row covariance R at the
    /// barycentric parameters `theta` with the unknowns' covariance `uncertainty`
    /// ([`EquationNoiseN::factor`]). Returns false if R is not positive definite.
    pub fn linearize(
        &mut self,
        g: &SpatialGeometry,
        s: &SpatialSample,
        theta: &[f64],
        unknown: &impl UnknownColumns<SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS>,
        uncertainty: &SpatialCovariance,
    ) -> bool {
        let n_dof = g.n_dof();
        self.core.begin(n_dof, 10 * g.n_bodies());
        self.center.build(g, s);
        let attitude = self.config.attitude.unwrap_or(self.config.q);
        for axis in DVec3::AXES {
            let plus = rotated(s, axis * ANGLE_STEP);
            let minus = rotated(s, -axis * ANGLE_STEP);
            self.central(
                g,
                &plus,
                &minus,
                2.0 * ANGLE_STEP,
                attitude * attitude,
                theta,
            );
        }
        let q2 = self.config.q * self.config.q;
        for k in 0..g.n_links {
            let (mut plus, mut minus) = (*s, *s);
            plus.q[7 + k] += ANGLE_STEP;
            minus.q[7 + k] -= ANGLE_STEP;
            self.central(g, &plus, &minus, 2.0 * ANGLE_STEP, q2, theta);
        }
        let mut rates = *s;
        rates.ddq = [0.0; SPATIAL_MAX_DOF];
        self.center.build(g, &rates);
        let dq2 = self.config.dq * self.config.dq;
        for dof in 0..n_dof {
            let (mut plus, mut minus) = (rates, rates);
            plus.dq[dof] += 1.0;
            minus.dq[dof] -= 1.0;
            self.central(g, &plus, &minus, 2.0, dq2, theta);
        }
        let ddq2 = self.config.ddq * self.config.ddq;
        for dof in 0..n_dof {
            let mut unit = *s;
            unit.dq = [0.0; SPATIAL_MAX_DOF];
            unit.ddq = [0.0; SPATIAL_MAX_DOF];
            unit.ddq[dof] = 1.0;
            self.perturbed.build(g, &unit);
            self.core.push_linear(&self.perturbed.y, ddq2);
        }
        self.core.factor(theta, unknown, uncertainty)
    }

    fn central(
        &mut self,
        g: &SpatialGeometry,
        plus: &SpatialSample,
        minus: &SpatialSample,
        span: f64,
        variance: f64,
        theta: &[f64],
    ) {
        self.perturbed.build(g, plus);
        self.minus.build(g, minus);
        self.core.push_central(
            &self.perturbed.y,
            &self.minus.y,
            &self.center.y,
            span,
            variance,
            theta,
        );
    }

    /// The generic linearization and whitening of the last [`Self::linearize`].
    pub fn equations(
        &mut self,
    ) -> &mut EquationNoiseN<SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS, SPATIAL_MAX_NOISY> {
        &mut self.core
    }

    /// Row covariance R of the last [`Self::linearize`].
    pub fn row_covariance(&self) -> SMatrix<f64, SPATIAL_MAX_DOF, SPATIAL_MAX_DOF> {
        self.core.row_covariance()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::tests::Normal;
    use shared_types::spatial::{SpatialModelFile, SPATIAL_MAX_PARAMS};
    use std::path::Path;

    const ROBOT: &str = r#"
kind = "spatial"
name = "small"
[[bodies]]
name = "base"
mass = 400.0
com = [0.02, -0.01, 0.05]
inertia = [120.0, 100.0, 90.0, 2.0, -1.0, 0.5]
[[bodies]]
name = "link1"
joint_pos = [0.6, 0.0, 0.4]
joint_axis = [0.0, 0.0, 1.0]
mass = 15.0
com = [0.4, 0.02, 0.0]
inertia = [0.1, 0.9, 0.9, 0.0, 0.01, 0.0]
[[bodies]]
name = "link2"
joint_pos = [0.8, 0.0, 0.0]
joint_axis = [0.0, 1.0, 0.0]
mass = 10.0
com = [0.35, 0.0, 0.03]
inertia = [0.06, 0.5, 0.5, 0.0, 0.0, 0.0]
[estimator]
estimate = ["link2.mass", "link2.izz"]
p0 = 1.0e6
forgetting = 1.0
[estimator.noise]
q = 2.0e-3
dq = 3.0e-3
ddq = 2.0e-3
attitude = 4.0e-3
"#;

    /// No unknowns: R is the equation error's covariance at the parameters.
    struct NoUnknowns;
    impl UnknownColumns<SPATIAL_MAX_DOF, SPATIAL_MAX_PARAMS> for NoUnknowns {
        fn n_unknown(&self) -> usize {
            0
        }
        fn unknown_entry(&self, _: &SpatialRegressorMatrix, _: usize, _: usize) -> f64 {
            0.0
        }
        fn known_part(
            &self,
            y: &SpatialRegressorMatrix,
            row: usize,
            theta: &[f64],
            n_params: usize,
        ) -> f64 {
            (0..n_params).map(|c| y[(row, c)] * theta[c]).sum()
        }
    }

    /// The row covariance R against the Monte-Carlo covariance of the equation error
    /// `Y(z) theta - Y(z + n) theta` (20 000 draws of the noise as the simulator draws it:
    /// the attitude turned by a random rotation vector in base axes, Gaussian angles, rates,
    /// accelerations and base position, which must drop out), with every noise and with the
    /// attitude's alone.
    #[test]
    fn row_covariance_matches_the_monte_carlo_equation_error() {
        let model = SpatialModelFile::parse(ROBOT, Path::new("small.toml")).unwrap();
        let noise = model.estimator.noise.unwrap();
        let attitude_only = NoiseConfig {
            q: 1e-12,
            dq: 1e-12,
            ddq: 1e-12,
            ..noise
        };
        for (cfg, seed) in [(noise, 11), (attitude_only, 12)] {
            check_against_monte_carlo(&model, &cfg, seed);
        }
    }

    fn check_against_monte_carlo(model: &SpatialModelFile, noise: &NoiseConfig, seed: u64) {
        let g = SpatialGeometry::new(&model.robot);
        let mut theta = [0.0; SPATIAL_MAX_PARAMS];
        model.robot.barycentric_theta(&mut theta);
        let mut s = SpatialSample::zeroed(2);
        let quat = DQuat::from_scaled_axis(DVec3::new(0.3, -0.5, 0.8));
        s.q[..9].copy_from_slice(&[1.0, -2.0, 0.5, quat.w, quat.x, quat.y, quat.z, 0.4, -0.7]);
        s.dq[..8].copy_from_slice(&[0.02, -0.01, 0.03, 0.05, -0.04, 0.06, 0.4, -0.3]);
        s.ddq[..8].copy_from_slice(&[0.01, 0.02, -0.03, 0.02, 0.01, -0.02, 0.2, 0.15]);
        let mut eq = SpatialEquationNoise::new(noise);
        assert!(eq.linearize(&g, &s, &theta, &NoUnknowns, &SpatialCovariance::zeros()));
        let r = eq.row_covariance();

        let (n_dof, draws) = (g.n_dof(), 20_000);
        let mut reg = SpatialRegressor::new();
        reg.build(&g, &s);
        let mut f0 = [0.0; SPATIAL_MAX_DOF];
        reg.generalized_forces(&theta, &mut f0);
        let mut rng = Normal(seed);
        let mut cov = SMatrix::<f64, SPATIAL_MAX_DOF, SPATIAL_MAX_DOF>::zeros();
        let mut f = [0.0; SPATIAL_MAX_DOF];
        let attitude = noise.attitude.unwrap();
        for _ in 0..draws {
            let phi = DVec3::new(rng.next(), rng.next(), rng.next()) * attitude;
            let mut m = rotated(&s, phi);
            for i in 0..3 {
                m.q[i] += 0.1 * rng.next();
            }
            for k in 0..2 {
                m.q[7 + k] += noise.q * rng.next();
            }
            for d in 0..n_dof {
                m.dq[d] += noise.dq * rng.next();
                m.ddq[d] += noise.ddq * rng.next();
            }
            reg.build(&g, &m);
            reg.generalized_forces(&theta, &mut f);
            for a in 0..n_dof {
                for b in 0..n_dof {
                    cov[(a, b)] += (f[a] - f0[a]) * (f[b] - f0[b]) / draws as f64;
                }
            }
        }
        for a in 0..n_dof {
            if cov[(a, a)] < 1e-20 {
                // a row the noise does not reach (the attitude alone: none should be)
                assert!(r[(a, a)] < 1e-18, "R[{a},{a}] = {}", r[(a, a)]);
                continue;
            }
            let ratio = r[(a, a)] / cov[(a, a)];
            assert!(
                (ratio - 1.0).abs() < 0.05,
                "{noise:?}: R[{a},{a}] / MC = {ratio}"
            );
            for b in 0..a {
                let (rc, mc) = (
                    r[(a, b)] / (r[(a, a)] * r[(b, b)]).sqrt(),
                    cov[(a, b)] / (cov[(a, a)] * cov[(b, b)]).sqrt(),
                );
                assert!(
                    (rc - mc).abs() < 0.03,
                    "{noise:?}: correlation [{a},{b}]: {rc} vs {mc}"
                );
            }
        }
    }
}
