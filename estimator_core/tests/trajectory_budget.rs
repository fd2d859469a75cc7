//! The trajectory fit's work per tick is counted in RK4 sub-steps (a sample's tangent costs
//! its sub-step count of tangent steps): a tick takes at most `samples_per_tick` samples of its
//! pass and stops early once their sub-steps reach `samples_per_tick x NOMINAL_SUBSTEPS`, after
//! at least `FLOOR_SAMPLES_PER_TICK`; the window's capacity holds a pass's length at that floor.
//! Counts, not time.

mod common;

#[path = "../benches/support/baselines.rs"]
mod baselines;

use estimator_core::output_error::{MAX_SUBSTEPS, NOMINAL_SUBSTEPS};
use estimator_core::trajectory::{
    TrajectoryEstimator, BOOT_SAMPLES, FLOOR_SAMPLES_PER_TICK, WINDOW_CAPACITY,
};

/// The paper robot's benchmark stream (4 links, 10 unknowns; its samples take 1-3 sub-steps):
/// no tick's sub-steps go past the budget by more than its last sample's, a tick cut short by
/// the budget has spent it and took at least the floor, and the cut happens on this stream.
#[test]
fn a_tick_takes_samples_until_their_substeps_reach_the_budget() {
    let model = baselines::robot(4, baselines::Unknowns::Ten);
    let g = model.robot.geometry();
    let unknown = common::unknowns(&model);
    let mut theta = [0.0; shared_types::MAX_PARAMS];
    model.robot.theta(&mut theta);
    let mut fit = TrajectoryEstimator::new(&g, &unknown, &common::PAPER_NOISE, None, &theta)
        .with_forgetting(model.estimator.forgetting);
    let per_tick = fit.samples_per_tick();
    let budget = per_tick * NOMINAL_SUBSTEPS;
    let (mut cut, mut full, mut taken) = (0, 0, 0);
    let mut worst = 0;
    for s in baselines::samples(&model, 3000) {
        let before = fit.substep_counts().1;
        let tick = fit.step(&s);
        assert!(tick.samples <= per_tick, "{tick:?}");
        // the pass's sub-steps are the model's (besides the start's simulations)
        assert!(tick.substeps as u64 <= fit.substep_counts().1 - before);
        assert!(
            tick.substeps <= tick.samples * MAX_SUBSTEPS,
            "{tick:?}: more than {MAX_SUBSTEPS} a sample"
        );
        if tick.samples > FLOOR_SAMPLES_PER_TICK {
            // all but the last sample stayed below the budget
            assert!(
                tick.substeps < budget + MAX_SUBSTEPS,
                "{tick:?}, budget {budget}"
            );
        }
        let ended = tick.pass_done || tick.restarted;
        if tick.samples > 0 && tick.samples < per_tick && !ended {
            assert!(tick.samples >= FLOOR_SAMPLES_PER_TICK, "{tick:?}");
            assert!(
                tick.substeps >= budget,
                "{tick:?}: cut short below the budget"
            );
            cut += 1;
        }
        if tick.samples == per_tick {
            full += 1;
        }
        taken += tick.samples;
        worst = worst.max(tick.substeps);
    }
    println!(
        "{per_tick} samples per tick, budget {budget} sub-steps: {full} full ticks, {cut} cut \
         short, {taken} samples taken, most sub-steps in a tick {worst}, passes {}",
        fit.passes()
    );
    assert!(cut > 0, "the budget never cut a tick short on this stream");
    assert!(full > cut);
    assert!(fit.passes() > 10);
}

/// The window's capacity against the worst case: every sample of every pass at
/// `MAX_SUBSTEPS`, so every tick takes the floor. Unconverged, a pass over `L` samples takes
/// `ceil(L / F)` ticks, one sample arriving in each after the first; at its end it drops
/// `L - BOOT_SAMPLES`, and the next pass begins over `BOOT_SAMPLES + ceil(L / F)` samples. The
/// longest window (just before a pass ends) stays below the capacity at the fixed point.
#[test]
fn the_window_holds_a_pass_at_the_floor_rate() {
    let f = FLOOR_SAMPLES_PER_TICK;
    let mut len = BOOT_SAMPLES;
    let mut longest = 0;
    for _ in 0..200 {
        let ticks = len.div_ceil(f);
        longest = longest.max(len + ticks - 1);
        len = BOOT_SAMPLES + ticks;
    }
    println!("floor {f}: passes settle at {len} samples, the window at most {longest}");
    assert!(longest < WINDOW_CAPACITY, "{longest} >= {WINDOW_CAPACITY}");
}
