//! The deadline counters travel from the loops through the status messages to the logs and the
//! monitor's run summary. Exact counts without depending on the machine's speed: a zero budget
//! makes every tick a budget miss, a 1 us period with no tolerance makes every realtime tick
//! late (one hop takes far longer), a zero overrun tolerance makes every realtime tick an
//! overrun (a wake-up is never exactly on its due time). The counting itself is unit-tested
//! against a simulated clock (`estimator::runtime::timing`, `sensor_sim::schedule`).

use system_tests::{
    estimator_run, prefix, read, scenario_with_duration, scratch, sensor_sim_run, simulate,
    spawn_logged, spawn_plain_monitor, wait_run_ok,
};

const TICKS: u64 = 101; // 1 s at the scenario's 100 Hz output

fn run(tag: &str, mode: &str) -> (String, String, String) {
    let dir = scratch(tag);
    let sc = scenario_with_duration("case2_postcapture_medium", 1.0, &dir);
    let sim = dir.join("sim");
    simulate(&sc, &sim);
    let p = prefix(tag);
    let mut monitor = spawn_plain_monitor(&dir, &p);
    let mut estimator = spawn_logged(
        estimator_run(&p, &sim.join("model.toml")).args([
            "--budget-us",
            "0",
            "--period-us",
            "1",
            "--late-tolerance-us",
            "0",
        ]),
        &dir,
        "estimator",
    );
    let mut simp = spawn_logged(
        sensor_sim_run(&p, &sc)
            .args(["--mode", mode, "--rate", "200", "--ack-monitor"])
            .args(["--overrun-tolerance-us", "0"]),
        &dir,
        "sensor_sim",
    );
    wait_run_ok(&mut simp, &mut estimator, &mut monitor);
    (
        read(&dir.join("estimator.log")),
        read(&dir.join("sensor_sim.log")),
        read(&dir.join("monitor/summary.txt")),
    )
}

#[test]
fn realtime_budget_misses_late_ticks_and_overruns_reach_the_logs_and_the_summary() {
    let (est, sim, summary) = run("deadl_rt", "realtime");
    assert!(
        est.contains(&format!(
            "{TICKS} ticks processed, 0 incomplete, 0 duplicates, 0 gaps"
        )),
        "{est}"
    );
    assert!(
        est.contains(&format!("{TICKS} budget misses, {TICKS} late ticks")),
        "{est}"
    );
    assert!(
        sim.contains(&format!("schedule: {TICKS} overruns, 0 skipped")),
        "{sim}"
    );
    assert!(
        summary.contains(&format!(
            "deadlines (realtime): estimator {TICKS} budget misses, {TICKS} late ticks; \
             sensor schedule {TICKS} overruns, 0 skipped"
        )),
        "{summary}"
    );
    assert!(summary.contains("end to end"), "{summary}");
}

#[test]
fn lockstep_counts_budget_misses_but_no_late_ticks_or_overruns() {
    let (est, sim, summary) = run("deadl_ls", "lockstep");
    assert!(
        est.contains(&format!("{TICKS} budget misses, 0 late ticks")),
        "{est}"
    );
    assert!(sim.contains("schedule: 0 overruns, 0 skipped"), "{sim}");
    assert!(
        summary.contains(&format!(
            "deadlines (lockstep: late ticks not counted): estimator {TICKS} budget misses, \
             0 late ticks; sensor schedule 0 overruns, 0 skipped"
        )),
        "{summary}"
    );
}
