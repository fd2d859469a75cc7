//! What the monitor keeps of a run. Every estimate received is streamed to
//! `run_record.postcard` as it arrives and never held in memory; the end-of-run summary
//! (final error, time to 1 % and 0.2 %, counters) is computed incrementally by [`RunSummary`].
//! The monitor's memory therefore does not grow with the length of the run.
//!
//! `run_record.postcard` is a sequence of frames, each a `u32` little-endian length followed by
//! that many bytes of one postcard-encoded [`Frame`]: first [`Frame::Header`], then
//! [`Frame::Info`] (once the estimator's names are known), [`Frame::Row`], [`Frame::Gap`] and
//! [`Frame::Resumed`] in arrival order, and last [`Frame::End`] with the final counters. A
//! monitor that was killed leaves a record without `End`, possibly ending inside a frame (every
//! row up to its last flush, at most [`RECORD_FLUSH_MS`] old); [`read_record`] reads either and
//! says which.

use serde::{Deserialize, Serialize};
use std::io::{Read, Write};

/// Version of the frame format of `run_record.postcard`.
/// 4: `Row::not_excited` is a `u128` (spatial robots report up to 80 parameters).
pub const RECORD_FORMAT: u32 = 4;

/// A frame longer than this is refused by [`read_record`] (a row of 8 links is ~1 KiB).
pub const MAX_FRAME_BYTES: usize = 1 << 20;

/// The monitor flushes the record at least this often, ms.
pub const RECORD_FLUSH_MS: u64 = 250;

/// Room for one encoded frame, allocated (resident) with the writer.
const FRAME_SCRATCH_BYTES: usize = 4096;

/// Gap ranges and resume ticks kept for the summary text (all are in the record file).
pub const SHOWN_EVENTS: usize = 20;

/// One estimates message as received.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub tick: u64,
    pub t: f64,
    pub phase: u8,
    pub flags: u32,
    /// Bit i set: parameter i estimated but not yet excited (`Estimates::not_excited`, up to
    /// the 80 parameters of a spatial robot).
    pub not_excited: u128,
    pub values: Vec<f64>,
    pub sigmas: Vec<f64>,
    /// True value of each parameter at this tick (evaluation runs only).
    pub truth: Option<Vec<f64>>,
    pub residual_norm: f64,
    /// The trajectory fit's chi^2 / N (`Estimates::health`; NaN for RLS).
    pub health: f64,
    pub compute_ns: u64,
    /// Estimator publish to monitor receive, ns.
    pub latency_ns: u64,
    /// The tick's last sensor message sent to received by the estimator, ns.
    pub sensor_to_estimator_ns: u64,
    /// The tick's last sensor message sent to this estimate received by the monitor, ns.
    pub end_to_end_ns: u64,
}

impl Row {
    /// A row with no values and no room: allocates nothing.
    pub fn empty() -> Self {
        Row {
            tick: 0,
            t: 0.0,
            phase: 0,
            flags: 0,
            not_excited: 0,
            values: Vec::new(),
            sigmas: Vec::new(),
            truth: None,
            residual_norm: 0.0,
            health: f64::NAN,
            compute_ns: 0,
            latency_ns: 0,
            sensor_to_estimator_ns: 0,
            end_to_end_ns: 0,
        }
    }

    /// A row with room (resident) for `n` values, sigmas and truth values.
    pub fn with_capacity(n: usize) -> Self {
        Row {
            values: robot_ipc::vec_resident(n),
            sigmas: robot_ipc::vec_resident(n),
            truth: Some(robot_ipc::vec_resident(n)),
            ..Row::empty()
        }
    }
}

/// The final counters of a run (the [`Frame::End`] of the record).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Totals {
    /// Estimates recorded (one row each).
    pub rows: u64,
    /// Ticks missing from the estimates sequence as seen by the monitor.
    pub monitor_gaps: u64,
    /// Ranges of missing ticks (each is a [`Frame::Gap`]).
    pub gap_ranges: u64,
    /// The estimator's final counters: incomplete, duplicates, gaps, invalid, deadline misses.
    pub estimator_counters: [u64; 5],
    pub capture_t: Option<f64>,
    /// Estimates received again for a tick already recorded (a resumed estimator
    /// re-processing from its checkpoint): ignored.
    pub repeated: u64,
    /// Rows flagged non-physical / covariance reset (`estimate_flags`): not valid estimates.
    pub non_physical_rows: u64,
    pub covariance_reset_rows: u64,
    /// Rows with some estimated parameter not excited (`NOT_EXCITED`: not converged).
    pub not_excited_rows: u64,
    /// Times a restarted estimator resumed from its checkpoint (each is a [`Frame::Resumed`]).
    pub resumes: u64,
    /// The estimator's final counters of out-of-order, stale and layout-mismatch messages.
    pub estimator_rejections: [u64; 3],
    /// Deadline accounting: estimator budget misses, estimator late ticks, sensor schedule
    /// overruns, sensor ticks skipped (final status of each).
    pub timing_counters: [u64; 4],
    /// The simulator's mode, if its status was seen (a real sensor bus has none).
    pub lockstep: Option<bool>,
    /// Truth messages dropped unmatched because too many waited for their estimate.
    pub truth_dropped: u64,
    /// Rows not written to `estimates.csv` because the estimator's names never arrived
    /// (they are in the record).
    pub csv_unwritten: u64,
}

/// One frame of `run_record.postcard`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Frame {
    Header {
        format: u32,
        /// `shared_types::messages::LAYOUT_VERSION` of the monitor that wrote it.
        layout_version: u32,
    },
    /// The estimator's model and parameter names, the order of every row's values.
    Info {
        model_name: String,
        names: Vec<String>,
    },
    Row(Row),
    /// Ticks `first..=last` never arrived.
    Gap {
        first: u64,
        last: u64,
    },
    /// The estimator resumed from a checkpoint at `tick`.
    Resumed {
        tick: u64,
    },
    End(Totals),
}

/// Writes frames to a record (a `BufWriter<File>` in the monitor).
pub struct RecordWriter<W: Write> {
    out: W,
    scratch: Vec<u8>,
}

impl<W: Write> RecordWriter<W> {
    /// Starts a record: writes the header frame.
    pub fn new(out: W, layout_version: u32) -> std::io::Result<Self> {
        let mut w = RecordWriter {
            out,
            // resident from the start; a frame is at most ~1 KiB (8 links), so it never grows
            scratch: robot_ipc::vec_resident(FRAME_SCRATCH_BYTES),
        };
        w.write(&Frame::Header {
            format: RECORD_FORMAT,
            layout_version,
        })?;
        Ok(w)
    }

    pub fn write(&mut self, frame: &Frame) -> std::io::Result<()> {
        self.scratch.clear();
        let buf = std::mem::take(&mut self.scratch);
        self.scratch = postcard::to_extend(frame, buf).map_err(std::io::Error::other)?;
        let len = u32::try_from(self.scratch.len()).map_err(std::io::Error::other)?;
        self.out.write_all(&len.to_le_bytes())?;
        self.out.write_all(&self.scratch)
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    /// The output, without an end frame (what a killed monitor leaves).
    pub fn into_inner(self) -> W {
        self.out
    }

    /// Writes the end frame and flushes.
    pub fn finish(mut self, totals: &Totals) -> std::io::Result<W> {
        self.write(&Frame::End(totals.clone()))?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// A record could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot read: {0}")]
    Io(#[from] std::io::Error),
    #[error("frame {index} at byte {offset}: cut short after the end frame")]
    Truncated { index: usize, offset: u64 },
    #[error("frame {index} at byte {offset}: length {len} over the limit {MAX_FRAME_BYTES}")]
    FrameTooLong {
        index: usize,
        offset: u64,
        len: usize,
    },
    #[error("frame {index} at byte {offset}: cannot decode: {source}")]
    Decode {
        index: usize,
        offset: u64,
        source: postcard::Error,
    },
    #[error("the first frame is not a header (not a run record)")]
    NoHeader,
    #[error("record format {found}, this monitor reads {RECORD_FORMAT}")]
    Format { found: u32 },
    #[error("frame {index}: a second {what} frame")]
    Repeated { index: usize, what: &'static str },
    #[error("frame {index}: a frame after the end frame")]
    AfterEnd { index: usize },
}

/// A run record as read back.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunRecord {
    pub layout_version: u32,
    pub model_name: String,
    pub names: Vec<String>,
    pub rows: Vec<Row>,
    pub gaps: Vec<(u64, u64)>,
    pub resumed_at: Vec<u64>,
    /// None when the monitor did not finish (killed): the rows are all that was flushed.
    pub totals: Option<Totals>,
    /// Bytes of a last frame cut short (a monitor killed mid-write); 0 for a finished record.
    pub torn_tail_bytes: usize,
}

/// The body of the frame at `pos` and where the next frame starts; None when the bytes end
/// at or inside it.
fn frame_at(bytes: &[u8], pos: usize, index: usize) -> Result<Option<(&[u8], usize)>, RecordError> {
    let Some(len) = bytes.get(pos..pos + 4) else {
        return Ok(None);
    };
    let len = u32::from_le_bytes(len.try_into().expect("4 bytes")) as usize;
    if len > MAX_FRAME_BYTES {
        return Err(RecordError::FrameTooLong {
            index,
            offset: pos as u64,
            len,
        });
    }
    let end = pos + 4 + len;
    Ok(bytes.get(pos + 4..end).map(|body| (body, end)))
}

/// Reads a whole record (tests and tools; the monitor itself never reads one back).
pub fn read_record(mut input: impl Read) -> Result<RunRecord, RecordError> {
    let mut bytes = Vec::new();
    input.read_to_end(&mut bytes)?;
    let mut rec = RunRecord::default();
    let mut pos = 0usize;
    let mut index = 0usize;
    let mut info_seen = false;
    while let Some((body, next)) = frame_at(&bytes, pos, index)? {
        let offset = pos as u64;
        let frame: Frame = postcard::from_bytes(body).map_err(|source| RecordError::Decode {
            index,
            offset,
            source,
        })?;
        if rec.totals.is_some() {
            return Err(RecordError::AfterEnd { index });
        }
        match frame {
            Frame::Header {
                format,
                layout_version,
            } => {
                if index != 0 {
                    return Err(RecordError::Repeated {
                        index,
                        what: "header",
                    });
                }
                if format != RECORD_FORMAT {
                    return Err(RecordError::Format { found: format });
                }
                rec.layout_version = layout_version;
            }
            _ if index == 0 => return Err(RecordError::NoHeader),
            Frame::Info { model_name, names } => {
                if info_seen {
                    return Err(RecordError::Repeated {
                        index,
                        what: "info",
                    });
                }
                info_seen = true;
                rec.model_name = model_name;
                rec.names = names;
            }
            Frame::Row(r) => rec.rows.push(r),
            Frame::Gap { first, last } => rec.gaps.push((first, last)),
            Frame::Resumed { tick } => rec.resumed_at.push(tick),
            Frame::End(t) => rec.totals = Some(t),
        }
        pos = next;
        index += 1;
    }
    if pos < bytes.len() {
        // the writer was killed mid-frame: what came before is the record
        if rec.totals.is_some() {
            return Err(RecordError::Truncated {
                index,
                offset: pos as u64,
            });
        }
        rec.torn_tail_bytes = bytes.len() - pos;
    }
    if index == 0 {
        return Err(RecordError::NoHeader);
    }
    Ok(rec)
}

impl RunRecord {
    /// Writes every row as CSV: `tick,t,phase,flags,residual_norm,health,compute_ns,latency_ns,
    /// sensor_to_estimator_ns,end_to_end_ns`, then per parameter its value (`<name>`), sigma
    /// (`sigma.<name>`) and truth (`truth.<name>`, empty without truth). Numbers read back to
    /// the same f64.
    pub fn write_rows_csv(&self, mut out: impl Write) -> std::io::Result<()> {
        let n = self
            .rows
            .first()
            .map_or(self.names.len(), |r| r.values.len());
        let name = |j: usize| {
            self.names
                .get(j)
                .cloned()
                .unwrap_or_else(|| format!("p{j}"))
        };
        let mut header = String::from(
            "tick,t,phase,flags,residual_norm,health,compute_ns,latency_ns,sensor_to_estimator_ns,end_to_end_ns",
        );
        for prefix in ["", "sigma.", "truth."] {
            for j in 0..n {
                header.push_str(&format!(",{prefix}{}", name(j)));
            }
        }
        writeln!(out, "{header}")?;
        for r in &self.rows {
            write!(
                out,
                "{},{},{},{},{},{},{},{},{},{}",
                r.tick,
                r.t,
                r.phase,
                r.flags,
                r.residual_norm,
                r.health,
                r.compute_ns,
                r.latency_ns,
                r.sensor_to_estimator_ns,
                r.end_to_end_ns
            )?;
            for v in r.values.iter().chain(&r.sigmas) {
                write!(out, ",{v}")?;
            }
            for j in 0..n {
                match r.truth.as_ref().and_then(|t| t.get(j)) {
                    Some(v) => write!(out, ",{v}")?,
                    None => write!(out, ",")?,
                }
            }
            writeln!(out)?;
        }
        out.flush()
    }

    /// The summary of the recorded run, computed again from its rows (the end frame's counters
    /// when the monitor finished; what the rows show otherwise).
    pub fn summary(&self) -> RunSummary {
        let mut sum = RunSummary::default();
        sum.set_names(self.names.clone());
        for r in &self.rows {
            sum.on_row(r);
        }
        for &(first, last) in &self.gaps {
            sum.on_gap(first, last);
        }
        for &tick in &self.resumed_at {
            sum.on_resumed(tick);
        }
        if let Some(t) = &self.totals {
            sum.totals = t.clone();
        }
        sum
    }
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

/// Settling of one parameter, updated row by row.
#[derive(Debug, Clone, Copy, Default)]
struct Settling {
    final_estimate: Option<f64>,
    final_truth: Option<f64>,
    /// Start of the current stretch inside 1 % / 0.2 % (None while outside).
    since_1pct: Option<f64>,
    since_02pct: Option<f64>,
}

impl Settling {
    fn on_row(&mut self, t: f64, value: f64, truth: Option<f64>) {
        self.final_estimate = Some(value);
        self.final_truth = truth;
        // rows without truth neither enter nor leave a band
        let Some(tr) = truth else { return };
        let err = error_pct(value, tr).map(f64::abs);
        for (since, thr) in [(&mut self.since_1pct, 1.0), (&mut self.since_02pct, 0.2)] {
            match err {
                Some(e) if e < thr => {
                    since.get_or_insert(t);
                }
                _ => *since = None,
            }
        }
    }
}

/// The end-of-run summary, accumulated as estimates arrive; its size does not depend on the
/// number of rows.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    pub names: Vec<String>,
    pub totals: Totals,
    /// The first [`SHOWN_EVENTS`] gap ranges and resume ticks (all are counted in `totals`).
    pub first_gaps: Vec<(u64, u64)>,
    pub first_resumes: Vec<u64>,
    settling: Vec<Settling>,
    last_row: Option<Row>,
}

impl RunSummary {
    /// An empty summary whose lists of first gaps and resumes are allocated (resident) at their
    /// full [`SHOWN_EVENTS`] now, for a monitor that must not grow while it runs.
    pub fn preallocated() -> Self {
        RunSummary {
            first_gaps: robot_ipc::vec_resident(SHOWN_EVENTS),
            first_resumes: robot_ipc::vec_resident(SHOWN_EVENTS),
            ..Default::default()
        }
    }

    pub fn set_names(&mut self, names: Vec<String>) {
        self.settling = vec![Settling::default(); names.len()];
        self.names = names;
    }

    /// Counts one row and updates every parameter's settling.
    pub fn on_row(&mut self, row: &Row) {
        self.totals.rows += 1;
        if self.settling.len() < row.values.len() {
            self.settling.resize(row.values.len(), Settling::default());
        }
        for (j, (s, &v)) in self.settling.iter_mut().zip(&row.values).enumerate() {
            s.on_row(
                row.t,
                v,
                row.truth.as_ref().and_then(|tr| tr.get(j).copied()),
            );
        }
        match &mut self.last_row {
            // reuse the vectors: no allocation per row once running
            Some(last) => last.clone_from(row),
            None => self.last_row = Some(row.clone()),
        }
    }

    pub fn on_gap(&mut self, first: u64, last: u64) {
        self.totals.gap_ranges += 1;
        self.totals.monitor_gaps += last - first + 1;
        if self.first_gaps.len() < SHOWN_EVENTS {
            self.first_gaps.push((first, last));
        }
    }

    pub fn on_resumed(&mut self, tick: u64) {
        self.totals.resumes += 1;
        if self.first_resumes.len() < SHOWN_EVENTS {
            self.first_resumes.push(tick);
        }
    }

    /// The last row received.
    pub fn last_row(&self) -> Option<&Row> {
        self.last_row.as_ref()
    }

    /// Per-parameter convergence over the rows that carried truth.
    pub fn convergence(&self) -> Vec<Convergence> {
        (0..self.settling.len())
            .map(|j| {
                let s = &self.settling[j];
                let final_estimate = s.final_estimate.unwrap_or(f64::NAN);
                Convergence {
                    name: self
                        .names
                        .get(j)
                        .cloned()
                        .unwrap_or_else(|| format!("p{j}")),
                    final_estimate,
                    final_truth: s.final_truth,
                    final_error_pct: s.final_truth.and_then(|t| error_pct(final_estimate, t)),
                    t_1pct: s.since_1pct,
                    t_02pct: s.since_02pct,
                }
            })
            .collect()
    }

    /// The end-of-run summary as text.
    pub fn summary_text(&self) -> String {
        let tot = &self.totals;
        let mut s = String::new();
        // post-capture settling is also shown from the capture
        let fmt_t = |t: Option<f64>| match (t, tot.capture_t) {
            (None, _) => "never".to_string(),
            (Some(t), Some(c)) if t > c => format!("{t:.2} s (capture +{:.2} s)", t - c),
            (Some(t), _) => format!("{t:.2} s"),
        };
        let [incomplete, duplicates, gaps, invalid, misses] = tot.estimator_counters;
        s.push_str(&format!(
            "run summary: {} estimates received, {} missing (monitor), estimator: {incomplete} \
             incomplete, {duplicates} duplicates, {gaps} gaps, {invalid} invalid, {misses} \
             deadline misses\n",
            tot.rows, tot.monitor_gaps,
        ));
        let [budget, late, overruns, skipped] = tot.timing_counters;
        s.push_str(&format!(
            "deadlines ({}): estimator {budget} budget misses, {late} late ticks; sensor schedule \
             {overruns} overruns, {skipped} skipped\n",
            match tot.lockstep {
                Some(true) => "lockstep: late ticks not counted",
                Some(false) => "realtime",
                None => "mode unknown",
            },
        ));
        if let Some(t) = tot.capture_t {
            s.push_str(&format!("capture at t = {t} s\n"));
        }
        let [ooo, stale, layout] = tot.estimator_rejections;
        s.push_str(&format!(
            "refused messages: {ooo} out of order, {stale} stale, {layout} layout mismatch; \
             flagged (not valid): {} non-physical, {} covariance reset; {} with a parameter not \
             excited (not converged); {} repeated estimates ignored\n",
            tot.non_physical_rows, tot.covariance_reset_rows, tot.not_excited_rows, tot.repeated
        ));
        if tot.truth_dropped > 0 || tot.csv_unwritten > 0 {
            s.push_str(&format!(
                "monitor: {} truth messages dropped unmatched, {} rows not in estimates.csv \
                 (no estimator names; all are in run_record.postcard)\n",
                tot.truth_dropped, tot.csv_unwritten
            ));
        }
        let more = |shown: usize, all: u64| {
            if all > shown as u64 {
                format!(", ... ({all} in all)")
            } else {
                String::new()
            }
        };
        if tot.resumes > 0 {
            let ticks: Vec<String> = self.first_resumes.iter().map(u64::to_string).collect();
            s.push_str(&format!(
                "estimator resumed from a checkpoint at ticks [{}{}]\n",
                ticks.join(", "),
                more(self.first_resumes.len(), tot.resumes)
            ));
        }
        if tot.gap_ranges > 0 {
            let shown: Vec<String> = self
                .first_gaps
                .iter()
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
                tot.gap_ranges,
                shown.join(", "),
                more(self.first_gaps.len(), tot.gap_ranges)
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

    fn row(t: f64, v: f64, truth: Option<f64>) -> Row {
        Row {
            tick: (t * 100.0).round() as u64,
            t,
            phase: 0,
            flags: 0,
            not_excited: 0,
            values: vec![v],
            sigmas: vec![0.0],
            truth: truth.map(|x| vec![x]),
            residual_norm: 0.0,
            health: 0.5,
            compute_ns: 0,
            latency_ns: 0,
            sensor_to_estimator_ns: 0,
            end_to_end_ns: 0,
        }
    }

    /// The settling time by definition, over all rows at once: the last time the error entered
    /// the band and stayed in it to the end.
    fn settle_batch(rows: &[Row], thr: f64) -> Option<f64> {
        let mut inside_from = None;
        for r in rows {
            let Some(tr) = &r.truth else { continue };
            let inside = error_pct(r.values[0], tr[0]).is_some_and(|e| e.abs() < thr);
            inside_from = if inside {
                inside_from.or(Some(r.t))
            } else {
                None
            };
        }
        inside_from
    }

    #[test]
    fn settling_time_is_the_last_entry_into_the_band() {
        let mut sum = RunSummary::default();
        sum.set_names(vec!["base.mass".into()]);
        for r in [
            row(0.0, 90.0, Some(100.0)),
            row(1.0, 99.5, Some(100.0)),  // inside 1 %
            row(2.0, 101.5, Some(100.0)), // leaves it
            row(3.0, 100.5, Some(100.0)), // back for good (1 %)
            row(3.5, 50.0, None),         // no truth: neither enters nor leaves
            row(4.0, 100.1, Some(100.0)), // inside 0.2 %
        ] {
            sum.on_row(&r);
        }
        let c = &sum.convergence()[0];
        assert_eq!(c.t_1pct, Some(3.0));
        assert_eq!(c.t_02pct, Some(4.0));
        assert!((c.final_error_pct.unwrap() - 0.1).abs() < 1e-9);
        assert_eq!(sum.totals.rows, 6);
        assert!(sum.summary_text().contains("base.mass"));
    }

    #[test]
    fn incremental_settling_matches_the_batch_definition() {
        // a decaying oscillation through both bands, with stretches of missing truth
        let rows: Vec<Row> = (0..5000)
            .map(|k| {
                let t = k as f64 * 0.01;
                let v = 100.0 * (1.0 + 0.3 * (-t / 8.0).exp() * (3.1 * t).sin());
                row(t, v, (k % 97 > 10).then_some(100.0))
            })
            .collect();
        let mut sum = RunSummary::default();
        sum.set_names(vec!["x".into()]);
        rows.iter().for_each(|r| sum.on_row(r));
        let c = &sum.convergence()[0];
        assert_eq!(c.t_1pct, settle_batch(&rows, 1.0));
        assert_eq!(c.t_02pct, settle_batch(&rows, 0.2));
        assert!(c.t_1pct.unwrap() > 20.0 && c.t_02pct.unwrap() > c.t_1pct.unwrap());
    }

    #[test]
    fn summary_lists_the_first_gaps_and_resumes_and_counts_all() {
        let mut sum = RunSummary::default();
        for k in 0..25u64 {
            sum.on_gap(10 * k, 10 * k + 1);
        }
        sum.on_gap(300, 300);
        sum.on_resumed(42);
        assert_eq!((sum.totals.gap_ranges, sum.totals.monitor_gaps), (26, 51));
        assert_eq!(sum.first_gaps.len(), SHOWN_EVENTS);
        let text = sum.summary_text();
        assert!(
            text.contains("missing ticks (26 ranges): 0-1, 10-11, ")
                && text.contains("190-191, ... (26 in all)\n"),
            "{text}"
        );
        assert!(
            text.contains("estimator resumed from a checkpoint at ticks [42]\n"),
            "{text}"
        );
    }

    #[test]
    fn record_round_trips_frame_by_frame() {
        let mut w = RecordWriter::new(Vec::new(), 3).unwrap();
        w.write(&Frame::Info {
            model_name: "m".into(),
            names: vec!["a".into()],
        })
        .unwrap();
        let rows = [row(0.5, 1.0 / 3.0, Some(2.0)), row(0.52, 0.25, None)];
        w.write(&Frame::Row(rows[0].clone())).unwrap();
        w.write(&Frame::Gap {
            first: 51,
            last: 51,
        })
        .unwrap();
        w.write(&Frame::Resumed { tick: 52 }).unwrap();
        w.write(&Frame::Row(rows[1].clone())).unwrap();
        let totals = Totals {
            rows: 2,
            capture_t: Some(30.0),
            ..Default::default()
        };
        let bytes = w.finish(&totals).unwrap();
        let rec = read_record(&bytes[..]).unwrap();
        assert_eq!(rec.layout_version, 3);
        assert_eq!(rec.names, ["a"]);
        assert_eq!(rec.rows, rows);
        assert_eq!(rec.gaps, [(51, 51)]);
        assert_eq!(rec.resumed_at, [52]);
        assert_eq!(rec.totals, Some(totals));

        // a killed monitor: the record ends at a frame boundary or inside a frame; both read,
        // without totals, and the torn bytes are counted
        let end_frame_len = 4 + postcard::to_stdvec(&Frame::End(rec.totals.clone().unwrap()))
            .unwrap()
            .len();
        let row_frame_len = 4 + postcard::to_stdvec(&Frame::Row(rows[1].clone()))
            .unwrap()
            .len();
        let at_boundary = read_record(&bytes[..bytes.len() - end_frame_len]).unwrap();
        assert_eq!(
            (at_boundary.rows.len(), at_boundary.torn_tail_bytes),
            (2, 0)
        );
        assert_eq!(at_boundary.totals, None);
        for cut in [1, 4, row_frame_len - 1] {
            let len = bytes.len() - end_frame_len - cut;
            let killed = read_record(&bytes[..len]).unwrap();
            assert_eq!(killed.rows, rows[..1], "cut {cut}");
            assert_eq!(killed.torn_tail_bytes, row_frame_len - cut);
            assert_eq!(killed.totals, None);
        }
    }

    #[test]
    fn a_record_gives_back_its_summary_and_its_rows_as_csv() {
        let mut w = RecordWriter::new(Vec::new(), 3).unwrap();
        w.write(&Frame::Info {
            model_name: "m".into(),
            names: vec!["base.mass".into()],
        })
        .unwrap();
        let mut live = RunSummary::default();
        live.set_names(vec!["base.mass".into()]);
        for r in [row(0.0, 90.0, Some(100.0)), row(0.01, 100.1, Some(100.0))] {
            live.on_row(&r);
            w.write(&Frame::Row(r)).unwrap();
        }
        w.write(&Frame::Gap { first: 2, last: 4 }).unwrap();
        live.on_gap(2, 4);
        let mut third = row(0.05, 100.05, None);
        third.sigmas = vec![0.125];
        live.on_row(&third);
        w.write(&Frame::Row(third)).unwrap();
        let bytes = w.finish(&live.totals).unwrap();
        let rec = read_record(&bytes[..]).unwrap();
        assert_eq!(rec.summary().summary_text(), live.summary_text());
        let mut csv = Vec::new();
        rec.write_rows_csv(&mut csv).unwrap();
        let csv = String::from_utf8(csv).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 4);
        assert!(lines[0].ends_with("end_to_end_ns,base.mass,sigma.base.mass,truth.base.mass"));
        assert!(lines[0].starts_with("tick,t,phase,flags,residual_norm,health,"));
        assert_eq!(lines[1], "0,0,0,0,0,0.5,0,0,0,0,90,0,100");
        assert_eq!(lines[3], "5,0.05,0,0,0,0.5,0,0,0,0,100.05,0.125,");
    }

    #[test]
    fn bad_records_are_refused_with_the_reason() {
        assert!(matches!(read_record(&[][..]), Err(RecordError::NoHeader)));
        let mut w = RecordWriter::new(Vec::new(), 3).unwrap();
        w.write(&Frame::Resumed { tick: 1 }).unwrap();
        let good = w.finish(&Totals::default()).unwrap();
        // not starting with a header
        let headerless = {
            let mut w = RecordWriter::new(Vec::new(), 3).unwrap();
            w.out.clear();
            w.write(&Frame::Gap { first: 0, last: 1 }).unwrap();
            w.out
        };
        assert!(matches!(
            read_record(&headerless[..]),
            Err(RecordError::NoHeader)
        ));
        // an absurd length
        let mut long = good.clone();
        long[..4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            read_record(&long[..]),
            Err(RecordError::FrameTooLong { index: 0, .. })
        ));
        // a frame after the end, whole or cut short
        let mut after = good.clone();
        after.extend_from_slice(&good[..]);
        assert!(matches!(
            read_record(&after[..]),
            Err(RecordError::AfterEnd { index: 3 })
        ));
        after.truncate(good.len() + 2);
        assert!(matches!(
            read_record(&after[..]),
            Err(RecordError::Truncated { index: 3, .. })
        ));
        // a second header or info frame, another format version
        let framed = |frames: &[Frame]| {
            let mut w = RecordWriter::new(Vec::new(), 3).unwrap();
            w.out.clear();
            for f in frames {
                w.write(f).unwrap();
            }
            w.out
        };
        let header = |format| Frame::Header {
            format,
            layout_version: 3,
        };
        let info = Frame::Info {
            model_name: "m".into(),
            names: vec![],
        };
        let err = read_record(&framed(&[header(RECORD_FORMAT), header(RECORD_FORMAT)])[..]);
        assert!(
            matches!(
                err,
                Err(RecordError::Repeated {
                    index: 1,
                    what: "header"
                })
            ),
            "{err:?}"
        );
        let err = read_record(&framed(&[header(RECORD_FORMAT), info.clone(), info])[..]);
        assert!(
            matches!(
                err,
                Err(RecordError::Repeated {
                    index: 2,
                    what: "info"
                })
            ),
            "{err:?}"
        );
        let err = read_record(&framed(&[header(1)])[..]).unwrap_err();
        assert_eq!(err.to_string(), "record format 1, this monitor reads 4");
        // a corrupt body: an enum tag past the last variant
        let mut corrupt = good;
        corrupt[4] = 0x7f;
        let err = read_record(&corrupt[..]).unwrap_err();
        assert!(matches!(err, RecordError::Decode { index: 0, .. }), "{err}");
    }
}
