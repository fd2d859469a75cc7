//! What the monitor keeps of a run: every estimate received with the truth at its tick, the
//! counters, and the convergence summary (final error, time to 1 % and 0.2 %).

use serde::{Deserialize, Serialize};

/// One estimates message as received.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub tick: u64,
    pub t: f64,
    pub phase: u8,
    pub flags: u32,
    pub values: Vec<f64>,
    pub sigmas: Vec<f64>,
    /// True value of each parameter at this tick (evaluation runs only).
    pub truth: Option<Vec<f64>>,
    pub residual_norm: f64,
    pub compute_ns: u64,
    /// Estimator publish to monitor receive, ns.
    pub latency_ns: u64,
    /// The tick's last sensor message sent to received by the estimator, ns.
    pub sensor_to_estimator_ns: u64,
    /// The tick's last sensor message sent to this estimate received by the monitor, ns.
    pub end_to_end_ns: u64,
}

/// The postcard record of a run (`run_record.postcard`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct RunRecord {
    pub layout_version: u32,
    pub model_name: String,
    pub names: Vec<String>,
    pub rows: Vec<Row>,
    /// Ticks missing from the estimates sequence as seen by the monitor.
    pub monitor_gaps: u64,
    /// The estimator's final counters: incomplete, duplicates, gaps, invalid, deadline misses.
    pub estimator_counters: [u64; 5],
    pub capture_t: Option<f64>,
    /// Ranges of ticks missing from the estimates sequence (first, last), inclusive.
    pub gaps: Vec<(u64, u64)>,
    /// Estimates received again for a tick already recorded (a resumed estimator
    /// re-processing from its checkpoint): ignored.
    pub repeated: u64,
    /// Rows flagged non-physical / covariance reset (`estimate_flags`): not valid estimates.
    pub non_physical_rows: u64,
    pub covariance_reset_rows: u64,
    /// Ticks at which a restarted estimator resumed from its checkpoint.
    pub resumed_at: Vec<u64>,
    /// The estimator's final counters of out-of-order, stale and layout-mismatch messages.
    pub estimator_rejections: [u64; 3],
    /// Deadline accounting: estimator budget misses, estimator late ticks, sensor schedule
    /// overruns, sensor ticks skipped (final status of each).
    pub timing_counters: [u64; 4],
    /// The simulator's mode, if its status was seen (a real sensor bus has none).
    pub lockstep: Option<bool>,
}

/// Convergence of one parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    pub name: String,
    pub final_estimate: f64,
    pub final_truth: Option<f64>,
    /// Final relative error, %.
    pub final_error_pct: Option<f64>,
    /// First time after which the error stays below 1 % (resp. 0.2 %) to the end.
    pub t_1pct: Option<f64>,
    pub t_02pct: Option<f64>,
}

/// Relative error in % of `estimate` against `truth` (None for a zero truth).
pub fn error_pct(estimate: f64, truth: f64) -> Option<f64> {
    (truth != 0.0).then(|| 100.0 * (estimate - truth) / truth)
}

impl RunRecord {
    /// Per-parameter convergence over the rows that carry truth.
    pub fn convergence(&self) -> Vec<Convergence> {
        (0..self.names.len())
            .map(|j| {
                let last = self.rows.last();
                let final_estimate = last.map_or(f64::NAN, |r| r.values[j]);
                let final_truth = last.and_then(|r| r.truth.as_ref().map(|t| t[j]));
                let settle = |thr: f64| -> Option<f64> {
                    let mut since = None;
                    for r in &self.rows {
                        let Some(tr) = &r.truth else { continue };
                        match error_pct(r.values[j], tr[j]) {
                            Some(e) if e.abs() < thr => {
                                since.get_or_insert(r.t);
                            }
                            _ => since = None,
                        }
                    }
                    since
                };
                Convergence {
                    name: self.names[j].clone(),
                    final_estimate,
                    final_truth,
                    final_error_pct: final_truth.and_then(|t| error_pct(final_estimate, t)),
                    t_1pct: settle(1.0),
                    t_02pct: settle(0.2),
                }
            })
            .collect()
    }

    /// The end-of-run summary as text.
    pub fn summary_text(&self) -> String {
        let mut s = String::new();
        // post-capture settling is also shown from the capture
        let fmt_t = |t: Option<f64>| match (t, self.capture_t) {
            (None, _) => "never".to_string(),
            (Some(t), Some(c)) if t > c => format!("{t:.2} s (capture +{:.2} s)", t - c),
            (Some(t), _) => format!("{t:.2} s"),
        };
        s.push_str(&format!(
            "run summary: {} estimates received, {} missing (monitor), estimator: {} incomplete, \
             {} duplicates, {} gaps, {} invalid, {} deadline misses\n",
            self.rows.len(),
            self.monitor_gaps,
            self.estimator_counters[0],
            self.estimator_counters[1],
            self.estimator_counters[2],
            self.estimator_counters[3],
            self.estimator_counters[4],
        ));
        s.push_str(&format!(
            "deadlines ({}): estimator {} budget misses, {} late ticks; sensor schedule {} \
             overruns, {} skipped\n",
            match self.lockstep {
                Some(true) => "lockstep: late ticks not counted",
                Some(false) => "realtime",
                None => "mode unknown",
            },
            self.timing_counters[0],
            self.timing_counters[1],
            self.timing_counters[2],
            self.timing_counters[3],
        ));
        if let Some(t) = self.capture_t {
            s.push_str(&format!("capture at t = {t} s\n"));
        }
        let [ooo, stale, layout] = self.estimator_rejections;
        s.push_str(&format!(
            "refused messages: {ooo} out of order, {stale} stale, {layout} layout mismatch; \
             flagged (not valid): {} non-physical, {} covariance reset; {} repeated estimates ignored\n",
            self.non_physical_rows, self.covariance_reset_rows, self.repeated
        ));
        if !self.resumed_at.is_empty() {
            s.push_str(&format!(
                "estimator resumed from a checkpoint at ticks {:?}\n",
                self.resumed_at
            ));
        }
        if !self.gaps.is_empty() {
            let shown: Vec<String> = self
                .gaps
                .iter()
                .take(20)
                .map(|(a, b)| {
                    if a == b {
                        format!("{a}")
                    } else {
                        format!("{a}-{b}")
                    }
                })
                .collect();
            s.push_str(&format!(
                "missing ticks ({} ranges): {}{}\n",
                self.gaps.len(),
                shown.join(", "),
                if self.gaps.len() > 20 { ", ..." } else { "" }
            ));
        }
        s.push_str(&format!(
            "{:<14} {:>14} {:>14} {:>10} {:>28} {:>28}\n",
            "parameter", "final", "truth", "error %", "to 1 %", "to 0.2 %"
        ));
        for c in self.convergence() {
            s.push_str(&format!(
                "{:<14} {:>14.6} {:>14} {:>10} {:>28} {:>28}\n",
                c.name,
                c.final_estimate,
                c.final_truth.map_or("-".into(), |t| format!("{t:.6}")),
                c.final_error_pct.map_or("-".into(), |e| format!("{e:+.4}")),
                fmt_t(c.t_1pct),
                fmt_t(c.t_02pct),
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: f64, v: f64, truth: f64) -> Row {
        Row {
            tick: (t * 100.0) as u64,
            t,
            phase: 0,
            flags: 0,
            values: vec![v],
            sigmas: vec![0.0],
            truth: Some(vec![truth]),
            residual_norm: 0.0,
            compute_ns: 0,
            latency_ns: 0,
            sensor_to_estimator_ns: 0,
            end_to_end_ns: 0,
        }
    }

    #[test]
    fn settling_time_is_the_last_entry_into_the_band() {
        let rec = RunRecord {
            names: vec!["base.mass".into()],
            rows: vec![
                row(0.0, 90.0, 100.0),
                row(1.0, 99.5, 100.0),  // inside 1 %
                row(2.0, 101.5, 100.0), // leaves it
                row(3.0, 100.5, 100.0), // back for good (1 %)
                row(4.0, 100.1, 100.0), // inside 0.2 %
            ],
            ..Default::default()
        };
        let c = &rec.convergence()[0];
        assert_eq!(c.t_1pct, Some(3.0));
        assert_eq!(c.t_02pct, Some(4.0));
        assert!((c.final_error_pct.unwrap() - 0.1).abs() < 1e-9);
        assert!(rec.summary_text().contains("base.mass"));
    }

    #[test]
    fn record_round_trips_through_postcard() {
        let rec = RunRecord {
            names: vec!["a".into()],
            rows: vec![row(0.5, 1.0 / 3.0, 2.0)],
            capture_t: Some(30.0),
            ..Default::default()
        };
        let bytes = postcard::to_stdvec(&rec).unwrap();
        assert_eq!(postcard::from_bytes::<RunRecord>(&bytes).unwrap(), rec);
    }
}
