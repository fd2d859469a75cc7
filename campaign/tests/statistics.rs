//! The figures over draws on synthetic errors of a known distribution.

use campaign::stats::{Accumulator, DrawError, Row};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

#[test]
fn exact_figures_on_a_small_set() {
    let mut a = Accumulator::default();
    for (error, sigma) in [(1.0, 1.0), (-1.0, 0.5), (3.0, 2.0)] {
        a.add(DrawError { error, sigma });
    }
    assert_eq!(a.draws, 3);
    assert_eq!(a.mean_error(), Some(1.0));
    assert!((a.rms_error().unwrap() - (11.0_f64 / 3.0).sqrt()).abs() < 1e-15);
    // (1 + 4 + 2.25) / 3
    assert!((a.anees().unwrap() - 7.25 / 3.0).abs() < 1e-15);
    assert!((a.mean_sigma().unwrap() - 3.5 / 3.0).abs() < 1e-15);
    let row = Row {
        method: "rls".into(),
        parameter: "base.mass".into(),
        t: 1.0,
        truth: 50.0,
        stats: a,
        bound: Some(0.5),
    };
    assert!((row.rms_over_bound().unwrap() - 2.0 * (11.0_f64 / 3.0).sqrt()).abs() < 1e-14);
    assert_eq!(row.pct(a.mean_error()), Some(2.0));
}

#[test]
fn gaussian_errors_give_their_bias_rms_and_consistency() {
    // errors N(mu, s^2) with an honest sigma s: ANEES -> 1 + (mu / s)^2, RMS -> sqrt(mu^2 + s^2)
    let (mu, s, n) = (0.3, 2.0, 40_000);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let dist = Normal::new(mu, s).unwrap();
    let mut honest = Accumulator::default();
    let mut overconfident = Accumulator::default();
    for _ in 0..n {
        let e = dist.sample(&mut rng);
        honest.add(DrawError { error: e, sigma: s });
        overconfident.add(DrawError {
            error: e,
            sigma: s / 3.0,
        });
    }
    // 4-5 standard errors of each estimate
    let se = s / (n as f64).sqrt();
    assert!((honest.mean_error().unwrap() - mu).abs() < 5.0 * se);
    let rms = (mu * mu + s * s).sqrt();
    assert!((honest.rms_error().unwrap() / rms - 1.0).abs() < 0.02);
    let anees = 1.0 + (mu / s).powi(2);
    // var of (e/s)^2 for e/s ~ N(m, 1): 2 + 4 m^2
    let se_anees = ((2.0 + 4.0 * (mu / s).powi(2)) / n as f64).sqrt();
    assert!((honest.anees().unwrap() - anees).abs() < 5.0 * se_anees);
    assert!((overconfident.anees().unwrap() / (9.0 * anees) - 1.0).abs() < 0.05);
}

#[test]
fn no_draw_zero_sigma_and_non_finite_draws_are_said() {
    let empty = Accumulator::default();
    assert_eq!(empty.rms_error(), None);
    assert_eq!(empty.anees(), None);

    let mut a = Accumulator::default();
    a.add(DrawError {
        error: f64::NAN,
        sigma: 1.0,
    });
    a.add(DrawError {
        error: 2.0,
        sigma: 0.0,
    });
    assert_eq!((a.draws, a.non_finite, a.withheld), (1, 1, 0));
    assert_eq!(a.rms_error(), Some(2.0));
    // a zero sigma with a non-zero error is infinitely over-confident: no ANEES figure
    assert_eq!(a.anees(), None);
}

/// A draw whose estimator withholds its sigma (infinite: not yet known; NaN: none) is counted,
/// its error still enters the mean and RMS, and the ANEES is over the draws with a sigma;
/// `campaign.csv` says how many withheld it.
#[test]
fn withheld_sigmas_are_counted_not_dropped() {
    let mut a = Accumulator::default();
    for (error, sigma) in [
        (1.0, 1.0),
        (3.0, f64::INFINITY),
        (-2.0, 4.0),
        (5.0, f64::NAN),
    ] {
        a.add(DrawError { error, sigma });
    }
    assert_eq!(
        (a.draws, a.non_finite, a.withheld, a.with_sigma()),
        (4, 0, 2, 2)
    );
    assert_eq!(a.mean_error(), Some(7.0 / 4.0));
    assert_eq!(a.rms_error(), Some((39.0_f64 / 4.0).sqrt()));
    // (1 + 0.25) / 2, over the two draws with a sigma
    assert_eq!(a.anees(), Some(0.625));
    assert_eq!(a.mean_sigma(), Some(2.5));

    // every draw withheld: no ANEES figure, the errors still count
    let mut none = Accumulator::default();
    none.add(DrawError {
        error: 2.0,
        sigma: f64::INFINITY,
    });
    assert_eq!((none.draws, none.withheld), (1, 1));
    assert_eq!(none.rms_error(), Some(2.0));
    assert_eq!((none.anees(), none.mean_sigma()), (None, None));

    let row = Row {
        method: "trajectory".into(),
        parameter: "link4.mass".into(),
        t: 2.0,
        truth: 100.0,
        stats: a,
        bound: Some(1.0),
    };
    let csv = campaign::report::csv(&[row]);
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let fields: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| fields[header.iter().position(|h| *h == name).unwrap()];
    assert_eq!((col("draws"), col("withheld")), ("4", "2"));
    assert_eq!(col("consistency"), "0.625");
}
