//! The spatial output-error model's propagated sensitivities against central differences of
//! whole simulated trajectories (a physics reference: the simulator itself, perturbed), for
//! the spatial tests that check them (`spatial_output_error`, `spatial_tangent_jacobian`).

/// The sensitivities a pass propagates over `samples[..=100]` (`S_(k+1) = Phi_k S_k +
/// [0 | Gamma_k]`) against central differences of whole simulated trajectories, in z's units
/// (1 state-scale on the state, 1e-4 parameter-scale on a parameter): the worst column's
/// relative error at sample 100.
pub fn worst_sensitivity_error(
    m: &mut estimator_core::spatial::output_error::SpatialOutputModel,
    samples: &[shared_types::spatial::SpatialSample],
    reported: &[f64],
) -> f64 {
    use estimator_core::spatial::output_error::{
        difference, measured_state, retract, SpatialPass, SPATIAL_MAX_ERR,
    };
    let (n, nx, nz) = (m.n_links(), m.nx(), m.nz());
    let x0 = measured_state(&samples[0]);
    let mut pass = SpatialPass::new(m);
    pass.begin(m, &x0);
    for k in 0..100 {
        pass.take(m, reported, samples, k).unwrap();
    }
    let nominal = m.simulate(&x0, samples, reported).unwrap();
    let mut worst = 0.0f64;
    for c in 0..nz {
        let eps = if c < nx { 1.0 } else { 1e-4 };
        let mut run = |sign: f64| {
            if c < nx {
                let mut dx = [0.0; SPATIAL_MAX_ERR];
                dx[c] = sign * eps * m.x_scale(c);
                m.simulate(&retract(&x0, &dx, n), samples, reported)
                    .unwrap()
            } else {
                let mut rep = reported.to_vec();
                rep[m.unknown()[c - nx].index()] += sign * eps * m.p_scale(c - nx);
                m.simulate(&x0, samples, &rep).unwrap()
            }
        };
        let (plus, minus) = (run(1.0), run(-1.0));
        let (mut dp, mut dm) = ([0.0; SPATIAL_MAX_ERR], [0.0; SPATIAL_MAX_ERR]);
        difference(&plus[100], &nominal[100], n, &mut dp);
        difference(&minus[100], &nominal[100], n, &mut dm);
        let fd: Vec<f64> = (0..nx).map(|i| (dp[i] - dm[i]) / (2.0 * eps)).collect();
        let norm = fd.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(norm > 0.0, "column {c} has no effect");
        let err = (0..nx)
            .map(|i| (pass.sens.get(i, c) - fd[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        worst = worst.max(err / norm);
    }
    worst
}
