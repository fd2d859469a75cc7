//! The files of a campaign, in its `--out` directory:
//! - `campaign.csv`: one row per method, evaluation time and parameter, the columns `plot table`
//!   reads by name (`method, parameter, t, rms_error, mean_error, bound, ratio, consistency`,
//!   parameter units) and the same in % of the true value (`*_pct`), the number of draws and
//!   the estimator's mean own sigma, and (last) `withheld`: of the draws, those whose
//!   estimator reported no sigma (infinite: not yet known), left out of `consistency`;
//! - `campaign.md`: the same as a markdown table (methods side by side), with the settings,
//!   and with `--settle-pct` the times to the accuracy;
//! - `settle.csv` (with `--settle-pct`): per method and parameter of the last phase the
//!   bound's time to the accuracy, the methods' median and worst over the draws, and every
//!   draw's (`settle`);
//! - `truth_model.toml`, `truth_samples.csv`: the true robot with the campaign's
//!   `[estimator.noise]` and the noise-free run, the inputs of `estimator crb` for the bound.

use crate::run::CampaignResult;
use crate::settle::SettleRow;
use crate::stats::Row;
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A report file that cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("output directory {path}: cannot create: {source}")]
    CreateDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl ReportError {
    pub fn write(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError {
        let path = path.to_path_buf();
        move |source| ReportError::Write { path, source }
    }

    pub fn create(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError {
        let path = path.to_path_buf();
        move |source| ReportError::CreateDir { path, source }
    }
}

/// The header of `campaign.csv`.
pub const CSV_HEADER: &str = "method,parameter,t,draws,non_finite,truth,mean_error,rms_error,\
mean_error_pct,rms_error_pct,bound,bound_pct,ratio,consistency,mean_sigma,mean_sigma_pct,withheld";

fn field(v: Option<f64>) -> String {
    v.map_or_else(String::new, |v| format!("{v}"))
}

/// `campaign.csv` as text.
pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    for r in rows {
        let a = &r.stats;
        let fields = [
            r.method.clone(),
            r.parameter.clone(),
            format!("{}", r.t),
            a.draws.to_string(),
            a.non_finite.to_string(),
            format!("{}", r.truth),
            field(a.mean_error()),
            field(a.rms_error()),
            field(r.pct(a.mean_error())),
            field(r.pct(a.rms_error())),
            field(r.bound),
            field(r.pct(r.bound)),
            field(r.rms_over_bound()),
            field(a.anees()),
            field(a.mean_sigma()),
            field(r.pct(a.mean_sigma())),
            a.withheld.to_string(),
        ];
        s.push_str(&fields.join(","));
        s.push('\n');
    }
    s
}

/// The header of `settle.csv`: times in s after the reference instant; empty where not
/// reached within the run; then one column per draw (seed order).
pub const SETTLE_HEADER: &str =
    "method,parameter,truth,pct,t_ref,bound_s,draws,settled,median_s,worst_s,worst_over_bound";

/// `settle.csv` as text.
pub fn settle_csv(pct: f64, t_ref: f64, rows: &[SettleRow], seeds: &[u64]) -> String {
    let mut s = String::from(SETTLE_HEADER);
    for seed in seeds {
        let _ = write!(s, ",seed_{seed}_s");
    }
    s.push('\n');
    for r in rows {
        let mut fields = vec![
            r.method.clone(),
            r.parameter.clone(),
            format!("{}", r.truth),
            format!("{pct}"),
            format!("{t_ref}"),
            field(r.bound_s),
            r.draws_s.len().to_string(),
            r.settled().to_string(),
            field(r.median_s()),
            field(r.worst_s()),
            field(r.worst_over_bound()),
        ];
        fields.extend(r.draws_s.iter().map(|d| field(*d)));
        s.push_str(&fields.join(","));
        s.push('\n');
    }
    s
}

/// About three significant digits, exponent form outside 1e-3..1e5.
pub fn short(v: Option<f64>) -> String {
    let Some(v) = v else { return "-".into() };
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let mag = v.abs().log10().floor();
    if !(-3.0..5.0).contains(&mag) {
        format!("{v:.2e}")
    } else {
        format!("{v:.*}", (2.0 - mag).max(0.0) as usize)
    }
}

/// The ANEES and, when some draws withheld their sigma, how many reported one: `35.2 (12/20)`.
fn anees_cell(a: &crate::stats::Accumulator) -> String {
    if a.withheld == 0 {
        short(a.anees())
    } else {
        format!("{} ({}/{})", short(a.anees()), a.with_sigma(), a.draws)
    }
}

/// `campaign.md` as text.
pub fn markdown(res: &CampaignResult) -> String {
    let mut s = String::new();
    let seeds = match (res.seeds.first(), res.seeds.last()) {
        (Some(a), Some(b)) if res.seeds.len() > 1 => format!("seeds {a}..={b}"),
        (Some(a), _) => format!("seed {a}"),
        _ => String::new(),
    };
    let n = &res.settings.noise;
    let p = &res.settings.prefilter;
    let _ = writeln!(
        s,
        "**{}**: {} draws ({seeds}), lambda {}; rls+prefilter at {} Hz; [estimator.noise] q \
         {:.3e}, dq {:.3e}, ddq {:.3e}; bound: {}",
        res.scenario,
        res.seeds.len(),
        res.forgetting,
        p.cutoff_hz,
        n.q,
        n.dq,
        n.ddq,
        res.bound_source.as_deref().unwrap_or("none given")
    );
    for note in &res.notes {
        let _ = writeln!(s, "- {note}");
    }
    let _ = writeln!(
        s,
        "- ANEES over the draws that report a sigma; \"(k/N)\": only k of the N draws did (the \
         others withheld it: not yet known); RMS and mean over all N"
    );
    let _ = writeln!(s);
    let methods: Vec<&str> = res.methods.iter().map(|m| m.name()).collect();
    let _ = write!(s, "| t (s) | parameter | bound % |");
    for m in &methods {
        let _ = write!(s, " {m}: RMS % | mean % | RMS/bound | ANEES |");
    }
    let _ = writeln!(s);
    let _ = write!(s, "|---|---|---|");
    for _ in &methods {
        let _ = write!(s, "---|---|---|---|");
    }
    let _ = writeln!(s);
    // one line per (time, parameter), in time order, parameters in the first method's order
    let mut keys: Vec<(f64, String)> = Vec::new();
    let mut seen = BTreeSet::new();
    for r in &res.rows {
        if seen.insert((r.t.to_bits(), r.parameter.clone())) {
            keys.push((r.t, r.parameter.clone()));
        }
    }
    keys.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (t, param) in keys {
        let of = |m: &str| {
            res.rows
                .iter()
                .find(|r| r.method == m && r.t == t && r.parameter == param)
        };
        let bound = methods
            .iter()
            .filter_map(|m| of(m))
            .find_map(|r| r.pct(r.bound));
        let _ = write!(s, "| {t:.2} | {param} | {} |", short(bound));
        for m in &methods {
            match of(m) {
                None => {
                    let _ = write!(s, " - | - | - | - |");
                }
                Some(r) => {
                    let a = &r.stats;
                    let _ = write!(
                        s,
                        " {} | {} | {} | {} |",
                        short(r.pct(a.rms_error())),
                        short(r.pct(a.mean_error())),
                        short(r.rms_over_bound()),
                        anees_cell(a)
                    );
                }
            }
        }
        let _ = writeln!(s);
    }
    if let Some((pct, t_ref, rows)) = &res.settle {
        settle_markdown(&mut s, *pct, *t_ref, rows, &methods);
    }
    s
}

fn settle_markdown(s: &mut String, pct: f64, t_ref: f64, rows: &[SettleRow], methods: &[&str]) {
    let _ = writeln!(
        s,
        "\nTime to {pct} % of the truth after t = {t_ref} s (s; bound: its 2 sigma below {pct} %; \
         a method: the error below {pct} % from then to the end, median / worst over the draws, \
         \"-\" where not reached within the run; worst / bound: the goal is <= 1.5)\n"
    );
    let _ = write!(s, "| parameter | bound |");
    for m in methods {
        let _ = write!(s, " {m}: median | worst | settled | worst / bound |");
    }
    let _ = writeln!(s);
    let _ = write!(s, "|---|---|");
    for _ in methods {
        let _ = write!(s, "---|---|---|---|");
    }
    let _ = writeln!(s);
    let mut params: Vec<&str> = Vec::new();
    for r in rows {
        if !params.contains(&r.parameter.as_str()) {
            params.push(&r.parameter);
        }
    }
    for p in params {
        let bound = rows
            .iter()
            .filter(|r| r.parameter == p)
            .find_map(|r| r.bound_s);
        let _ = write!(s, "| {p} | {} |", short(bound));
        for m in methods {
            match rows.iter().find(|r| r.method == *m && r.parameter == p) {
                None => {
                    let _ = write!(s, " - | - | - | - |");
                }
                Some(r) => {
                    let _ = write!(
                        s,
                        " {} | {} | {}/{} | {} |",
                        short(r.median_s()),
                        short(r.worst_s()),
                        r.settled(),
                        r.draws_s.len(),
                        short(r.worst_over_bound())
                    );
                }
            }
        }
        let _ = writeln!(s);
    }
}

/// Writes `campaign.csv`, `campaign.md` and with `--settle-pct` `settle.csv` into `dir`.
pub fn write(res: &CampaignResult, dir: &Path) -> Result<(), ReportError> {
    if let Some((pct, t_ref, rows)) = &res.settle {
        let path = dir.join("settle.csv");
        std::fs::write(&path, settle_csv(*pct, *t_ref, rows, &res.seeds))
            .map_err(ReportError::write(&path))?;
    }
    let path = dir.join("campaign.csv");
    std::fs::write(&path, csv(&res.rows)).map_err(ReportError::write(&path))?;
    let path = dir.join("campaign.md");
    std::fs::write(&path, markdown(res)).map_err(ReportError::write(&path))?;
    Ok(())
}
