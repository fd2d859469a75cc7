//! A scenario's `[estimator.sensor_range]` reaches the estimator's model (and so its checks),
//! validated like the model file's.

use sensor_sim::Scenario;
use std::path::Path;

const SHIPPED: &str = include_str!("../../deploy/scenarios/full_capture_medium.toml");

fn with_range(range: &str) -> Result<Scenario, String> {
    let at = "[estimator.post_capture]";
    assert!(SHIPPED.contains(at));
    let text = SHIPPED.replace(at, &format!("[estimator.sensor_range]\n{range}\n\n{at}"));
    Scenario::parse(&text, Path::new("range.toml")).map_err(|e| e.to_string())
}

#[test]
fn the_sensor_range_is_handed_to_the_model() {
    let s = with_range("joint_rate = 1.5\nbase_force = 40.0").unwrap();
    let r = s.prior_model().estimator.sensor_range;
    assert_eq!(
        (r.joint_rate, r.base_force, r.joint_torque),
        (Some(1.5), Some(40.0), None)
    );
    assert!(s.prior_model().to_toml().contains("joint_rate = 1.5"));
    let plain = Scenario::parse(SHIPPED, Path::new("ok.toml")).unwrap();
    assert!(plain.prior_model().estimator.sensor_range.is_empty());
}

#[test]
fn a_bad_sensor_range_is_refused_naming_the_key() {
    let e = with_range("joint_rate = 0.0").unwrap_err();
    assert!(
        e.contains("range.toml") && e.contains("estimator.sensor_range.joint_rate = 0"),
        "{e}"
    );
    let e = with_range("joint_speed = 1.0").unwrap_err();
    assert!(e.contains("joint_speed"), "{e}");
}
