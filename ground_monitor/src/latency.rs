//! Per-tick latency of the running system, from the CLOCK_MONOTONIC stamps every estimate
//! carries (one clock for all processes on one machine):
//! - sensor -> estimator: the tick's last sensor message, sent (`Estimates::sensor_sent_ns`)
//!   to received by the estimator (`Estimates::received_ns`);
//! - estimator compute: the core step (`Estimates::compute_ns`);
//! - estimator -> monitor: the estimate written (its header's `sent_ns`) to read here;
//! - end to end: the tick's last sensor message sent to its estimate read here.
//!
//! HdrHistograms (3 significant figures) over every tick received; `latency.tsv` holds them in
//! ns for scripts (`deploy/bench-ipc`).

use hdrhistogram::Histogram;
use shared_types::messages::Estimates;

/// The hops, in table order.
pub const HOPS: [&str; 4] = [
    "sensor->estimator",
    "estimator compute",
    "estimator->monitor",
    "end to end",
];

/// One tick's latencies, ns, in [`HOPS`] order.
pub fn of_tick(e: &Estimates, estimate_sent_ns: u64, now_ns: u64) -> [u64; 4] {
    [
        e.received_ns.saturating_sub(e.sensor_sent_ns),
        e.compute_ns,
        now_ns.saturating_sub(estimate_sent_ns),
        now_ns.saturating_sub(e.sensor_sent_ns),
    ]
}

/// A histogram per hop.
pub struct Latencies {
    h: [Histogram<u64>; 4],
}

impl Default for Latencies {
    fn default() -> Self {
        let h = || Histogram::new(3).expect("3 significant figures is valid");
        Latencies {
            h: [h(), h(), h(), h()],
        }
    }
}

impl Latencies {
    pub fn record(&mut self, ns: [u64; 4]) {
        for (h, v) in self.h.iter_mut().zip(ns) {
            // histograms start at 1; a value past the auto-resized range cannot occur (u64)
            let _ = h.record(v.max(1));
        }
    }

    pub fn hop(&self, i: usize) -> &Histogram<u64> {
        &self.h[i]
    }

    /// p50, p99, p99.9, max of hop `i`, us.
    pub fn quantiles_us(&self, i: usize) -> [f64; 4] {
        let h = &self.h[i];
        [
            h.value_at_quantile(0.5),
            h.value_at_quantile(0.99),
            h.value_at_quantile(0.999),
            h.max(),
        ]
        .map(|v| v as f64 / 1e3)
    }

    /// The table of the summary.
    pub fn table(&self) -> String {
        let mut s = format!(
            "latency per tick (us) {:>10} {:>10} {:>10} {:>10} {:>8}\n",
            "p50", "p99", "p99.9", "max", "ticks"
        );
        for (i, name) in HOPS.iter().enumerate() {
            let [p50, p99, p999, max] = self.quantiles_us(i);
            s.push_str(&format!(
                "  {name:<19} {p50:>10.1} {p99:>10.1} {p999:>10.1} {max:>10.1} {:>8}\n",
                self.h[i].len()
            ));
        }
        s
    }

    /// `latency.tsv`: `hop, count, p50_ns, p99_ns, p999_ns, max_ns`, one row per hop.
    pub fn tsv(&self) -> String {
        let mut s = String::from("hop\tcount\tp50_ns\tp99_ns\tp999_ns\tmax_ns\n");
        for (i, name) in HOPS.iter().enumerate() {
            let h = &self.h[i];
            s.push_str(&format!(
                "{name}\t{}\t{}\t{}\t{}\t{}\n",
                h.len(),
                h.value_at_quantile(0.5),
                h.value_at_quantile(0.99),
                h.value_at_quantile(0.999),
                h.max()
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hops_are_differences_of_the_stamps() {
        let mut e = Estimates::zeroed();
        e.sensor_sent_ns = 1_000_000;
        e.received_ns = 1_040_000;
        e.compute_ns = 3_000;
        assert_eq!(
            of_tick(&e, 1_050_000, 1_070_000),
            [40_000, 3_000, 20_000, 70_000]
        );
        let mut l = Latencies::default();
        for _ in 0..10 {
            l.record(of_tick(&e, 1_050_000, 1_070_000));
        }
        assert_eq!(l.hop(3).len(), 10);
        assert!(l
            .tsv()
            .lines()
            .nth(4)
            .unwrap()
            .starts_with("end to end\t10\t"));
        assert!(l.table().contains("sensor->estimator"));
    }
}
