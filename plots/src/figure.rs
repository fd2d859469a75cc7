//! The drawing model: a [`Figure`] is a title, a figure-wide legend and a grid of panels, each an
//! x-y plot ([`XyPanel`]: lines, bands, vertical markers, linear or log axes) or a map
//! ([`HeatPanel`]: a value over a grid of two swept quantities). [`render`] draws one figure
//! as PNG and / or SVG with plotters; the text comes from the embedded font
//! ([`crate::font`]), so nothing on the machine is needed.
//!
//! The legend sits in the header, above the panels, so it never covers data: every panel of a
//! figure shows the same kinds of series (estimate, band, truth, capture...).

use crate::font::{self, FAMILY};
use plotters::coord::ranged1d::{KeyPointHint, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

pub use plotters::style::RGBColor;

/// An output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Png,
    Svg,
}

impl Format {
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }
    /// PNG and SVG.
    pub const BOTH: [Format; 2] = [Format::Png, Format::Svg];
}

/// A figure could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum DrawError {
    #[error("{path}: cannot draw: {message}")]
    Backend { path: PathBuf, message: String },
    #[error("{path}: cannot create the directory: {source}")]
    Dir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("figure \"{title}\": {message}")]
    Empty { title: String, message: String },
    #[error(transparent)]
    Font(#[from] font::FontError),
}

/// The colours of successive series (the matplotlib "tab10" cycle).
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
pub const TRUTH_COLOR: RGBColor = RGBColor(0, 0, 0);
pub const CAPTURE_COLOR: RGBColor = RGBColor(200, 0, 0);
pub const BOUND_COLOR: RGBColor = RGBColor(90, 90, 90);

/// One line of an [`XyPanel`].
#[derive(Debug, Clone)]
pub struct Trace {
    /// Legend text (traces of the same label in several panels have one legend entry).
    pub label: String,
    /// Points in order; a non-finite y breaks the line.
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub dashed: bool,
    pub width: u32,
    /// Draw a marker at every point (sparse series such as a sweep or the bound rows).
    pub markers: bool,
}

impl Trace {
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Trace {
        Trace {
            label: label.into(),
            points,
            color,
            dashed: false,
            width: 2,
            markers: false,
        }
    }
    pub fn dashed(mut self) -> Trace {
        self.dashed = true;
        self
    }
    pub fn with_markers(mut self) -> Trace {
        self.markers = true;
        self
    }
}

/// A filled band between two curves (e.g. estimate +- sigma).
#[derive(Debug, Clone)]
pub struct Band {
    pub label: String,
    /// (x, low, high); a non-finite bound breaks the band.
    pub points: Vec<(f64, f64, f64)>,
    pub color: RGBColor,
}

/// A vertical marker (e.g. the capture instant).
#[derive(Debug, Clone)]
pub struct VLine {
    pub label: String,
    pub x: f64,
    pub color: RGBColor,
}

/// An x-y plot.
#[derive(Debug, Clone, Default)]
pub struct XyPanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    pub traces: Vec<Trace>,
    pub bands: Vec<Band>,
    pub vlines: Vec<VLine>,
    /// The x range (default: that of the traces).
    pub x_range: Option<(f64, f64)>,
    /// Traces whose y range the axis covers (default all); bands never widen it.
    pub range_from: Option<Vec<usize>>,
}

/// A value over a grid of two quantities (a 2-D sweep), colour-coded with a scale.
#[derive(Debug, Clone, Default)]
pub struct HeatPanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Legend of the colour scale.
    pub value_label: String,
    /// Cell centres, ascending.
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    /// values[iy][ix]; None leaves a cell blank.
    pub values: Vec<Vec<Option<f64>>>,
    /// A point to mark (e.g. the true CoM), with its legend text.
    pub marker: Option<(f64, f64, String)>,
}

#[derive(Debug, Clone)]
pub enum Panel {
    Xy(XyPanel),
    Heat(HeatPanel),
}

impl Panel {
    fn title(&self) -> &str {
        match self {
            Panel::Xy(p) => &p.title,
            Panel::Heat(p) => &p.title,
        }
    }
}

/// A titled grid of panels.
#[derive(Debug, Clone)]
pub struct Figure {
    pub title: String,
    pub panels: Vec<Panel>,
    /// Panels per row (default: 1 for one panel, else 2).
    pub columns: Option<usize>,
    /// Size of one panel in pixels.
    pub panel_size: (u32, u32),
}

impl Figure {
    pub fn new(title: impl Into<String>, panels: Vec<Panel>) -> Figure {
        Figure {
            title: title.into(),
            panels,
            columns: None,
            panel_size: (600, 380),
        }
    }

    fn grid(&self) -> (usize, usize) {
        let n = self.panels.len().max(1);
        let cols = self
            .columns
            .unwrap_or(if n == 1 { 1 } else { 2 })
            .clamp(1, n);
        (n.div_ceil(cols), cols)
    }

    /// Legend entries of the whole figure, each label once, in order of appearance.
    fn legend(&self) -> Vec<LegendEntry> {
        let mut out: Vec<LegendEntry> = Vec::new();
        let mut add = |e: LegendEntry| {
            if !e.label.is_empty() && !out.iter().any(|o| o.label == e.label) {
                out.push(e);
            }
        };
        for p in &self.panels {
            match p {
                Panel::Xy(p) => {
                    for b in &p.bands {
                        add(LegendEntry {
                            label: b.label.clone(),
                            color: b.color,
                            kind: Swatch::Fill,
                        });
                    }
                    for t in &p.traces {
                        add(LegendEntry {
                            label: t.label.clone(),
                            color: t.color,
                            kind: if t.dashed {
                                Swatch::Dashed
                            } else {
                                Swatch::Line
                            },
                        });
                    }
                    for v in &p.vlines {
                        add(LegendEntry {
                            label: v.label.clone(),
                            color: v.color,
                            kind: Swatch::Dashed,
                        });
                    }
                }
                Panel::Heat(h) => {
                    if let Some((_, _, label)) = &h.marker {
                        add(LegendEntry {
                            label: label.clone(),
                            color: TRUTH_COLOR,
                            kind: Swatch::Cross,
                        });
                    }
                }
            }
        }
        out
    }
}

#[derive(Debug, Clone, Copy)]
enum Swatch {
    Line,
    Dashed,
    Fill,
    Cross,
}

#[derive(Debug, Clone)]
struct LegendEntry {
    label: String,
    color: RGBColor,
    kind: Swatch,
}

const TITLE_PX: u32 = 22;
const LEGEND_PX: u32 = 15;
const PANEL_TITLE_PX: u32 = 16;
const TICK_PX: u32 = 13;
const AXIS_PX: u32 = 15;

/// Draws `fig` to `stem.<ext>` for every format; returns the files written.
pub fn render(fig: &Figure, stem: &Path, formats: &[Format]) -> Result<Vec<PathBuf>, DrawError> {
    font::ensure()?;
    if fig.panels.is_empty() {
        return Err(DrawError::Empty {
            title: fig.title.clone(),
            message: "no panels".into(),
        });
    }
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| DrawError::Dir {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let (rows, cols) = fig.grid();
    let legend = fig.legend();
    let width = fig.panel_size.0 * cols as u32;
    let legend_rows = legend_layout(&legend, width).1;
    let header = 16 + TITLE_PX + 8 + legend_rows * (LEGEND_PX + 10) + 6;
    let size = (width, header + fig.panel_size.1 * rows as u32);
    let mut written = Vec::new();
    for &format in formats {
        let path = stem.with_extension(format.extension());
        let backend_err = |message: String| DrawError::Backend {
            path: path.clone(),
            message,
        };
        match format {
            Format::Png => {
                let root = BitMapBackend::new(&path, size).into_drawing_area();
                draw_figure(&root, fig, &legend, header, (rows, cols), true)
                    .map_err(backend_err)?;
                root.present().map_err(|e| backend_err(e.to_string()))?;
            }
            Format::Svg => {
                let root = SVGBackend::new(&path, size).into_drawing_area();
                draw_figure(&root, fig, &legend, header, (rows, cols), false)
                    .map_err(backend_err)?;
                root.present().map_err(|e| backend_err(e.to_string()))?;
            }
        }
        written.push(path);
    }
    Ok(written)
}

type DrawResult = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Places the legend entries in rows across `width`: (x offset of each, number of rows).
fn legend_layout(legend: &[LegendEntry], width: u32) -> (Vec<(u32, u32)>, u32) {
    let mut pos = Vec::new();
    let (mut x, mut row) = (20u32, 0u32);
    for e in legend {
        let w = 40 + font::text_width(&e.label, LEGEND_PX) + 28;
        if x + w > width.saturating_sub(10) && x > 20 {
            x = 20;
            row += 1;
        }
        pos.push((x, row));
        x += w;
    }
    (pos, if legend.is_empty() { 0 } else { row + 1 })
}

/// `segmented`: draw solid lines segment by segment. The bitmap backend joins the segments of
/// a thick polyline with mitres, which at the sharp turns of a noisy trace become long spikes
/// out of the plot; separate segments have no joins. SVG viewers join lines properly.
fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    legend: &[LegendEntry],
    header: u32,
    (rows, cols): (usize, usize),
    segmented: bool,
) -> DrawResult {
    root.fill(&WHITE).map_err(err)?;
    let (head, body) = root.split_vertically(header);
    head.draw(&Text::new(
        fig.title.clone(),
        (20, 14),
        (FAMILY, TITLE_PX).into_font().color(&BLACK),
    ))
    .map_err(err)?;
    let (pos, _) = legend_layout(legend, root.dim_in_pixel().0);
    let top = 14 + TITLE_PX as i32 + 12;
    for (e, &(x, row)) in legend.iter().zip(&pos) {
        let y = top + (row * (LEGEND_PX + 10)) as i32 + LEGEND_PX as i32 / 2;
        let x = x as i32;
        match e.kind {
            Swatch::Line => head
                .draw(&PathElement::new(
                    vec![(x, y), (x + 32, y)],
                    e.color.stroke_width(3),
                ))
                .map_err(err)?,
            Swatch::Dashed => head
                .draw(&DashedPathElement::new(
                    vec![(x, y), (x + 32, y)],
                    6,
                    4,
                    e.color.stroke_width(2),
                ))
                .map_err(err)?,
            Swatch::Fill => head
                .draw(&Rectangle::new(
                    [(x, y - 6), (x + 32, y + 6)],
                    e.color.mix(0.3).filled(),
                ))
                .map_err(err)?,
            Swatch::Cross => head
                .draw(&Cross::new((x + 16, y), 6, e.color.stroke_width(2)))
                .map_err(err)?,
        }
        head.draw(&Text::new(
            e.label.clone(),
            (x + 40, y - LEGEND_PX as i32 / 2 - 1),
            (FAMILY, LEGEND_PX).into_font().color(&BLACK),
        ))
        .map_err(err)?;
    }
    let areas = body.split_evenly((rows, cols));
    for (area, panel) in areas.iter().zip(&fig.panels) {
        match panel {
            Panel::Xy(p) => draw_xy_panel(area, p, segmented),
            Panel::Heat(h) => draw_heat_panel(area, h),
        }
        .map_err(|m| format!("panel \"{}\": {m}", panel.title()))?;
    }
    Ok(())
}

const LOG_END_SLACK: f64 = 1.02;

/// The range a set of values covers, widened so that it is never empty.
fn padded(lo: f64, hi: f64, log: bool) -> Option<(f64, f64)> {
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    if log {
        let (lo, hi) = (lo.max(f64::MIN_POSITIVE), hi.max(f64::MIN_POSITIVE));
        let a = 10f64.powf(lo.log10().floor());
        let mut b = 10f64.powf(hi.log10().ceil());
        if b <= a {
            b = a * 10.0;
        }
        // a hair wider, so that the decades at the ends get their tick labels
        Some((a / LOG_END_SLACK, b * LOG_END_SLACK))
    } else {
        let span = hi - lo;
        let pad = if span > 1e-9 * hi.abs().max(lo.abs()) && span > 0.0 {
            0.05 * span
        } else {
            (0.01 * hi.abs()).max(1e-12)
        };
        Some((lo - pad, hi + pad))
    }
}

/// Min and max of the finite values (positive only on a log axis).
fn extent(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    values
        .filter(|v| v.is_finite() && (!log || *v > 0.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        })
}

/// Tick label of a linear axis whose ticks are about `step` apart; steps below 1e-4 in
/// exponent form (`-4e-7`: plain decimals would not fit beside the axis).
fn linear_label(v: f64, step: f64) -> String {
    let decimals = if step > 0.0 && step.is_finite() {
        (-(step.log10().floor())).clamp(0.0, 12.0) as usize
    } else {
        3
    };
    if decimals > 4 {
        if v.abs() < 0.5 * step {
            return "0".to_string();
        }
        // the step's leading digit is what differs between ticks
        let digits = (v.abs().log10().floor() - step.log10().floor()).clamp(0.0, 6.0) as usize;
        return format!("{v:.digits$e}");
    }
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// Tick label of a log axis: the powers of ten only ("1e-6").
fn log_label(v: f64) -> String {
    let e = v.log10();
    if (e - e.round()).abs() < 1e-6 {
        let e = e.round() as i32;
        match e {
            0 => "1".into(),
            1 => "10".into(),
            2 => "100".into(),
            _ => format!("1e{e}"),
        }
    } else {
        String::new()
    }
}

fn draw_xy_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &XyPanel,
    segmented: bool,
) -> DrawResult {
    let (xlo, xhi) = match p.x_range {
        Some(r) => r,
        None => extent(
            p.traces
                .iter()
                .flat_map(|t| t.points.iter().map(|q| q.0))
                .chain(p.bands.iter().flat_map(|b| b.points.iter().map(|q| q.0))),
            p.log_x,
        ),
    };
    let ranged: Vec<&Trace> = match &p.range_from {
        Some(ix) => ix.iter().filter_map(|&i| p.traces.get(i)).collect(),
        None => p.traces.iter().collect(),
    };
    let in_x = |x: f64| x >= xlo && x <= xhi;
    let (ylo, yhi) = extent(
        ranged
            .iter()
            .flat_map(|t| t.points.iter().filter(|q| in_x(q.0)).map(|q| q.1)),
        p.log_y,
    );
    let (ylo, yhi) = padded(ylo, yhi, p.log_y)
        .or_else(|| {
            // only bands (or nothing finite): take the bands' range
            let (a, b) = extent(
                p.bands
                    .iter()
                    .flat_map(|b| b.points.iter().flat_map(|q| [q.1, q.2])),
                p.log_y,
            );
            padded(a, b, p.log_y)
        })
        .ok_or_else(|| "no finite value to draw".to_string())?;
    let (xlo, xhi) = if p.log_x {
        padded(xlo, xhi, true)
    } else if xhi > xlo {
        Some((xlo, xhi))
    } else {
        padded(xlo, xhi, false)
    }
    .ok_or_else(|| "no finite x value".to_string())?;
    xy_chart(
        area,
        p,
        Axis::new(xlo, xhi, p.log_x),
        Axis::new(ylo, yhi, p.log_y),
        segmented,
    )
}

/// A linear or logarithmic axis with its own tick placement ([`Ticks`]).
#[derive(Debug, Clone)]
struct Axis {
    lo: f64,
    hi: f64,
    ticks: Ticks,
}

impl Axis {
    fn new(lo: f64, hi: f64, log: bool) -> Axis {
        Axis {
            lo,
            hi,
            // a log axis labels decades only: it can take a few more
            ticks: Ticks::new(lo, hi, log, if log { 10 } else { 8 }),
        }
    }
    fn scaled(&self, v: f64) -> f64 {
        if self.ticks.log {
            v.max(f64::MIN_POSITIVE).ln()
        } else {
            v
        }
    }
}

impl Ranged for Axis {
    type FormatOption = plotters::coord::ranged1d::NoDefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let (a, b) = (self.scaled(self.lo), self.scaled(self.hi));
        let frac = ((self.scaled(*value) - a) / (b - a)).clamp(-4.0, 5.0);
        limit.0 + (frac * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.ticks.light.clone()
        } else {
            self.ticks.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

impl ValueFormatter<f64> for Axis {
    fn format_ext(&self, value: &f64) -> String {
        self.ticks.label(*value)
    }
}

/// Tick marks of an axis: labelled ("bold") and grid-only ("light") positions, each an exact
/// multiple of the step (plotters' own placement accumulates rounding error and drops the
/// last tick of ranges far from 0, e.g. 434.75..435.05).
#[derive(Debug, Clone, PartialEq)]
struct Ticks {
    bold: Vec<f64>,
    light: Vec<f64>,
    log: bool,
    /// Distance between bold ticks (linear axes), for the label's decimals.
    step: f64,
}

impl Ticks {
    fn new(lo: f64, hi: f64, log: bool, max: usize) -> Ticks {
        if log {
            let (a, b) = (lo.log10().ceil() as i32, hi.log10().floor() as i32);
            let decades = (b - a + 1).max(1) as usize;
            let every = decades.div_ceil(max).max(1) as i32;
            let bold: Vec<f64> = (a..=b)
                .filter(|e| (e - a) % every == 0)
                .map(|e| 10f64.powi(e))
                .collect();
            let mut light = Vec::new();
            for e in (a - 1)..=b {
                if every == 1 && decades <= 4 {
                    light.extend((2..10).map(|m| f64::from(m) * 10f64.powi(e)));
                }
                light.push(10f64.powi(e));
            }
            light.retain(|v| *v >= lo && *v <= hi);
            return Ticks {
                bold,
                light,
                log,
                step: 0.0,
            };
        }
        let span = hi - lo;
        if !(span > 0.0 && span.is_finite()) {
            return Ticks {
                bold: vec![lo],
                light: vec![],
                log,
                step: 0.0,
            };
        }
        let raw = span / max as f64;
        let mag = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .iter()
            .map(|m| m * mag)
            .find(|s| span / s <= max as f64)
            .unwrap_or(10.0 * mag);
        let multiples = |step: f64| -> Vec<f64> {
            let (k0, k1) = ((lo / step).ceil() as i64, (hi / step).floor() as i64);
            (k0..=k1).map(|k| k as f64 * step).collect()
        };
        // one light grid line between labels (more only clutter the panel and the file)
        let sub = 2.0;
        Ticks {
            bold: multiples(step),
            light: multiples(step / sub),
            log,
            step,
        }
    }

    fn label(&self, v: f64) -> String {
        if self.log {
            log_label(v)
        } else {
            linear_label(v, self.step)
        }
    }
}

/// Splits points at non-finite values into drawable runs, clamping y into the axis.
fn runs(points: &[(f64, f64)], (ylo, yhi): (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur = Vec::new();
    for &(x, y) in points {
        if x.is_finite() && y.is_finite() {
            cur.push((x, y.clamp(ylo, yhi)));
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// At most this many points per drawn line: more are thinned to min/max per pixel column
/// (the picture is the same, the SVG stays small).
const MAX_POINTS: usize = 1200;

/// Keeps the first, the last and the extreme points of each of `MAX_POINTS / 2` buckets.
fn thin(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    thin_to(points, MAX_POINTS)
}

/// [`thin`] to at most about `max` points.
fn thin_to(points: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    // the inner points of a flat stretch add nothing (a truth held constant, a known parameter)
    let points: Vec<(f64, f64)> = (0..points.len())
        .filter(|&i| {
            i == 0
                || i + 1 == points.len()
                || points[i].1 != points[i - 1].1
                || points[i].1 != points[i + 1].1
        })
        .map(|i| points[i])
        .collect();
    if points.len() <= max {
        return points;
    }
    let buckets = (max / 2).max(1);
    let per = points.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(max + 2);
    for chunk in points.chunks(per) {
        let (mut imin, mut imax) = (0, 0);
        for (i, q) in chunk.iter().enumerate() {
            if q.1 < chunk[imin].1 {
                imin = i;
            }
            if q.1 > chunk[imax].1 {
                imax = i;
            }
        }
        let (a, b) = (imin.min(imax), imin.max(imax));
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    if out.last() != points.last() {
        out.push(*points.last().expect("non-empty"));
    }
    out
}

fn xy_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: &XyPanel,
    x: Axis,
    y: Axis,
    segmented: bool,
) -> DrawResult {
    let (xt, yt) = (x.ticks.clone(), y.ticks.clone());
    let (xlo, xhi, ylo, yhi) = (x.lo, x.hi, y.lo, y.hi);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FAMILY, PANEL_TITLE_PX).into_font())
        .margin_top(6)
        .margin_left(8)
        .margin_right(18)
        .margin_bottom(6)
        .x_label_area_size(44)
        .y_label_area_size(78)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    let xfmt = |v: &f64| xt.label(*v);
    let yfmt = |v: &f64| yt.label(*v);
    chart
        .configure_mesh()
        .x_desc(&p.x_label)
        .y_desc(&p.y_label)
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style((FAMILY, TICK_PX).into_font())
        .axis_desc_style((FAMILY, AXIS_PX).into_font())
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(err)?;
    let clamp_y = |y: f64| y.clamp(ylo, yhi);
    for b in &p.bands {
        // one polygon per run of finite bounds
        let mut start = 0;
        while start < b.points.len() {
            let end = b.points[start..]
                .iter()
                .position(|q| !(q.0.is_finite() && q.1.is_finite() && q.2.is_finite()))
                .map_or(b.points.len(), |i| start + i);
            if end > start + 1 {
                let seg = &b.points[start..end];
                // a soft fill: half the points of a line do
                let upper = thin_to(
                    seg.iter().map(|q| (q.0, clamp_y(q.2))).collect(),
                    MAX_POINTS / 2,
                );
                let lower = thin_to(
                    seg.iter().map(|q| (q.0, clamp_y(q.1))).collect(),
                    MAX_POINTS / 2,
                );
                let poly: Vec<(f64, f64)> =
                    upper.into_iter().chain(lower.into_iter().rev()).collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(
                        poly,
                        b.color.mix(0.25).filled(),
                    )))
                    .map_err(err)?;
            }
            start = end + 1;
        }
    }
    for v in &p.vlines {
        if v.x >= xlo && v.x <= xhi {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(v.x, ylo), (v.x, yhi)],
                    6,
                    4,
                    v.color.stroke_width(2),
                ))
                .map_err(err)?;
        }
    }
    for t in &p.traces {
        let style = t.color.stroke_width(t.width);
        for run in runs(&t.points, (ylo, yhi)) {
            let run = thin(run);
            if t.markers {
                chart
                    .draw_series(run.iter().map(|&q| Circle::new(q, 3, t.color.filled())))
                    .map_err(err)?;
            }
            if t.dashed {
                chart
                    .draw_series(DashedLineSeries::new(run, 8, 5, style))
                    .map_err(err)?;
            } else if segmented {
                chart
                    .draw_series(
                        run.windows(2)
                            .map(|w| PathElement::new(vec![w[0], w[1]], style)),
                    )
                    .map_err(err)?;
            } else {
                chart
                    .draw_series(LineSeries::new(run, style))
                    .map_err(err)?;
            }
        }
    }
    Ok(())
}

/// Blue (negative) - white (0) - red (positive), `v` in -1..1.
fn diverging(v: f64) -> RGBColor {
    let v = v.clamp(-1.0, 1.0);
    let (r, g, b) = if v < 0.0 {
        let a = -v;
        (1.0 - 0.8 * a, 1.0 - 0.6 * a, 1.0 - 0.1 * a)
    } else {
        (1.0 - 0.1 * v, 1.0 - 0.75 * v, 1.0 - 0.8 * v)
    };
    RGBColor((r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8)
}

/// Cell edges around ascending centres.
fn edges(c: &[f64]) -> Vec<f64> {
    match c.len() {
        0 => vec![],
        1 => vec![c[0] - 0.5, c[0] + 0.5],
        n => {
            let mut e = Vec::with_capacity(n + 1);
            e.push(c[0] - (c[1] - c[0]) / 2.0);
            for i in 0..n - 1 {
                e.push((c[i] + c[i + 1]) / 2.0);
            }
            e.push(c[n - 1] + (c[n - 1] - c[n - 2]) / 2.0);
            e
        }
    }
}

fn draw_heat_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, h: &HeatPanel) -> DrawResult {
    let (ex, ey) = (edges(&h.xs), edges(&h.ys));
    if ex.is_empty() || ey.is_empty() {
        return Err("empty grid".into());
    }
    let vmax = h
        .values
        .iter()
        .flatten()
        .flatten()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    if vmax == 0.0 && h.values.iter().flatten().flatten().next().is_none() {
        return Err("no value in the grid".into());
    }
    let vmax = if vmax > 0.0 { vmax } else { 1.0 };
    let (w, _) = area.dim_in_pixel();
    let (plot, scale) = area.split_horizontally(w.saturating_sub(110));
    let (x0, x1) = (ex[0], *ex.last().expect("edges"));
    let (y0, y1) = (ey[0], *ey.last().expect("edges"));
    let mut chart = ChartBuilder::on(&plot)
        .caption(&h.title, (FAMILY, PANEL_TITLE_PX).into_font())
        .margin(8)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(Axis::new(x0, x1, false), Axis::new(y0, y1, false))
        .map_err(err)?;
    let (xa, ya) = (Ticks::new(x0, x1, false, 8), Ticks::new(y0, y1, false, 8));
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(&h.x_label)
        .y_desc(&h.y_label)
        .x_label_formatter(&|v| xa.label(*v))
        .y_label_formatter(&|v| ya.label(*v))
        .label_style((FAMILY, TICK_PX).into_font())
        .axis_desc_style((FAMILY, AXIS_PX).into_font())
        .draw()
        .map_err(err)?;
    let mut cells = Vec::new();
    for (iy, row) in h.values.iter().enumerate() {
        for (ix, v) in row.iter().enumerate() {
            if let (Some(v), Some(&xa), Some(&xb), Some(&ya), Some(&yb)) =
                (v, ex.get(ix), ex.get(ix + 1), ey.get(iy), ey.get(iy + 1))
            {
                cells.push(Rectangle::new(
                    [(xa, ya), (xb, yb)],
                    diverging(v / vmax).filled(),
                ));
            }
        }
    }
    chart.draw_series(cells).map_err(err)?;
    if let Some((mx, my, _)) = &h.marker {
        chart
            .draw_series(std::iter::once(Cross::new(
                (*mx, *my),
                7,
                TRUTH_COLOR.stroke_width(3),
            )))
            .map_err(err)?;
    }
    // colour scale: -vmax .. vmax
    let mut bar = ChartBuilder::on(&scale)
        .margin_top(40)
        .margin_bottom(52)
        .margin_right(8)
        .y_label_area_size(56)
        .build_cartesian_2d(Axis::new(0.0, 1.0, false), Axis::new(-vmax, vmax, false))
        .map_err(err)?;
    let vt = Ticks::new(-vmax, vmax, false, 8);
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(&h.value_label)
        .y_label_formatter(&|v| vt.label(*v))
        .label_style((FAMILY, TICK_PX).into_font())
        .axis_desc_style((FAMILY, AXIS_PX).into_font())
        .draw()
        .map_err(err)?;
    let steps = 64;
    bar.draw_series((0..steps).map(|i| {
        let a = -vmax + 2.0 * vmax * i as f64 / steps as f64;
        let b = -vmax + 2.0 * vmax * (i + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            diverging((a + b) / 2.0 / vmax).filled(),
        )
    }))
    .map_err(err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_have_the_digits_of_the_step() {
        assert_eq!(linear_label(2452.0, 20.0), "2452");
        assert_eq!(linear_label(0.25, 0.05), "0.25");
        assert_eq!(linear_label(-0.0001, 0.5), "0.0");
        assert_eq!(linear_label(-4e-7, 2e-7), "-4e-7");
        assert_eq!(linear_label(1.2e-6, 2e-7), "1.2e-6");
        assert_eq!(linear_label(1e-22, 2e-7), "0");
        assert_eq!(log_label(1e-6), "1e-6");
        assert_eq!(log_label(10.0), "10");
        assert_eq!(log_label(3e-6), "");
    }

    #[test]
    fn ticks_are_exact_multiples_and_keep_the_ends() {
        let t = Ticks::new(434.72, 435.03, false, 8);
        assert_eq!(t.step, 0.05);
        assert_eq!(t.bold.first(), Some(&434.75));
        assert_eq!(t.bold.last(), Some(&435.0));
        assert_eq!(t.label(435.0), "435.00");
        let t = Ticks::new(0.0, 30.0, false, 8);
        assert_eq!(t.bold, [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]);
        // 17 decades: every third labelled
        let t = Ticks::new(1e-14 / 1.02, 100.0 * 1.02, true, 8);
        assert_eq!(t.bold.len(), 6, "{:?}", t.bold);
        assert_eq!((t.bold[0], t.bold[1]), (1e-14, 1e-11));
        assert_eq!(t.label(1e-14), "1e-14");
        let t = Ticks::new(0.0098, 1.02, true, 8);
        assert_eq!(t.bold, [0.01, 0.1, 1.0]);
        assert!(t.light.contains(&0.05));
        assert_eq!(Ticks::new(0.0, 1.0, false, 8).light.len(), 11);
    }

    #[test]
    fn ranges_are_never_empty() {
        assert_eq!(padded(5.0, 5.0, false), Some((4.95, 5.05)));
        let decades = |lo: f64, hi: f64| {
            let (a, b) = padded(lo, hi, true).unwrap();
            (
                (a * LOG_END_SLACK).log10().round(),
                (b / LOG_END_SLACK).log10().round(),
            )
        };
        assert_eq!(decades(2e-7, 3e-3), (-7.0, -2.0));
        assert_eq!(decades(1e-3, 1e-3), (-3.0, -2.0));
        assert_eq!(padded(f64::INFINITY, f64::NEG_INFINITY, false), None);
    }

    #[test]
    fn lines_break_at_non_finite_values_and_are_thinned() {
        let r = runs(
            &[(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0), (3.0, 9.0)],
            (0.0, 5.0),
        );
        assert_eq!(r, vec![vec![(0.0, 1.0)], vec![(2.0, 3.0), (3.0, 5.0)]]);
        let flat: Vec<(f64, f64)> = (0..100).map(|i| (i as f64, 1.0)).collect();
        assert_eq!(thin(flat), vec![(0.0, 1.0), (99.0, 1.0)]);
        let many: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64, (i % 7) as f64)).collect();
        let t = thin(many);
        assert!(t.len() <= MAX_POINTS + 1, "{}", t.len());
        assert_eq!(t.last(), Some(&(9999.0, (9999 % 7) as f64)));
        assert!(t.iter().any(|q| q.1 == 6.0) && t.iter().any(|q| q.1 == 0.0));
    }
}
