//! Figures of campaign and sweep tables: CSV files with one row per (method, parameter, time or
//! swept value), columns found by name.
//!
//! The columns a campaign table is expected to have (any order; others are ignored):
//!
//! | column | meaning | used as |
//! |---|---|---|
//! | `method` | estimation method (e.g. `rls`, `trajectory`) | one line per value (`--group`) |
//! | `parameter` | INTERFACE.md parameter name (`link4.mass`) | one panel per value (`--facet`); gives the unit |
//! | `t` | time, s | x axis (`--x`) |
//! | `rms_error` | RMS over the Monte-Carlo draws of estimate - truth, parameter units | y axis (`--y`, default) |
//! | `mean_error` | mean of estimate - truth (bias), parameter units | `--y mean_error --linear-y` |
//! | `bound` | Cramer-Rao 1-sigma bound, parameter units | dashed line (`--bound`) |
//! | `ratio` | rms_error / bound | `--y ratio` |
//! | `consistency` | e.g. mean normalised error squared | `--y consistency` |
//!
//! A sweep table has a column per swept quantity (e.g. `p0`, `accel_sd_ug`, `com_x`, `com_y`):
//! `--x accel_sd_ug --last t` draws the error at the last time against the swept value, and
//! [`map_figure`] draws a value over two swept quantities as a colour map. Columns whose name
//! ends in `_pct` are in %; otherwise error columns take the unit of the panel's parameter.

use crate::figure::{Figure, HeatPanel, Panel, Trace, XyPanel, BOUND_COLOR, PALETTE};
use crate::load::{CsvTable, LoadError};
use crate::run::{unit_of, with_unit};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// What to draw from a table.
#[derive(Debug, Clone, PartialEq)]
pub struct TableSpec {
    /// x column (default `t`).
    pub x: String,
    /// y columns (default `rms_error`), each a line per group.
    pub y: Vec<String>,
    /// Bound column, dashed (default `bound` when there is one).
    pub bound: Option<String>,
    /// One line per distinct value (default `method` when there is one).
    pub group: Option<String>,
    /// One panel per distinct value (default `parameter` when there is one).
    pub facet: Option<String>,
    /// Keep only rows whose column equals the value (numbers compare as numbers).
    pub filters: Vec<(String, String)>,
    /// Keep, per panel, line and x, only the rows with the largest value of this column
    /// (e.g. `t`: the final error of each sweep point).
    pub last_of: Option<String>,
    pub log_x: bool,
    pub log_y: bool,
    pub title: Option<String>,
    /// Unit of the y columns (default: from the column name or the panel's parameter).
    pub y_unit: Option<String>,
}

impl TableSpec {
    /// The campaign defaults for `table`: x `t`, y `rms_error`, and `bound`, `method`,
    /// `parameter` where the table has them; log y.
    pub fn campaign_defaults(table: &CsvTable) -> TableSpec {
        let present = |c: &str| table.find(c).map(|_| c.to_string());
        TableSpec {
            x: "t".into(),
            y: vec!["rms_error".into()],
            bound: present("bound"),
            group: present("method"),
            facet: present("parameter"),
            filters: Vec::new(),
            last_of: None,
            log_x: false,
            log_y: true,
            title: None,
            y_unit: None,
        }
    }
}

fn source_name(table: &CsvTable) -> String {
    table
        .path
        .file_stem()
        .map_or("table".into(), |s| s.to_string_lossy().into_owned())
}

fn same(cell: &str, want: &str) -> bool {
    match (cell.parse::<f64>(), want.parse::<f64>()) {
        (Ok(a), Ok(b)) => a == b,
        _ => cell == want,
    }
}

/// Row indices that pass the filters.
fn filtered(table: &CsvTable, filters: &[(String, String)]) -> Result<Vec<usize>, LoadError> {
    let cols = filters
        .iter()
        .map(|(c, v)| Ok((table.column(c)?, v.as_str())))
        .collect::<Result<Vec<_>, LoadError>>()?;
    Ok((0..table.rows.len())
        .filter(|&r| cols.iter().all(|&(c, v)| same(table.text(r, c), v)))
        .collect())
}

/// Distinct values of a column in order of appearance (one empty value without the column).
fn distinct(table: &CsvTable, col: Option<usize>, rows: &[usize]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for &r in rows {
        let v = col.map_or("", |c| table.text(r, c));
        if !out.iter().any(|o| o == v) {
            out.push(v.to_string());
        }
    }
    out
}

/// Keeps per key only the rows with the largest `last` value.
fn keep_last(
    table: &CsvTable,
    rows: Vec<usize>,
    key: impl Fn(usize) -> String,
    last: usize,
) -> Result<Vec<usize>, LoadError> {
    let mut best: BTreeMap<String, f64> = BTreeMap::new();
    for &r in &rows {
        if let Some(v) = table.number(r, last)? {
            let e = best.entry(key(r)).or_insert(v);
            *e = e.max(v);
        }
    }
    let mut out = Vec::new();
    for r in rows {
        if table.number(r, last)? == best.get(&key(r)).copied() {
            out.push(r);
        }
    }
    Ok(out)
}

fn y_unit(spec: &TableSpec, ycol: &str, facet_value: &str) -> String {
    if let Some(u) = &spec.y_unit {
        return u.clone();
    }
    if ycol.ends_with("_pct") {
        return "%".into();
    }
    match ycol {
        "ratio" | "consistency" | "nees" => String::new(),
        _ => unit_of(facet_value).to_string(),
    }
}

fn x_label(x: &str) -> String {
    match x {
        "t" => "t (s)".into(),
        _ if x.ends_with("_pct") => with_unit(x, "%"),
        _ if x.ends_with("_ug") => with_unit(x, "µg"),
        _ if x.ends_with("_deg") => with_unit(x, "deg"),
        _ => with_unit(x, unit_of(x)),
    }
}

/// Lines of the y columns (and the bound) against the x column, one panel per facet value
/// and one colour per group.
pub fn table_figure(table: &CsvTable, spec: &TableSpec) -> Result<Figure, LoadError> {
    let xc = table.column(&spec.x)?;
    let ycs = spec
        .y
        .iter()
        .map(|y| table.column(y))
        .collect::<Result<Vec<_>, _>>()?;
    let bc = spec.bound.as_deref().map(|b| table.column(b)).transpose()?;
    let gc = spec.group.as_deref().map(|g| table.column(g)).transpose()?;
    let fc = spec.facet.as_deref().map(|f| table.column(f)).transpose()?;
    let mut rows = filtered(table, &spec.filters)?;
    if let Some(last) = &spec.last_of {
        let lc = table.column(last)?;
        rows = keep_last(
            table,
            rows,
            |r| {
                format!(
                    "{}\u{1f}{}\u{1f}{}",
                    fc.map_or("", |c| table.text(r, c)),
                    gc.map_or("", |c| table.text(r, c)),
                    table.text(r, xc)
                )
            },
            lc,
        )?;
    }
    if rows.is_empty() {
        return Err(LoadError::NoRows {
            path: table.path.clone(),
        });
    }
    let facets = distinct(table, fc, &rows);
    let groups = distinct(table, gc, &rows);
    let mut panels = Vec::new();
    for f in &facets {
        let in_facet: Vec<usize> = rows
            .iter()
            .copied()
            .filter(|&r| fc.is_none_or(|c| table.text(r, c) == f))
            .collect();
        let mut traces = Vec::new();
        let mut bounds: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
        for (gi, g) in groups.iter().enumerate() {
            let in_group: Vec<usize> = in_facet
                .iter()
                .copied()
                .filter(|&r| gc.is_none_or(|c| table.text(r, c) == g))
                .collect();
            if in_group.is_empty() {
                continue;
            }
            let xy = |col: usize| -> Result<Vec<(f64, f64)>, LoadError> {
                let mut pts = Vec::new();
                for &r in &in_group {
                    if let (Some(x), Some(y)) = (table.number(r, xc)?, table.number(r, col)?) {
                        pts.push((x, y));
                    }
                }
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                Ok(pts)
            };
            for (k, (&yc, yname)) in ycs.iter().zip(&spec.y).enumerate() {
                let pts = xy(yc)?;
                let label = match (groups.len() > 1 || !g.is_empty(), spec.y.len() > 1) {
                    (true, true) => format!("{g}: {yname}"),
                    (true, false) => g.clone(),
                    (false, _) => yname.clone(),
                };
                let sparse = pts.len() <= 40;
                let mut tr = Trace::line(label, pts, PALETTE[(gi * ycs.len() + k) % PALETTE.len()]);
                if sparse {
                    tr = tr.with_markers();
                }
                traces.push(tr);
            }
            if let Some(bc) = bc {
                bounds.push((g.clone(), xy(bc)?));
            }
        }
        let identical = bounds.windows(2).all(|w| w[0].1 == w[1].1);
        let bname = spec.bound.clone().unwrap_or_default();
        if identical {
            if let Some((_, pts)) = bounds.into_iter().next() {
                traces.push(Trace::line(bname, pts, BOUND_COLOR).dashed());
            }
        } else {
            for (gi, (g, pts)) in bounds.into_iter().enumerate() {
                let color = PALETTE[(gi * ycs.len()) % PALETTE.len()];
                traces.push(Trace::line(format!("{g}: {bname}"), pts, color).dashed());
            }
        }
        let unit = y_unit(spec, &spec.y[0], f);
        panels.push(Panel::Xy(XyPanel {
            title: if f.is_empty() {
                source_name(table)
            } else {
                format!("{}: {f}", source_name(table))
            },
            x_label: x_label(&spec.x),
            y_label: with_unit(&spec.y.join(", "), &unit),
            log_x: spec.log_x,
            log_y: spec.log_y,
            traces,
            ..XyPanel::default()
        }));
    }
    let title = spec.title.clone().unwrap_or_else(|| {
        format!(
            "{}: {} against {}",
            source_name(table),
            spec.y.join(", "),
            spec.x
        )
    });
    Ok(Figure::new(title, panels))
}

/// What to draw as a colour map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapSpec {
    pub x: String,
    pub y: String,
    pub value: String,
    /// One map per distinct value (default `parameter` when there is one).
    pub facet: Option<String>,
    pub filters: Vec<(String, String)>,
    pub last_of: Option<String>,
    /// A point to mark, e.g. the true CoM.
    pub marker: Option<(f64, f64)>,
    pub marker_label: String,
    pub title: Option<String>,
}

/// `value` over the grid of distinct (x, y), one map per facet value.
pub fn map_figure(table: &CsvTable, spec: &MapSpec) -> Result<Figure, LoadError> {
    let (xc, yc, vc) = (
        table.column(&spec.x)?,
        table.column(&spec.y)?,
        table.column(&spec.value)?,
    );
    let fc = spec.facet.as_deref().map(|f| table.column(f)).transpose()?;
    let mut rows = filtered(table, &spec.filters)?;
    if let Some(last) = &spec.last_of {
        let lc = table.column(last)?;
        rows = keep_last(
            table,
            rows,
            |r| {
                format!(
                    "{}\u{1f}{}\u{1f}{}",
                    fc.map_or("", |c| table.text(r, c)),
                    table.text(r, xc),
                    table.text(r, yc)
                )
            },
            lc,
        )?;
    }
    if rows.is_empty() {
        return Err(LoadError::NoRows {
            path: table.path.clone(),
        });
    }
    let mut panels = Vec::new();
    for f in distinct(table, fc, &rows) {
        let mut cells: Vec<(f64, f64, Option<f64>, u64)> = Vec::new();
        for &r in rows
            .iter()
            .filter(|&&r| fc.is_none_or(|c| table.text(r, c) == f))
        {
            let need = |c: usize, name: &str| -> Result<f64, LoadError> {
                table.number(r, c)?.ok_or_else(|| LoadError::Value {
                    path: table.path.clone(),
                    line: table.rows[r].0,
                    column: name.to_string(),
                    value: String::new(),
                })
            };
            cells.push((
                need(xc, &spec.x)?,
                need(yc, &spec.y)?,
                table.number(r, vc)?,
                table.rows[r].0,
            ));
        }
        let axis = |k: usize| {
            let mut v: Vec<f64> = cells
                .iter()
                .map(|c| if k == 0 { c.0 } else { c.1 })
                .collect();
            v.sort_by(f64::total_cmp);
            v.dedup();
            v
        };
        let (xs, ys) = (axis(0), axis(1));
        let mut values = vec![vec![None; xs.len()]; ys.len()];
        let mut line_of = vec![vec![0u64; xs.len()]; ys.len()];
        for &(x, y, v, line) in &cells {
            let ix = xs.partition_point(|&a| a < x);
            let iy = ys.partition_point(|&a| a < y);
            if line_of[iy][ix] != 0 {
                return Err(LoadError::Mismatch {
                    path: table.path.clone(),
                    message: format!(
                        "lines {} and {line}: two rows for {} = {x}, {} = {y}{}",
                        line_of[iy][ix],
                        spec.x,
                        spec.y,
                        if f.is_empty() {
                            String::new()
                        } else {
                            format!(" ({f})")
                        }
                    ),
                });
            }
            line_of[iy][ix] = line;
            values[iy][ix] = v;
        }
        let unit = if spec.value.ends_with("_pct") {
            "%"
        } else {
            unit_of(&f)
        };
        panels.push(Panel::Heat(HeatPanel {
            title: if f.is_empty() {
                source_name(table)
            } else {
                format!("{}: {f}", source_name(table))
            },
            x_label: x_label(&spec.x),
            y_label: x_label(&spec.y),
            value_label: with_unit(&spec.value, unit),
            xs,
            ys,
            values,
            marker: spec.marker.map(|(x, y)| (x, y, spec.marker_label.clone())),
        }));
    }
    let title = spec.title.clone().unwrap_or_else(|| {
        format!(
            "{}: {} over {} and {}",
            source_name(table),
            spec.value,
            spec.x,
            spec.y
        )
    });
    Ok(Figure::new(title, panels))
}

/// The output stem of a figure: `path` without a `.png` / `.svg` extension.
pub fn stem(path: &std::path::Path) -> PathBuf {
    match path.extension().and_then(|e| e.to_str()) {
        Some("png" | "svg") => path.with_extension(""),
        _ => path.to_path_buf(),
    }
}
