//! One run's estimates as series per parameter, and its figures: the estimate over time against
//! the truth with the estimator's +-1 sigma band, and the error on a log axis against the
//! estimator's sigma and the Cramer-Rao bound where known; a marker at the capture instant.

use crate::figure::{
    Band, Figure, Panel, Trace, VLine, XyPanel, BOUND_COLOR, CAPTURE_COLOR, PALETTE, TRUTH_COLOR,
};

/// The history of one parameter.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParamSeries {
    /// INTERFACE.md name, e.g. `link4.mass`.
    pub name: String,
    pub t: Vec<f64>,
    pub value: Vec<f64>,
    /// The estimator's own 1-sigma per row (0 for a parameter held known at that row).
    pub sigma: Option<Vec<f64>>,
    /// The true value per row (NaN where unknown).
    pub truth: Option<Vec<f64>>,
    /// (t, 1-sigma lower bound) at the rows of a crb.csv.
    pub bound: Vec<(f64, f64)>,
}

/// A run as the figures need it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunData {
    /// Names the run in every title.
    pub name: String,
    pub params: Vec<ParamSeries>,
    /// The capture instant (s), if the run had one.
    pub capture_t: Option<f64>,
    /// Rows the estimator flagged not valid (rejected step, non-physical, covariance reset):
    /// their values are NaN, so lines break there.
    pub skipped_rows: usize,
}

/// The unit of a parameter, from its name (INTERFACE.md "Parameter names").
pub fn unit_of(param: &str) -> &'static str {
    match param.rsplit('.').next().unwrap_or("") {
        "mass" => "kg",
        "izz" | "ixx" | "iyy" | "ixy" | "ixz" | "iyz" => "kg m²",
        "com_x" | "com_y" | "com_z" => "m",
        _ => "",
    }
}

/// `name (unit)`, or the name alone for a unitless quantity.
pub fn with_unit(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_string()
    } else {
        format!("{name} ({unit})")
    }
}

impl ParamSeries {
    fn truth_at(&self, i: usize) -> f64 {
        self.truth
            .as_ref()
            .and_then(|t| t.get(i).copied())
            .unwrap_or(f64::NAN)
    }

    /// Errors are relative (%) when every known truth is non-zero, else absolute (units).
    fn relative(&self) -> bool {
        self.truth
            .as_ref()
            .is_some_and(|t| t.iter().filter(|v| v.is_finite()).all(|v| *v != 0.0))
    }

    /// The truth at time `t` (the last row at or before it).
    fn truth_at_t(&self, t: f64) -> f64 {
        let i = self.t.partition_point(|&x| x <= t + 1e-9);
        if i == 0 {
            self.truth_at(0)
        } else {
            self.truth_at(i - 1)
        }
    }

    fn has_truth(&self) -> bool {
        self.truth
            .as_ref()
            .is_some_and(|t| t.iter().any(|v| v.is_finite()))
    }
}

fn capture_line(run: &RunData) -> Vec<VLine> {
    run.capture_t
        .map(|x| VLine {
            label: "capture".into(),
            x,
            color: CAPTURE_COLOR,
        })
        .into_iter()
        .collect()
}

/// The estimate-vs-truth panel of one parameter.
pub fn estimate_panel(run: &RunData, p: &ParamSeries) -> XyPanel {
    let unit = unit_of(&p.name);
    let mut panel = XyPanel {
        title: format!("{}: {}", run.name, p.name),
        x_label: "t (s)".into(),
        y_label: with_unit(&p.name, unit),
        vlines: capture_line(run),
        ..XyPanel::default()
    };
    if let Some(sig) = &p.sigma {
        let pts =
            p.t.iter()
                .zip(&p.value)
                .zip(sig)
                .map(|((&t, &v), &s)| {
                    if s > 0.0 && s.is_finite() {
                        (t, v - s, v + s)
                    } else {
                        (t, f64::NAN, f64::NAN)
                    }
                })
                .collect();
        panel.bands.push(Band {
            label: "estimate ± 1σ (estimator)".into(),
            points: pts,
            color: PALETTE[0],
        });
    }
    panel.traces.push(Trace::line(
        "estimate",
        p.t.iter().copied().zip(p.value.iter().copied()).collect(),
        PALETTE[0],
    ));
    if p.has_truth() {
        panel.traces.push(
            Trace::line(
                "truth",
                (0..p.t.len()).map(|i| (p.t[i], p.truth_at(i))).collect(),
                TRUTH_COLOR,
            )
            .dashed(),
        );
    }
    panel
}

/// The error panel of one parameter (None without truth): |estimate - truth| on a log axis,
/// relative in % (absolute for a parameter whose truth is 0), with the estimator's 1 sigma
/// and the bound on the same scale.
pub fn error_panel(run: &RunData, p: &ParamSeries) -> Option<XyPanel> {
    if !p.has_truth() {
        return None;
    }
    let relative = p.relative();
    let unit = unit_of(&p.name);
    let scale = |v: f64, truth: f64| {
        if relative {
            100.0 * v / truth.abs()
        } else {
            v
        }
    };
    let mut panel = XyPanel {
        title: format!("{}: {}", run.name, p.name),
        x_label: "t (s)".into(),
        y_label: if relative {
            "|relative error| (%)".into()
        } else {
            with_unit("|error|", unit)
        },
        log_y: true,
        vlines: capture_line(run),
        ..XyPanel::default()
    };
    panel.traces.push(Trace::line(
        if relative {
            "|estimate - truth| / truth"
        } else {
            "|estimate - truth|"
        },
        (0..p.t.len())
            .map(|i| {
                let tr = p.truth_at(i);
                (p.t[i], scale((p.value[i] - tr).abs(), tr))
            })
            .collect(),
        PALETTE[0],
    ));
    if let Some(sig) = &p.sigma {
        panel.traces.push(
            Trace::line(
                "1σ (estimator)",
                (0..p.t.len())
                    .map(|i| {
                        let s = sig.get(i).copied().unwrap_or(f64::NAN);
                        // held known: no sigma to show
                        let s = if s > 0.0 { s } else { f64::NAN };
                        (p.t[i], scale(s, p.truth_at(i)))
                    })
                    .collect(),
                PALETTE[1],
            )
            .dashed(),
        );
    }
    if !p.bound.is_empty() {
        panel.traces.push(
            Trace::line(
                "Cramér-Rao bound (1σ)",
                p.bound
                    .iter()
                    .map(|&(t, b)| (t, scale(b, p.truth_at_t(t))))
                    .collect(),
                BOUND_COLOR,
            )
            .dashed()
            .with_markers(),
        );
    }
    Some(panel)
}

/// What an overlay panel shows of each series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Show {
    /// The estimate, in the parameter's unit, with the truth (dashed).
    Estimate,
    /// Estimate / truth (1 = converged): parameters of different scales on one axis.
    Ratio,
    /// |estimate - truth| / truth in % (absolute for a zero truth) on a log axis.
    Error,
}

/// Several series in one panel, each `(legend label, run, parameter)`, drawn as `show` says.
/// Series whose run lacks the parameter (or, but for [`Show::Estimate`], its truth) are left
/// out; None when none is left.
pub fn overlay_panel(
    title: &str,
    items: &[(String, &RunData, &str)],
    show: Show,
) -> Option<XyPanel> {
    let mut panel = XyPanel {
        title: title.to_string(),
        x_label: "t (s)".into(),
        log_y: show == Show::Error,
        ..XyPanel::default()
    };
    let mut truth: Option<Trace> = None;
    let (mut relative, mut units) = (true, Vec::new());
    for (i, (label, run, param)) in items.iter().enumerate() {
        let Some(p) = run.params.iter().find(|p| p.name == *param) else {
            continue;
        };
        let color = PALETTE[i % PALETTE.len()];
        let points: Vec<(f64, f64)> = match show {
            Show::Error => {
                let Some(e) = error_panel(run, p) else {
                    continue;
                };
                relative &= p.relative();
                e.traces.into_iter().next().expect("error trace").points
            }
            Show::Ratio => {
                if !p.has_truth() {
                    continue;
                }
                (0..p.t.len())
                    .map(|i| (p.t[i], p.value[i] / p.truth_at(i)))
                    .collect()
            }
            Show::Estimate => {
                if truth.is_none() && p.has_truth() {
                    truth = Some(
                        Trace::line(
                            "truth",
                            (0..p.t.len()).map(|i| (p.t[i], p.truth_at(i))).collect(),
                            TRUTH_COLOR,
                        )
                        .dashed(),
                    );
                }
                p.t.iter().copied().zip(p.value.iter().copied()).collect()
            }
        };
        panel.traces.push(Trace::line(label.clone(), points, color));
        if !units.contains(param) {
            units.push(*param);
        }
        if panel.vlines.is_empty() {
            panel.vlines = capture_line(run);
        }
    }
    let first = *units.first()?;
    let unit = if units.iter().all(|u| unit_of(u) == unit_of(first)) {
        unit_of(first)
    } else {
        ""
    };
    panel.y_label = match show {
        Show::Error if relative => "|relative error| (%)".into(),
        Show::Error => with_unit("|error|", unit),
        Show::Ratio => "estimate / truth".into(),
        Show::Estimate if units.len() == 1 => with_unit(first, unit),
        Show::Estimate => with_unit("estimate", unit),
    };
    if show == Show::Ratio {
        let (t0, t1) = panel
            .traces
            .iter()
            .flat_map(|t| t.points.iter().map(|q| q.0))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
                (a.min(t), b.max(t))
            });
        truth = Some(Trace::line("truth", vec![(t0, 1.0), (t1, 1.0)], TRUTH_COLOR).dashed());
    }
    panel.traces.extend(truth);
    (!panel.traces.is_empty()).then_some(panel)
}

/// One parameter of several runs in one panel (see [`overlay_panel`]).
pub fn compare_panel(
    title: &str,
    param: &str,
    runs: &[(String, &RunData)],
    show: Show,
) -> Option<XyPanel> {
    let items: Vec<(String, &RunData, &str)> =
        runs.iter().map(|(l, r)| (l.clone(), *r, param)).collect();
    overlay_panel(title, &items, show)
}

/// Panels per row for `n` parameter panels.
fn columns(n: usize) -> usize {
    if n <= 1 {
        1
    } else {
        2
    }
}

/// The figures of a run, each with its file stem: `estimates` (every parameter against its
/// truth) and, when there is truth, `errors`.
pub fn run_figures(run: &RunData) -> Vec<(String, Figure)> {
    let skipped = if run.skipped_rows > 0 {
        format!(" ({} rows flagged not valid: gaps)", run.skipped_rows)
    } else {
        String::new()
    };
    let mut out = Vec::new();
    let panels: Vec<Panel> = run
        .params
        .iter()
        .map(|p| Panel::Xy(estimate_panel(run, p)))
        .collect();
    let n = panels.len();
    let mut fig = Figure::new(
        format!(
            "{}: estimate against truth, per parameter{skipped}",
            run.name
        ),
        panels,
    );
    fig.columns = Some(columns(n));
    out.push(("estimates".to_string(), fig));
    let errors: Vec<Panel> = run
        .params
        .iter()
        .filter_map(|p| error_panel(run, p).map(Panel::Xy))
        .collect();
    if !errors.is_empty() {
        let n = errors.len();
        let mut fig = Figure::new(
            format!("{}: estimation error, per parameter{skipped}", run.name),
            errors,
        );
        fig.columns = Some(columns(n));
        out.push(("errors".to_string(), fig));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(truth: f64) -> ParamSeries {
        ParamSeries {
            name: "link4.mass".into(),
            t: vec![0.0, 1.0, 2.0],
            value: vec![10.0, 19.0, 20.5],
            sigma: Some(vec![5.0, 1.0, 0.0]),
            truth: Some(vec![truth; 3]),
            bound: vec![(1.0, 0.2), (2.0, 0.1)],
        }
    }

    #[test]
    fn units_follow_the_parameter_names() {
        assert_eq!(unit_of("base.mass"), "kg");
        assert_eq!(unit_of("link4.izz"), "kg m²");
        assert_eq!(unit_of("link4.com_y"), "m");
        assert_eq!(unit_of("t"), "");
        assert_eq!(with_unit("x", ""), "x");
    }

    #[test]
    fn errors_are_relative_in_percent_with_sigma_and_bound_on_the_same_scale() {
        let run = RunData {
            name: "r".into(),
            params: vec![series(20.0)],
            capture_t: Some(1.5),
            skipped_rows: 0,
        };
        let p = error_panel(&run, &run.params[0]).expect("has truth");
        assert!(p.log_y && p.y_label.contains('%'));
        assert_eq!(p.traces[0].points[0], (0.0, 50.0));
        assert!((p.traces[0].points[2].1 - 2.5).abs() < 1e-12);
        // sigma 0 (held known) is not drawn
        assert_eq!(p.traces[1].points[0].1, 25.0);
        assert!(p.traces[1].points[2].1.is_nan());
        assert_eq!(p.traces[2].points, vec![(1.0, 1.0), (2.0, 0.5)]);
        assert_eq!(p.vlines[0].x, 1.5);
    }

    #[test]
    fn zero_truth_gives_absolute_errors_and_no_truth_no_error_panel() {
        let mut s = series(0.0);
        s.name = "link4.com_y".into();
        let run = RunData {
            name: "r".into(),
            params: vec![s.clone()],
            ..RunData::default()
        };
        let p = error_panel(&run, &s).expect("has truth");
        assert_eq!(p.y_label, "|error| (m)");
        assert_eq!(p.traces[0].points[1], (1.0, 19.0));
        s.truth = None;
        assert!(error_panel(&run, &s).is_none());
        let figs = run_figures(&RunData {
            params: vec![s],
            ..run
        });
        assert_eq!(figs.len(), 1, "no errors figure without truth");
    }
}
