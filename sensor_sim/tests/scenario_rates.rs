//! Regression: an output period of more than MAX_RK4_STEPS steps (or an infinite one, when
//! output_rate * rk4_step underflows to 0) used to be accepted with steps_per_output silently
//! saturated to u64::MAX; it is now rejected naming output_rate.

use sensor_sim::Scenario;
use std::path::Path;

const SHIPPED: &str = include_str!("../../deploy/scenarios/case1_precapture.toml");

fn with(duration: &str, step: &str, rate: &str) -> Result<Scenario, String> {
    let t = SHIPPED
        .replace("duration = 30.0", &format!("duration = {duration}"))
        .replace("rk4_step = 0.001", &format!("rk4_step = {step}"))
        .replace("output_rate = 100.0", &format!("output_rate = {rate}"));
    Scenario::parse(&t, Path::new("rate.toml")).map_err(|e| e.to_string())
}

#[test]
fn output_periods_beyond_the_step_limit_are_rejected() {
    assert_eq!(with("30.0", "0.001", "100.0").unwrap().steps_per_output, 10);
    for (d, h, r) in [
        ("5e-324", "5e-324", "1e-300"), // output_rate * rk4_step underflows to 0
        ("30.0", "0.001", "1e-20"),     // 1e23 steps per output row
    ] {
        let e = with(d, h, r).unwrap_err();
        assert!(
            e.contains("rate.toml") && e.contains("output_rate = ") && e.contains("more than 1e9"),
            "{e}"
        );
    }
}
