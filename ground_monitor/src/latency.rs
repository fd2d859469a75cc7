//! Per-tick latency of the running system, from the CLOCK_MONOTONIC stamps every estimate
//! carries (one clock for all processes on one machine):
//! - sensor -> estimator: the tick's last sensor message, sent (`Estimates::sensor_sent_ns`)
//!   to received by the estimator (`Estimates::received_ns`);
//! - estimator compute: the core step (`Estimates::compute_ns`);
//! - estimator -> monitor: the estimate written (its header's `sent_ns`) to read here;
//! - end to end: the tick's last sensor message sent to its estimate read here.
//!
//! HdrHistograms (3 significant figures, 1 ns to [`MAX_RECORDED_NS`]) over every tick received;
//! `latency.tsv` holds them in ns for scripts (`deploy/bench-ipc`). Their counts are allocated
//! for the whole range, and made resident, when the monitor starts: an auto-resizing histogram
//! grows with the largest latency seen, which a loaded machine decides.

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

/// The largest latency a histogram tells apart, ns (60 s); a larger one is counted as this.
pub const MAX_RECORDED_NS: u64 = 60_000_000_000;

/// A histogram over 1 ns ..= [`MAX_RECORDED_NS`], its counts resident: `clear` writes every
/// count, so every page of the array is touched before the first value is recorded.
pub fn resident_histogram() -> Histogram<u64> {
    let mut h = Histogram::new_with_bounds(1, MAX_RECORDED_NS, 3)
        .expect("1 ns ..= 60 s at 3 significant figures is a valid range");
    h.clear();
    h
}

/// A histogram per hop.
pub struct Latencies {
    h: [Histogram<u64>; 4],
}

impl Default for Latencies {
    fn default() -> Self {
        Latencies {
            h: std::array::from_fn(|_| resident_histogram()),
        }
    }
}

impl Latencies {
    pub fn record(&mut self, ns: [u64; 4]) {
        for (h, v) in self.h.iter_mut().zip(ns) {
            // the range starts at 1 ns; beyond 60 s a value counts as 60 s (fixed range)
            h.saturating_record(v.max(1));
        }
    }

    /// Bytes of histogram counts, fixed at start-up.
    pub fn counts_bytes(&self) -> usize {
        self.h.iter().map(|h| h.distinct_values() * 8).sum()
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

    #[test]
    fn the_histograms_never_resize_and_saturate_at_their_range() {
        let mut l = Latencies::default();
        let bytes = l.counts_bytes();
        // 1 ns ..= 60 s at 3 significant figures: 26 buckets of 2048 half-shared sub-buckets
        assert_eq!(bytes, 4 * 27 * 1024 * 8);
        // a latency of an hour (a stopped monitor), and u64::MAX (a corrupted stamp)
        l.record([3_600_000_000_000, u64::MAX, 0, 5]);
        assert_eq!(l.counts_bytes(), bytes, "no resize");
        assert_eq!(l.hop(0).len(), 1);
        assert!(l.hop(0).max() >= MAX_RECORDED_NS && l.hop(1).max() >= MAX_RECORDED_NS);
        assert_eq!(l.hop(2).max(), 1, "0 counts as 1 ns");
    }
}
