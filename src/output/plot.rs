//! `unspool plot`: the paper's figures from an output directory's own files
//! (`summary.parquet` and the runs' `timeseries.parquet`), drawn with
//! plotters and an embedded font (DejaVu Sans), so no system fonts are needed.

use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};

use arrow::array::{Array, ArrayRef, Float64Array, RecordBatch};
use arrow::util::display::{ArrayFormatter, FormatOptions};
use image::ImageEncoder as _;
use plotters::coord::Shift;
use plotters::element::{DashedPathElement, Drawable, PointCollection};
use plotters::prelude::*;
use plotters_backend::{BackendCoord, DrawingErrorKind};

use crate::output::tables::read_batches;
use crate::output::{AtomicFile, OutputError};
use crate::run::Status;

/// Every figure is against simulated time.
const X_LABEL: &str = "t [s]";

/// The size of the figures [px]; text, marks and margins scale with it,
/// so that twice the size is the same figure at twice the resolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Size {
    pub width: u32,
    pub height: u32,
}

impl Size {
    /// The size the figures are designed at.
    pub const DEFAULT: Size = Size {
        width: 1100,
        height: 650,
    };

    /// The scale of text and marks against [`Size::DEFAULT`].
    fn scale(self) -> f64 {
        (self.width as f64 / Size::DEFAULT.width as f64)
            .min(self.height as f64 / Size::DEFAULT.height as f64)
    }

    /// `px` pixels at the default size, at this one (at least 1).
    fn px(self, px: f64) -> u32 {
        (px * self.scale()).round().max(1.0) as u32
    }
}

/// Markers drawn along each run's line, one shape per run, at staggered
/// times: runs whose lines coincide still show every run's marks.
const MARKERS_PER_LINE: usize = 8;

/// The embedded font.
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Svg,
    Png,
}

impl Format {
    fn extension(self) -> &'static str {
        match self {
            Format::Svg => "svg",
            Format::Png => "png",
        }
    }
}

/// Why the figures could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error(
        "{0}: no runs to plot (is this an `unspool run` output directory with a summary.parquet?)"
    )]
    NoRuns(PathBuf),
    #[error("--select {0}: no run has that value (the runs have {1})")]
    NoMatch(String, String),
    #[error("--select {0}: expected KEY=VALUE with KEY a summary column")]
    BadSelect(String),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("drawing {path}: {message}")]
    Draw { path: PathBuf, message: String },
}

/// One line of a figure.
struct Series {
    label: String,
    /// Index into the palette and the marker shapes (one per run).
    colour: usize,
    dashed: bool,
    /// Whether the line carries its run's markers (a run's main line does; a
    /// companion such as Ω₁₈, dashed, does not).
    marked: bool,
    points: Vec<(f64, f64)>,
}

/// One plot area of a figure: its y axis and its lines.
struct Panel {
    y_label: &'static str,
    log_y: bool,
    series: Vec<Series>,
}

/// One figure: its panels stacked over one time axis.
struct Figure {
    file: &'static str,
    title: String,
    panels: Vec<Panel>,
}

/// A setting of `tradeoff.parquet` that can be drawn (completed, error > 0).
struct Setting {
    label: String,
    /// The method and the knobs other than its step (or tolerance): the
    /// settings of one group are one line of the work–precision figure.
    group: String,
    wall: f64,
    error: f64,
    pareto: bool,
}

/// The speed-against-accuracy figure of a `tradeoff.parquet`.
struct TradeoffFigure {
    title: String,
    settings: Vec<Setting>,
}

/// What one file draws.
enum Chart {
    Lines(Figure),
    Tradeoff(TradeoffFigure),
}

/// A run found in the summary, with its time series' columns.
struct Run {
    label: String,
    status: String,
    boundary: String,
    columns: RecordBatch,
}

fn text(array: &ArrayRef, row: usize) -> String {
    ArrayFormatter::try_new(array.as_ref(), &FormatOptions::default())
        .map(|f| f.value(row).to_string())
        .unwrap_or_default()
}

/// Summary columns that are parameters (their values label the runs).
const PARAMETERS: &[&str] = &[
    "length",
    "linear_density",
    "tip_mass",
    "nodes",
    "stiffness",
    "damping",
    "boundary",
    "velocity_turn",
    "radius",
    "pitch",
    "rate",
    "speed",
    "reel_inertia",
    "constants",
    "inertia",
    "spin_rate_initial",
    "hub_offset",
    "blades",
    "end_time",
    "sample_interval",
];

fn concat(batches: Vec<RecordBatch>) -> Option<RecordBatch> {
    let schema = batches.first()?.schema();
    arrow::compute::concat_batches(&schema, &batches).ok()
}

fn column(batch: &RecordBatch, name: &str) -> Option<Vec<(f64, f64)>> {
    let t = batch
        .column_by_name("t")?
        .as_any()
        .downcast_ref::<Float64Array>()?;
    let y = batch
        .column_by_name(name)?
        .as_any()
        .downcast_ref::<Float64Array>()?;
    let points: Vec<(f64, f64)> = (0..t.len())
        .filter(|&i| y.is_valid(i) && y.value(i).is_finite())
        .map(|i| (t.value(i), y.value(i)))
        .collect();
    // at most ~3000 points a line: enough for the eye, small files
    let stride = points.len().div_ceil(3000).max(1);
    let mut thinned: Vec<(f64, f64)> = points.iter().step_by(stride).copied().collect();
    if let Some(&last) = points.last()
        && thinned.last() != Some(&last)
    {
        thinned.push(last);
    }
    (!thinned.is_empty()).then_some(thinned)
}

/// The settings of `path` (a `tradeoff.parquet`): each completed one with a
/// positive `Δυ` RMS error; the reference (error 0) goes into the title.
fn load_tradeoff(path: &Path) -> Result<TradeoffFigure, PlotError> {
    let (_, batches) = read_batches(path)?;
    let batch = concat(batches).ok_or_else(|| PlotError::NoRuns(path.to_path_buf()))?;
    let strings = |name: &str| batch.column_by_name(name).cloned();
    let floats = |name: &str| {
        batch
            .column_by_name(name)
            .and_then(|c| c.as_any().downcast_ref::<Float64Array>().cloned())
    };
    let (Some(point), Some(status), Some(method), Some(wall), Some(error), Some(step)) = (
        strings("point"),
        strings("status"),
        strings("method"),
        floats("wall_s"),
        floats("dv_rms_err_deg"),
        floats("step"),
    ) else {
        return Err(PlotError::NoRuns(path.to_path_buf()));
    };
    let flag = |name: &str, row: usize| {
        text(&strings(name).expect("checked before the loop"), row) == "true"
    };
    if strings("reference").is_none() || strings("pareto").is_none() {
        return Err(PlotError::NoRuns(path.to_path_buf()));
    }
    let mut reference = String::new();
    let mut settings = Vec::new();
    for row in 0..batch.num_rows() {
        if flag("reference", row) {
            reference = format!(
                "reference {} at h = {:.3e} s, {:.3} s",
                text(&method, row),
                step.value(row),
                wall.value(row)
            );
        }
        // a log axis takes positive errors only (NaN compares false)
        let drawable = error.is_valid(row) && error.value(row) > 0.0;
        if text(&status, row) != Status::Completed.name() || !drawable {
            continue;
        }
        // `integrator.step=0.01 thread.nodes=40` → `step=0.01 nodes=40`
        let knobs: Vec<(String, String)> = text(&point, row)
            .split(' ')
            .map(|kv| match kv.split_once('=') {
                Some((key, value)) => (
                    key.rsplit('.').next().unwrap_or(key).to_string(),
                    short_number(value.trim_matches('"')),
                ),
                None => (kv.to_string(), String::new()),
            })
            .collect();
        let shown = |(k, v): &(String, String)| {
            if v.is_empty() {
                k.clone()
            } else {
                format!("{k}={v}")
            }
        };
        let label = knobs
            .iter()
            .filter(|(k, _)| k != "method")
            .map(shown)
            .collect::<Vec<_>>()
            .join(" ");
        let others: Vec<String> = knobs
            .iter()
            .filter(|(k, _)| !matches!(k.as_str(), "step" | "tolerance" | "method"))
            .map(shown)
            .collect();
        let method = text(&method, row);
        settings.push(Setting {
            label: format!("{method} {label}"),
            group: [method]
                .into_iter()
                .chain(others)
                .collect::<Vec<_>>()
                .join(" "),
            wall: wall.value(row),
            error: error.value(row),
            pareto: flag("pareto", row),
        });
    }
    Ok(TradeoffFigure {
        title: format!(
            "work–precision: Δυ error against the run's time, a line per method ({reference}); ● Pareto front"
        ),
        settings,
    })
}

/// A number of a label as it is typed (`1e-8`, `2e-4`) where its decimals
/// would run long (a point's value as TOML writes it: `0.00000001`): below
/// 1e-3 or from 1e5 on; any other text as it is. For the figures and the
/// tables printed for people, not for the files' `point` columns.
pub fn short_number(value: &str) -> String {
    match value.parse::<f64>() {
        Ok(v) if v != 0.0 && v.is_finite() && !(1e-3..1e5).contains(&v.abs()) => format!("{v:e}"),
        _ => value.to_string(),
    }
}

/// Reads the runs of `dir` that match `select` (`KEY=VALUE` on summary columns).
fn load_runs(dir: &Path, select: &[String]) -> Result<(String, Vec<Run>), PlotError> {
    let summary_path = dir.join("summary.parquet");
    if !summary_path.exists() {
        return Err(PlotError::NoRuns(dir.to_path_buf()));
    }
    let (_, batches) = read_batches(&summary_path)?;
    let summary = concat(batches).ok_or_else(|| PlotError::NoRuns(dir.to_path_buf()))?;
    let rows = summary.num_rows();
    let get = |name: &str, row: usize| {
        summary
            .column_by_name(name)
            .map(|c| text(c, row))
            .unwrap_or_default()
    };
    let mut keep: Vec<usize> = (0..rows).collect();
    for s in select {
        let (key, value) = s
            .split_once('=')
            .ok_or_else(|| PlotError::BadSelect(s.clone()))?;
        let column = summary
            .column_by_name(key.trim())
            .ok_or_else(|| PlotError::BadSelect(s.clone()))?;
        let wanted = value.trim();
        let matches = |row: usize| {
            let have = text(column, row);
            have == wanted
                || matches!((have.parse::<f64>(), wanted.parse::<f64>()), (Ok(a), Ok(b)) if a == b)
        };
        let before: BTreeSet<String> = keep.iter().map(|&r| text(column, r)).collect();
        keep.retain(|&r| matches(r));
        if keep.is_empty() {
            return Err(PlotError::NoMatch(
                s.clone(),
                before.into_iter().collect::<Vec<_>>().join(", "),
            ));
        }
    }
    if keep.is_empty() {
        return Err(PlotError::NoRuns(dir.to_path_buf()));
    }
    // label runs by the parameters that differ between them
    let differs = |p: &&str| {
        keep.iter()
            .map(|&r| get(p, r))
            .collect::<BTreeSet<_>>()
            .len()
            > 1
    };
    let mut varying: Vec<&str> = PARAMETERS.iter().copied().filter(differs).collect();
    // the step follows from the others when it is "auto": a label only when nothing else differs
    if varying.is_empty() && differs(&"step") {
        varying.push("step");
    }
    let scenario = get("scenario", keep[0]);
    let mut runs = Vec::new();
    for &row in &keep {
        let run_id = get("run_id", row);
        let (_, batches) =
            read_batches(&dir.join("runs").join(&run_id).join("timeseries.parquet"))?;
        let Some(columns) = concat(batches) else {
            continue;
        };
        let label = if varying.is_empty() {
            run_id.clone()
        } else {
            varying
                .iter()
                .map(|&p| match p {
                    // already name=value
                    "constants" => get(p, row),
                    _ => format!("{p} = {}", get(p, row)),
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        runs.push(Run {
            label,
            status: get("status", row),
            boundary: get("boundary", row),
            columns,
        });
    }
    if runs.is_empty() {
        return Err(PlotError::NoRuns(dir.to_path_buf()));
    }
    Ok((scenario, runs))
}

fn figures(scenario: &str, runs: &[Run]) -> Vec<Figure> {
    let label = |r: &Run| {
        if r.status == Status::Completed.name() {
            r.label.clone()
        } else {
            format!("{} ({})", r.label, r.status)
        }
    };
    let lines = |name: &str| -> Vec<Series> {
        runs.iter()
            .enumerate()
            .filter_map(|(i, r)| {
                column(&r.columns, name).map(|points| Series {
                    label: label(r),
                    colour: i,
                    dashed: false,
                    marked: true,
                    points,
                })
            })
            .collect()
    };
    let mut out = Vec::new();
    // a figure only where some run has the quantity
    let (mut spin, mut residual) = (Vec::new(), Vec::new());
    for (i, r) in runs.iter().enumerate() {
        if let (Some(w), Some(w18)) = (
            column(&r.columns, "spin_rate"),
            column(&r.columns, "spin_rate_eq18"),
        ) {
            // both columns are of the same samples, thinned alike
            residual.push(Series {
                label: label(r),
                colour: i,
                dashed: false,
                marked: true,
                points: w
                    .iter()
                    .zip(&w18)
                    .filter(|(a, b)| a.0 == b.0 && b.1 != 0.0)
                    .map(|(a, b)| (a.0, (a.1 - b.1) / b.1))
                    .collect(),
            });
            spin.push(Series {
                label: format!("{}: Ω", label(r)),
                colour: i,
                dashed: false,
                marked: true,
                points: w,
            });
            spin.push(Series {
                label: format!("{}: Ω₁₈ (18)", label(r)),
                colour: i,
                dashed: true,
                marked: false,
                points: w18,
            });
        }
    }
    if !spin.is_empty() {
        out.push(Figure {
            file: "spin_rate",
            title: format!(
                "{scenario}: spin rate Ω(t) and the conservation law (18), dashed; below, their relative difference"
            ),
            panels: vec![
                Panel {
                    y_label: "Ω [rad/s]",
                    log_y: false,
                    series: spin,
                },
                Panel {
                    y_label: "(Ω − Ω₁₈)/Ω₁₈ [1]",
                    log_y: false,
                    series: residual,
                },
            ],
        });
    }
    let mut add = |file, title: String, y_label, log_y, series: Vec<Series>| {
        if !series.is_empty() {
            out.push(Figure {
                file,
                title,
                panels: vec![Panel {
                    y_label,
                    log_y,
                    series,
                }],
            });
        }
    };
    add(
        "dv",
        format!("{scenario}: angle Δυ(t) of the chosen node at Q"),
        "Δυ [deg]",
        false,
        lines("dv_deg"),
    );
    if runs
        .iter()
        .all(|r| column(&r.columns, "spin_rate").is_none())
    {
        let offline: Vec<Series> = lines("max_offline")
            .into_iter()
            .map(|mut s| {
                let r = &runs[s.colour];
                if !s.label.contains("boundary") {
                    s.label = format!("{} [{} boundary]", s.label, r.boundary);
                }
                // a log axis needs positive values: exact zeros sit at the floor
                for p in &mut s.points {
                    p.1 = p.1.max(1e-18);
                }
                s
            })
            .collect();
        add(
            "offline",
            format!("{scenario}: largest distance of a descended node from y = 0, z = r"),
            "distance [m] (log)",
            true,
            offline,
        );
    }
    add(
        "angmom_drift",
        format!("{scenario}: angular-momentum drift (H − H(0) − Σ jumps)/|H(0)|"),
        "relative drift [1]",
        false,
        lines("angmom_drift"),
    );
    out
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if lo == hi {
        let pad = if lo == 0.0 { 1e-12 } else { lo.abs() * 1e-3 };
        (lo - pad, hi + pad)
    } else {
        let pad = 0.03 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

/// A tick of a log axis: `1e-11`, `3e-12`, `2.5e-3` (never `0e0`).
fn log_tick(v: f64) -> String {
    format!("{v:.1e}").replace(".0e", "e")
}

/// A tick of a log axis that plotters marks at every 1…9 of a decade:
/// labelled at 1, 2 and 5 only, so that the labels near a decade's end do
/// not run into each other (`7e-18e-19e-11e0`).
fn sparse_log_tick(v: f64) -> String {
    let mantissa = v / 10f64.powf(v.log10().floor());
    if [1.0, 2.0, 5.0, 10.0]
        .iter()
        .any(|m| (mantissa - m).abs() < 1e-6 * m)
    {
        log_tick(v)
    } else {
        String::new()
    }
}

/// A tick of a linear axis over `[lo, hi]`, with the digits that tell
/// neighbouring ticks apart (about a tenth of the span) and no more:
/// exponents for tiny or huge values, `0` for a zero computed as 1e-29.
fn linear_tick(v: f64, lo: f64, hi: f64) -> String {
    let span = (hi - lo).abs().max(f64::MIN_POSITIVE);
    let magnitude = lo.abs().max(hi.abs());
    if v.abs() < 1e-9 * span {
        return "0".into();
    }
    let decade = |x: f64| x.log10().floor() as i32;
    if !(1e-3..1e5).contains(&magnitude) {
        let digits = (decade(magnitude) - decade(span / 10.0)).clamp(1, 12) as usize;
        format!("{v:.digits$e}")
    } else {
        let decimals = (-decade(span / 10.0)).clamp(0, 12) as usize;
        format!("{v:.decimals$}")
    }
}

/// Where run `run` of `runs` puts its markers on `points` (in time order):
/// [`MARKERS_PER_LINE`] times over `[x0, x1]`, shifted by a share of the
/// spacing per run.
fn marker_points(
    points: &[(f64, f64)],
    run: usize,
    runs: usize,
    (x0, x1): (f64, f64),
) -> Vec<(f64, f64)> {
    let spacing = (x1 - x0) / MARKERS_PER_LINE as f64;
    (0..MARKERS_PER_LINE)
        .filter_map(|k| {
            let t = x0 + spacing * (k as f64 + (run as f64 + 0.5) / runs.max(1) as f64);
            let i = points.partition_point(|p| p.0 < t);
            points.get(i).filter(|p| p.0 <= x1).copied()
        })
        .collect()
}

/// A run's marker, drawn in pixels around a point: a circle, triangle,
/// square or cross by run (so that coinciding runs stay apart); nothing
/// when not `shown` (the legend of a line without markers).
struct Marker<C> {
    at: C,
    run: usize,
    size: i32,
    colour: RGBAColor,
    shown: bool,
}

impl<'a, C> PointCollection<'a, C> for &'a Marker<C> {
    type Point = &'a C;
    type IntoIter = std::iter::Once<&'a C>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::once(&self.at)
    }
}

impl<C, DB: DrawingBackend> Drawable<DB> for Marker<C> {
    fn draw<I: Iterator<Item = BackendCoord>>(
        &self,
        mut points: I,
        backend: &mut DB,
        _: (u32, u32),
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        let Some((x, y)) = points.next().filter(|_| self.shown) else {
            return Ok(());
        };
        let (s, style) = (self.size, self.colour.stroke_width(1));
        // lines, not paths: a figure's polylines are its series
        let mut lines = |corners: &[BackendCoord]| {
            corners
                .iter()
                .zip(corners.iter().cycle().skip(1))
                .try_for_each(|(&a, &b)| backend.draw_line(a, b, &style))
        };
        match self.run % 4 {
            0 => backend.draw_circle((x, y), s as u32, &style, false),
            1 => lines(&[(x, y - s - 1), (x + s + 1, y + s), (x - s - 1, y + s)]),
            2 => backend.draw_rect((x - s, y - s), (x + s, y + s), &style, false),
            _ => {
                backend.draw_line((x - s, y - s), (x + s, y + s), &style)?;
                backend.draw_line((x - s, y + s), (x + s, y - s), &style)
            }
        }
    }
}

/// The legend of `chart`'s labelled series, at `position`.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    size: Size,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", size.px(14.0)))
        .legend_area_size(size.px(30.0))
        .position(position)
        .draw()
        .map_err(|e| e.to_string())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    size: Size,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let plots = root
        .margin(size.px(8.0), 0, 0, 0)
        .titled(&fig.title, ("sans-serif", size.px(22.0)))
        .map_err(e)?;
    // one time axis for every panel; the first panel gets the most height
    let all = || fig.panels.iter().flat_map(|p| &p.series);
    let (x0, x1) = range(all().flat_map(|s| s.points.iter().map(|p| p.0)));
    let areas = match fig.panels.len() {
        1 => vec![plots],
        _ => {
            let (top, bottom) = plots.split_vertically((62).percent_height());
            vec![top, bottom]
        }
    };
    let runs = all().map(|s| s.colour + 1).max().unwrap_or(1);
    for (k, (panel, area)) in fig.panels.iter().zip(&areas).enumerate() {
        // the time axis is named once, under the last panel
        let x_label = if k + 1 == areas.len() { X_LABEL } else { "" };
        draw_panel(area, panel, size, (x0, x1, x_label), runs)?;
    }
    root.present().map_err(e)
}

fn draw_panel<'a, DB: DrawingBackend + 'a>(
    root: &'a DrawingArea<DB, Shift>,
    panel: &Panel,
    size: Size,
    (x0, x1, x_label): (f64, f64, &str),
    runs: usize,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (y0, y1) = range(
        panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1)),
    );
    let mut builder = ChartBuilder::on(root);
    builder
        .margin(size.px(15.0))
        .x_label_area_size(size.px(45.0))
        .y_label_area_size(size.px(100.0));
    let palette = |i: usize| Palette99::pick(i).to_rgba();
    let mark = size.px(4.0) as i32;
    macro_rules! series {
        ($chart:expr, $legend:expr, $tick:expr) => {{
            let chart = &mut $chart;
            chart
                .configure_mesh()
                .y_label_formatter(&$tick)
                .x_desc(x_label)
                .y_desc(panel.y_label)
                .label_style(("sans-serif", size.px(15.0)))
                .axis_desc_style(("sans-serif", size.px(17.0)))
                .draw()
                .map_err(e)?;
            for s in &panel.series {
                // thin: plotters' bitmap backend draws wider near-vertical segments past the plot area
                let c = palette(s.colour);
                let style = c.stroke_width(size.px(1.0));
                let legend = c.stroke_width(size.px(2.0));
                let (marked, run) = (s.marked, s.colour);
                let drawn = if s.dashed {
                    chart.draw_series(DashedLineSeries::new(
                        s.points.iter().copied(),
                        size.px(6.0),
                        size.px(4.0),
                        style,
                    ))
                } else {
                    chart.draw_series(LineSeries::new(s.points.iter().copied(), style))
                };
                let dashed = s.dashed;
                let dash = size.px(7.0) as i32;
                drawn
                    .map_err(e)?
                    .label(&s.label)
                    .legend(move |(x, y)| {
                        // a solid line is one dash longer than the sample
                        let (on, off) = if dashed { (dash, dash) } else { (4 * dash, 1) };
                        EmptyElement::at((x, y))
                            + DashedPathElement::new(vec![(0, 0), (3 * dash, 0)], on, off, legend)
                            + Marker {
                                at: (3 * dash / 2, 0),
                                run,
                                size: mark,
                                colour: c,
                                shown: marked,
                            }
                    });
                if s.marked {
                    chart
                        .draw_series(
                            marker_points(&s.points, s.colour, runs, (x0, x1))
                                .into_iter()
                                .map(|at| Marker {
                                    at,
                                    run,
                                    size: mark,
                                    colour: c,
                                    shown: true,
                                }),
                        )
                        .map_err(e)?;
                }
            }
            draw_legend(chart, size, $legend)?;
        }};
    }
    if panel.log_y {
        let mut chart = builder
            .build_cartesian_2d(x0..x1, (y0.max(1e-18)..y1.max(1e-17)).log_scale())
            .map_err(e)?;
        series!(
            chart,
            SeriesLabelPosition::MiddleRight,
            |&v: &f64| log_tick(v)
        );
    } else {
        let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?;
        series!(chart, SeriesLabelPosition::UpperRight, |&v: &f64| {
            linear_tick(v, y0, y1)
        });
    }
    Ok(())
}

/// The tradeoff figure: one point per setting on log-log axes, the Pareto
/// front filled and joined.
fn draw_tradeoff<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &TradeoffFigure,
    size: Size,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    // a factor of 2 around the points; 8 to the right, for the labels
    let bounds = |values: Vec<f64>, right: f64| {
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo / 2.0, hi * right)
    };
    let (x0, x1) = bounds(fig.settings.iter().map(|s| s.wall).collect(), 8.0);
    let (y0, y1) = bounds(fig.settings.iter().map(|s| s.error).collect(), 2.0);
    let mut chart = ChartBuilder::on(root)
        .caption(&fig.title, ("sans-serif", size.px(20.0)))
        .margin(size.px(15.0))
        .x_label_area_size(size.px(45.0))
        .y_label_area_size(size.px(90.0))
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|&v| sparse_log_tick(v))
        .y_label_formatter(&|&v| sparse_log_tick(v))
        .x_desc("wall time of the run on one core [s] (log)")
        .y_desc("Δυ RMS error [deg] (log)")
        .label_style(("sans-serif", size.px(15.0)))
        .axis_desc_style(("sans-serif", size.px(17.0)))
        .draw()
        .map_err(e)?;
    // one line per group (a method over its steps), in the order of time
    let groups: Vec<&str> = fig.settings.iter().fold(Vec::new(), |mut groups, s| {
        if !groups.contains(&s.group.as_str()) {
            groups.push(&s.group);
        }
        groups
    });
    let colour_of = |group: &str| {
        Palette99::pick(groups.iter().position(|g| *g == group).unwrap_or(0)).to_rgba()
    };
    let by_time = |keep: &dyn Fn(&Setting) -> bool| {
        let mut points: Vec<(f64, f64)> = fig
            .settings
            .iter()
            .filter(|s| keep(s))
            .map(|s| (s.wall, s.error))
            .collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        points
    };
    for group in &groups {
        let c = colour_of(group);
        let legend = c.stroke_width(size.px(2.0));
        let dash = size.px(7.0) as i32;
        chart
            .draw_series(LineSeries::new(
                by_time(&|s: &Setting| s.group == *group),
                c.stroke_width(size.px(1.0)),
            ))
            .map_err(e)?
            .label(*group)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 3 * dash, y)], legend));
    }
    chart
        .draw_series(DashedLineSeries::new(
            by_time(&|s: &Setting| s.pareto),
            size.px(6.0),
            size.px(4.0),
            BLACK.mix(0.5).stroke_width(size.px(1.0)),
        ))
        .map_err(e)?;
    draw_legend(&mut chart, size, SeriesLabelPosition::UpperRight)?;
    for s in &fig.settings {
        let colour = colour_of(&s.group);
        let style = if s.pareto {
            colour.filled()
        } else {
            colour.stroke_width(size.px(1.0))
        };
        chart
            .draw_series(std::iter::once(Circle::new(
                (s.wall, s.error),
                size.px(4.0),
                style,
            )))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(Text::new(
                s.label.clone(),
                (s.wall, s.error),
                ("sans-serif", size.px(12.0)),
            )))
            .map_err(e)?;
    }
    root.present().map_err(e)
}

fn draw_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &Chart,
    size: Size,
) -> Result<(), String> {
    match chart {
        Chart::Lines(fig) => draw(root, fig, size),
        Chart::Tradeoff(fig) => draw_tradeoff(root, fig, size),
    }
}

fn render(fig: &Chart, path: &Path, format: Format, size: Size) -> Result<(), PlotError> {
    let pixels = (size.width, size.height);
    let fail = |message: String| PlotError::Draw {
        path: path.to_path_buf(),
        message,
    };
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = AtomicFile::create(path)?;
    match format {
        Format::Svg => {
            let mut svg = String::new();
            draw_chart(
                &SVGBackend::with_string(&mut svg, pixels).into_drawing_area(),
                fig,
                size,
            )
            .map_err(fail)?;
            file.writer().write_all(svg.as_bytes()).map_err(io)?;
        }
        Format::Png => {
            let mut rgb = vec![0u8; size.width as usize * size.height as usize * 3];
            draw_chart(
                &BitMapBackend::with_buffer(&mut rgb, pixels).into_drawing_area(),
                fig,
                size,
            )
            .map_err(fail)?;
            image::codecs::png::PngEncoder::new(file.writer())
                .write_image(&rgb, size.width, size.height, image::ColorType::Rgb8)
                .map_err(|e| fail(e.to_string()))?;
        }
    }
    file.commit()?;
    Ok(())
}

/// Draws every figure that `dir`'s runs support into `out_dir`, of `size`;
/// returns the files.
pub fn plot(
    dir: &Path,
    out_dir: &Path,
    format: Format,
    size: Size,
    select: &[String],
) -> Result<Vec<PathBuf>, PlotError> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| {
        PlotError::Draw {
            path: out_dir.to_path_buf(),
            message: "the embedded font does not load".into(),
        }
    })?;
    let tradeoff = dir.join("tradeoff.parquet");
    if tradeoff.exists() {
        // an `unspool tradeoff` directory: its one figure
        let fig = load_tradeoff(&tradeoff)?;
        if fig.settings.is_empty() {
            return Err(PlotError::NoRuns(dir.to_path_buf()));
        }
        let path = out_dir.join(format!("tradeoff.{}", format.extension()));
        render(&Chart::Tradeoff(fig), &path, format, size)?;
        return Ok(vec![path]);
    }
    let (scenario, runs) = load_runs(dir, select)?;
    let mut written = Vec::new();
    for fig in figures(&scenario, &runs) {
        let path = out_dir.join(format!("{}.{}", fig.file, format.extension()));
        render(&Chart::Lines(fig), &path, format, size)?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_decade_is_labelled_at_one_two_and_five() {
        let labels: Vec<String> = (1..=10).map(|m| sparse_log_tick(m as f64 * 0.1)).collect();
        assert_eq!(
            labels,
            ["1e-1", "2e-1", "", "", "5e-1", "", "", "", "", "1e0"].map(String::from)
        );
        assert_eq!(sparse_log_tick(3e-5), "");
        assert_eq!(sparse_log_tick(2e-5), "2e-5");
    }

    #[test]
    fn a_labels_long_decimals_read_as_typed() {
        assert_eq!(short_number("0.00000001"), "1e-8");
        assert_eq!(short_number("0.00025"), "2.5e-4");
        assert_eq!(short_number("1000000000.0"), "1e9");
        // short enough as they are, and text that is no number
        for same in ["0.002", "40", "0", "sdirk2", "inf"] {
            assert_eq!(short_number(same), same);
        }
    }

    #[test]
    fn log_ticks_read_as_their_values() {
        assert_eq!(log_tick(1e-11), "1e-11");
        assert_eq!(log_tick(1e-15), "1e-15");
        assert_eq!(log_tick(0.1), "1e-1");
        assert_eq!(log_tick(2.5e-3), "2.5e-3");
        for v in [1e-15, 3e-12, 0.04, 2.0, 7e5] {
            let back: f64 = log_tick(v).parse().unwrap();
            assert!((back / v - 1.0).abs() < 0.05, "{v}");
        }
    }

    #[test]
    fn linear_ticks_have_the_digits_that_tell_them_apart() {
        // plotters' ticks carry round-off: 4.800000000000001 over [4.1, 6.0]
        assert_eq!(linear_tick(4.800000000000001, 4.1, 6.0), "4.8");
        assert_eq!(
            linear_tick(-0.0012000000000000001, -0.0017, -0.0001),
            "-0.0012"
        );
        assert_eq!(linear_tick(5.98015, 5.9800, 5.9803), "5.98015");
        // a drift of 1e-13 needs exponents; a zero computed as 1e-29 is 0
        assert_eq!(linear_tick(8.0e-14, -2e-14, 1.2e-13), "8.0e-14");
        assert_eq!(linear_tick(1e-29, -2e-14, 1.2e-13), "0");
        assert_eq!(linear_tick(250000.0, 0.0, 1e6), "2.5e5");
        assert_eq!(linear_tick(12.0, 0.0, 15.0), "12");
    }

    #[test]
    fn markers_of_each_run_sit_on_its_line_at_staggered_times() {
        let line: Vec<(f64, f64)> = (0..=1000).map(|i| (i as f64 * 0.01, i as f64)).collect();
        let first = marker_points(&line, 0, 2, (0.0, 10.0));
        let second = marker_points(&line, 1, 2, (0.0, 10.0));
        assert_eq!(
            (first.len(), second.len()),
            (MARKERS_PER_LINE, MARKERS_PER_LINE)
        );
        assert!(first.iter().chain(&second).all(|p| line.contains(p)));
        // half a spacing apart (1.25 s of 10 s / 8)
        for (a, b) in first.iter().zip(&second) {
            assert!((b.0 - a.0 - 0.625).abs() < 0.011, "{a:?} {b:?}");
        }
    }
}
