//! The log of the estimator's own model for the spatial trajectory tests (estimator_core's
//! tests only: `spatial_common` is shared with sensor_sim's, which have no estimator_core).

use crate::spatial_common::{Normal, PAPER_NOISE};
use estimator_core::spatial::dynamics::SpatialStateVec;
use estimator_core::spatial::output_error::{retract, SpatialOutputModel, SPATIAL_MAX_ERR};
use estimator_core::spatial::SpatialGeometry;
use sensor_sim::spatial::SpatialScenario;
use shared_types::spatial::SpatialSample;

/// The log of the estimator's own model along the template's forces: the pre-capture truth
/// up to the template's capture sample, from there (the same state) the post-capture truth;
/// with `rng` every channel noisy at `PAPER_NOISE`.
pub fn model_log(
    sc: &SpatialScenario,
    template: &[SpatialSample],
    params: &[Vec<f64>],
    mut rng: Option<&mut Normal>,
) -> Vec<SpatialSample> {
    let geometry = SpatialGeometry::new(&sc.robot);
    let mut m = SpatialOutputModel::new(&geometry, &[], &params[0], &PAPER_NOISE);
    let (n, nd, nc) = (m.n_links(), m.n_dof(), 7 + m.n_links());
    let capture = template.iter().position(|s| s.gripper);
    let mut x: SpatialStateVec =
        estimator_core::spatial::output_error::measured_state(&template[0]);
    let mut out = Vec::with_capacity(template.len());
    for (k, s) in template.iter().enumerate() {
        let truth = match capture {
            Some(c) if k >= c => &params[c],
            _ => &params[0],
        };
        let mut udot = [0.0; 13];
        m.accelerations(&x, &s.tau, truth, &mut udot).unwrap();
        let mut y = x;
        let mut sample = *s;
        if let Some(rng) = rng.as_deref_mut() {
            let mut dx = [0.0; SPATIAL_MAX_ERR];
            for (i, v) in dx.iter_mut().enumerate().take(2 * nd) {
                *v = rng.next() * m.x_scale(i);
            }
            y = retract(&x, &dx, n);
            for v in udot.iter_mut().take(nd) {
                *v += rng.next() * PAPER_NOISE.ddq;
            }
        }
        sample.q[..nc].copy_from_slice(&y[..nc]);
        sample.dq[..nd].copy_from_slice(&y[nc..nc + nd]);
        sample.ddq[..nd].copy_from_slice(&udot[..nd]);
        out.push(sample);
        if k + 1 < template.len() {
            x = m.step(&x, template, k, truth, false).unwrap();
        }
    }
    out
}
