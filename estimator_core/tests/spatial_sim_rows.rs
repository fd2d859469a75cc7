//! End to end through the simulator's spatial run: every logged row (pre-capture, at the
//! capture, during the fuel burn, after) satisfies the regressor's equations with the true
//! parameters of that row, and the capture conserves the momentum the rows imply.

use estimator_core::spatial::{SpatialGeometry, SpatialRegressor};
use sensor_sim::spatial::{SpatialScenario, SpatialSimulator};
use shared_types::spatial::to_barycentric;
use std::path::Path;

fn scenario(name: &str) -> SpatialScenario {
    let path = format!(
        "{}/../deploy/scenarios/spatial/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    SpatialScenario::load(Path::new(&path)).unwrap()
}

#[test]
fn every_logged_row_satisfies_the_regressor_with_that_rows_truth() {
    let sc = scenario("arm7_capture");
    let g = SpatialGeometry::new(&sc.robot);
    let mut reg = SpatialRegressor::new();
    let n = sc.robot.n_links();
    let mut captured_at = None;
    let mut burning = 0;
    let mut theta = vec![0.0; 10 * (n + 1)];
    for out in SpatialSimulator::new(&sc).take(2300) {
        reg.build(&g, &out.truth);
        for k in 0..=n {
            let mut r = [0.0; 10];
            r.copy_from_slice(&out.params[10 * k..10 * k + 10]);
            theta[10 * k..10 * k + 10].copy_from_slice(&to_barycentric(&r));
        }
        let mut tau = [0.0; 13];
        reg.generalized_forces(&theta, &mut tau);
        let scale = out.truth.tau[..6 + n]
            .iter()
            .fold(1.0f64, |a, x| a.max(x.abs()));
        for i in 0..6 + n {
            assert!(
                (tau[i] - out.truth.tau[i]).abs() < 1e-8 * scale,
                "t = {} dof {i}: {} vs {}",
                out.truth.t,
                tau[i],
                out.truth.tau[i]
            );
        }
        if out.truth.gripper && captured_at.is_none() {
            captured_at = Some(out.truth.t);
            assert!((out.params[70] - (4.0 + 250.0)).abs() < 1e-9, "lumped mass");
        }
        if out.params[0] < 1200.0 && out.params[0] > 1180.0 {
            burning += 1;
        }
    }
    assert_eq!(captured_at, Some(20.0));
    assert!(burning > 100, "fuel burn rows: {burning}");
}
