//! The benchmark baselines (`benches/support/baselines.rs`) compute what `Estimator::step`
//! computes, so the step benchmark compares like with like.

#[path = "../benches/support/baselines.rs"]
mod baselines;

use baselines::{paper_columns, robot, samples, truth, NaiveDynamic, Unknowns, WholeSystem};
use estimator_core::Estimator;
use nalgebra::DMatrix;

fn max_relative_difference(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1e-300))
        .fold(0.0, f64::max)
}

#[test]
fn whole_system_regressor_equals_modular_regressor() {
    for n in 1..=8 {
        let model = robot(n, Unknowns::All);
        let whole = WholeSystem::new(&model);
        let g = model.robot.geometry();
        let mut reg = estimator_core::regressor::Regressor::new();
        for s in samples(&model, 50).iter().step_by(7) {
            reg.build(&g, s);
            let y = whole.regressor(s);
            // the paper's columns (mass, izz); the first-moment ones are checked against the
            // Lagrange equations in regressor_vs_lagrange
            let paper = |c: usize| {
                let (cm, ci) = paper_columns(c / 2);
                if c % 2 == 0 {
                    cm
                } else {
                    ci
                }
            };
            let y = DMatrix::from_fn(g.n_dof(), 2 * g.n_bodies(), |r, c| y[(r, paper(c))]);
            let ours = DMatrix::from_fn(g.n_dof(), 2 * g.n_bodies(), |r, c| reg.y[(r, paper(c))]);
            let scale = ours.amax();
            assert!(
                (&y - &ours).amax() <= 1e-12 * scale,
                "{n} links: |Y_whole - Y| = {:e} (|Y| = {scale:e})",
                (&y - &ours).amax()
            );
        }
    }
}

/// Samples of the transient (P still near p0 = 1e6, S = lambda I + Y P Y' condition number
/// up to ~1e12): the explicit inverse of the whole-system baseline loses digits there.
const TRANSIENT: usize = 100;

#[test]
fn baselines_produce_the_estimates_of_estimator_step() {
    for n in 1..=8 {
        for unknowns in Unknowns::ALL {
            let model = robot(n, unknowns);
            let mut ours = Estimator::new(&model).unwrap();
            let mut naive = NaiveDynamic::new(&model);
            let mut whole = WholeSystem::new(&model);
            let (mut naive_all, mut naive_late) = (0.0f64, 0.0f64);
            let (mut whole_early, mut whole_late) = (0.0f64, 0.0f64);
            for (i, s) in samples(&model, 1500).iter().enumerate() {
                ours.step(s).unwrap();
                naive.step(s);
                whole.step(s);
                let theta = ours.rls().theta();
                let dn = max_relative_difference(naive.theta_u(), theta);
                let dw = max_relative_difference(whole.theta_u(), theta);
                naive_all = naive_all.max(dn);
                if i < TRANSIENT {
                    whole_early = whole_early.max(dw);
                } else {
                    naive_late = naive_late.max(dn);
                    whole_late = whole_late.max(dw);
                }
            }
            let label = format!("{n} links, {} unknowns", unknowns.label());
            eprintln!(
                "{label}: naive {naive_all:.1e} (after {TRANSIENT} samples {naive_late:.1e}), \
                 whole-system first {TRANSIENT} {whole_early:.1e}, after {whole_late:.1e}"
            );
            assert!(naive_all < 5e-9, "{label}: naive differs by {naive_all:e}");
            assert!(
                naive_late < 1e-9,
                "{label}: naive differs by {naive_late:e}"
            );
            assert!(
                whole_late < 1e-9,
                "{label}: whole-system differs by {whole_late:e}"
            );
            assert!(
                whole_early < 1e-2,
                "{label}: whole-system differs by {whole_early:e}"
            );
            // the stream really identifies the parameters (the comparison is not vacuous)
            let t = truth(n);
            for (j, id) in model.estimator.estimate.iter().enumerate() {
                let want = t[id.index()];
                let got = ours.rls().theta()[j];
                assert!(
                    ((got - want) / want).abs() < 1e-6,
                    "{label}: {got} vs {want}"
                );
            }
        }
    }
}
