//! Time to a relative accuracy (issue 10's post-capture goal: within 1 % of the truth no later
//! than 1.5x the time at which the bound's 2 sigma falls below 1 %), measured from the capture
//! (the first noise-free sample with the gripper closed), or from t = 0 without one, for the
//! parameters estimated in the run's last phase:
//! - the bound's time: the first row of the Cramer-Rao bound at or after that instant where
//!   2 sigma < PCT % of the true value (the bound is non-increasing within a phase: the
//!   information only grows);
//! - a method's time, per draw: the first sample after which |estimate - truth| stays
//!   < PCT % of the truth to the end of the run (none when the last sample is still outside);
//!   over the draws the median and the worst (none when any draw never settles).

use crate::bound::Bound;
use crate::draws::Prepared;
use sensor_sim::Truth;

/// What is tracked in every draw.
#[derive(Debug, Clone, PartialEq)]
pub struct SettleSpec {
    /// the accuracy, % of the true value
    pub pct: f64,
    /// the row times are counted from (the capture, else 0)
    pub from_row: usize,
    /// per method, the indices (into its reported parameters) of the tracked parameters
    pub tracked: Vec<Vec<usize>>,
}

/// One method's tracking of one draw: per tracked parameter the last sample outside the
/// accuracy.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracker {
    last_outside: Vec<Option<usize>>,
}

impl Tracker {
    pub fn new(tracked: usize) -> Tracker {
        Tracker {
            last_outside: vec![None; tracked],
        }
    }

    /// Takes the estimate of tracked parameter `k` (true value `truth`) at sample `row`.
    pub fn add(&mut self, spec: &SettleSpec, k: usize, row: usize, estimate: f64, truth: f64) {
        if row < spec.from_row {
            return;
        }
        // a non-finite estimate is outside too
        let inside = (estimate - truth).abs() < 0.01 * spec.pct * truth.abs();
        if !inside {
            self.last_outside[k] = Some(row);
        }
    }

    /// Per tracked parameter the row from which the error stayed within the accuracy, after
    /// the last of `rows` samples; None if the last one was outside.
    pub fn settled(&self, spec: &SettleSpec, rows: usize) -> Vec<Option<usize>> {
        self.last_outside
            .iter()
            .map(|l| match *l {
                None => Some(spec.from_row),
                Some(r) if r + 1 < rows => Some(r + 1),
                Some(_) => None,
            })
            .collect()
    }
}

/// The figures of one method and parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct SettleRow {
    pub method: String,
    pub parameter: String,
    /// the true value at the end of the run
    pub truth: f64,
    /// the bound's time to the accuracy (s after the reference instant); None: the bound does
    /// not reach it within the run, or no bound was given
    pub bound_s: Option<f64>,
    /// per draw (seed order) the method's time (s after the reference instant); None: not
    /// settled by the end of the run
    pub draws_s: Vec<Option<f64>>,
}

impl SettleRow {
    /// Draws that settled.
    pub fn settled(&self) -> usize {
        self.draws_s.iter().filter(|d| d.is_some()).count()
    }

    /// The median over the draws (an unsettled draw counts as later than every settled one);
    /// None when the median draw did not settle.
    pub fn median_s(&self) -> Option<f64> {
        let mut v: Vec<f64> = self
            .draws_s
            .iter()
            .map(|d| d.unwrap_or(f64::INFINITY))
            .collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let m = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        m.is_finite().then_some(m)
    }

    /// The latest over the draws; None when a draw did not settle.
    pub fn worst_s(&self) -> Option<f64> {
        self.draws_s
            .iter()
            .try_fold(None::<f64>, |w, d| {
                d.map(|d| Some(w.map_or(d, |w| w.max(d))))
            })
            .flatten()
    }

    /// worst / bound time: the goal asks for <= 1.5
    pub fn worst_over_bound(&self) -> Option<f64> {
        let b = self.bound_s?;
        (b > 0.0).then(|| self.worst_s().map(|w| w / b)).flatten()
    }
}

/// The reference row: the first noise-free sample with the gripper closed, else row 0.
pub fn reference_row(truth: &[Truth]) -> usize {
    truth.iter().position(|t| t.sample.gripper).unwrap_or(0)
}

/// The bound's time of parameter `name` (true value `value`) to `pct` % after `t_ref`: the
/// first row at or after it where 2 sigma < pct % of the value.
pub fn bound_time(bound: &Bound, name: &str, value: f64, pct: f64, t_ref: f64) -> Option<f64> {
    let j = bound.names.iter().position(|n| n == name)?;
    bound
        .t
        .iter()
        .zip(&bound.rows)
        .filter(|(&t, _)| t >= t_ref - crate::bound::TIME_TOLERANCE)
        .find(|(_, row)| row[j].is_some_and(|b| 2.0 * b < 0.01 * pct * value.abs()))
        .map(|(&t, _)| (t - t_ref).max(0.0))
}

/// The summary rows of method `m` (its tracked parameters `tracked`): `settled[draw][k]` the
/// settled rows of the draws.
pub fn rows(
    m: &Prepared,
    tracked: &[usize],
    settled: &[&[Option<usize>]],
    truth: &[Truth],
    spec: &SettleSpec,
    bound: Option<&Bound>,
) -> Vec<SettleRow> {
    let t_ref = truth[spec.from_row].t;
    let last = truth.last().expect("a run has samples");
    tracked
        .iter()
        .enumerate()
        .map(|(k, &j)| {
            let value = last.value(m.params[j]);
            let name = &m.names[j];
            SettleRow {
                method: m.method.name().to_string(),
                parameter: name.clone(),
                truth: value,
                bound_s: bound.and_then(|b| bound_time(b, name, value, spec.pct, t_ref)),
                draws_s: settled
                    .iter()
                    .map(|d| d[k].map(|r| truth[r].t - t_ref))
                    .collect(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(draws: &[Option<f64>], bound: Option<f64>) -> SettleRow {
        SettleRow {
            method: "m".into(),
            parameter: "p".into(),
            truth: 1.0,
            bound_s: bound,
            draws_s: draws.to_vec(),
        }
    }

    #[test]
    fn a_tracker_finds_the_sample_after_the_last_excursion() {
        let spec = SettleSpec {
            pct: 1.0,
            from_row: 2,
            tracked: vec![vec![0, 1]],
        };
        let mut tr = Tracker::new(2);
        // parameter 0: outside at rows 0-1 (before the reference: ignored), inside after
        // parameter 1: outside at row 4, inside at 5, outside (NaN) at row 6 (the last)
        let values0 = [2.0, 2.0, 1.005, 1.0, 0.995, 1.0, 1.0];
        let values1 = [1.0, 1.0, 1.0, 1.0, 1.02, 1.0, f64::NAN];
        for r in 0..7 {
            tr.add(&spec, 0, r, values0[r], 1.0);
            tr.add(&spec, 1, r, values1[r], 1.0);
        }
        assert_eq!(tr.settled(&spec, 7), vec![Some(2), None]);
        let mut tr = Tracker::new(1);
        for r in 0..7 {
            tr.add(&spec, 0, r, [1.0, 1.0, 1.5, 1.2, 1.0, 1.0, 1.0][r], 1.0);
        }
        assert_eq!(tr.settled(&spec, 7), vec![Some(4)]);
    }

    #[test]
    fn median_and_worst_count_unsettled_draws_as_late() {
        let r = row(&[Some(3.0), Some(1.0), Some(2.0)], Some(2.0));
        assert_eq!((r.median_s(), r.worst_s()), (Some(2.0), Some(3.0)));
        assert_eq!(r.worst_over_bound(), Some(1.5));
        let r = row(&[Some(3.0), None, Some(1.0), Some(2.0)], Some(2.0));
        assert_eq!(
            (r.median_s(), r.worst_s(), r.settled()),
            (Some(2.5), None, 3)
        );
        assert_eq!(r.worst_over_bound(), None);
        let r = row(&[None, None, Some(1.0)], None);
        assert_eq!((r.median_s(), r.worst_over_bound()), (None, None));
    }

    #[test]
    fn the_bound_time_is_the_first_row_under_half_the_accuracy() {
        let b = Bound {
            source: "test".into(),
            names: vec!["a".into(), "b".into()],
            t: vec![0.0, 1.0, 2.0, 3.0, 4.0],
            rows: vec![
                vec![Some(0.001), None],
                vec![Some(1.0), None],
                vec![Some(0.006), Some(0.1)],
                vec![Some(0.004), Some(0.01)],
                vec![Some(0.003), Some(0.001)],
            ],
        };
        // 2 sigma < 1 % of 1.0: sigma < 0.005, first at t = 3 (t = 0 is before the reference)
        assert_eq!(bound_time(&b, "a", 1.0, 1.0, 0.5), Some(2.5));
        assert_eq!(bound_time(&b, "b", 1.0, 1.0, 0.5), Some(3.5));
        assert_eq!(bound_time(&b, "b", 1.0, 0.1, 0.5), None);
        assert_eq!(bound_time(&b, "c", 1.0, 1.0, 0.5), None);
    }
}
