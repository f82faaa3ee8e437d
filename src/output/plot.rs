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
use plotters::prelude::*;

use crate::output::tables::read_batches;
use crate::output::{AtomicFile, OutputError};
use crate::run::Status;

/// Every figure is against simulated time.
const X_LABEL: &str = "t [s]";

/// Pixel size of every figure.
const SIZE: (u32, u32) = (1100, 650);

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
    /// Index into the palette (one per run).
    colour: usize,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

/// One figure.
struct Figure {
    file: &'static str,
    title: String,
    y_label: &'static str,
    log_y: bool,
    series: Vec<Series>,
}

/// A setting of `tradeoff.parquet` that can be drawn (completed, error > 0).
struct Setting {
    label: String,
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
    "rate",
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
                "reference {} at h = {:.3e} s, {:.1} s",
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
        let label = text(&point, row)
            .split(' ')
            .map(|kv| match kv.split_once('=') {
                Some((key, value)) => format!(
                    "{}={}",
                    key.rsplit('.').next().unwrap_or(key),
                    value.trim_matches('"')
                ),
                None => kv.to_string(),
            })
            .collect::<Vec<_>>()
            .join(" ");
        settings.push(Setting {
            label: format!("{} {label}", text(&method, row)),
            wall: wall.value(row),
            error: error.value(row),
            pareto: flag("pareto", row),
        });
    }
    Ok(TradeoffFigure {
        title: format!("Δυ error against CPU time ({reference}); ● Pareto front"),
        settings,
    })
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
                .map(|p| format!("{p} = {}", get(p, row)))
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
                    points,
                })
            })
            .collect()
    };
    let mut out = Vec::new();
    // a figure only where some run has the quantity
    let mut add = |file, title: String, y_label, log_y, series: Vec<Series>| {
        if !series.is_empty() {
            out.push(Figure {
                file,
                title,
                y_label,
                log_y,
                series,
            });
        }
    };
    let mut spin = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        if let (Some(w), Some(w18)) = (
            column(&r.columns, "spin_rate"),
            column(&r.columns, "spin_rate_eq18"),
        ) {
            spin.push(Series {
                label: format!("{}: Ω", label(r)),
                colour: i,
                dashed: false,
                points: w,
            });
            spin.push(Series {
                label: format!("{}: Ω₁₈ (18)", label(r)),
                colour: i,
                dashed: true,
                points: w18,
            });
        }
    }
    add(
        "spin_rate",
        format!("{scenario}: spin rate Ω(t) and the conservation law (18), dashed"),
        "Ω [rad/s]",
        false,
        spin,
    );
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

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (x0, x1) = range(fig.series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let (y0, y1) = range(fig.series.iter().flat_map(|s| s.points.iter().map(|p| p.1)));
    // tiny or huge values (a drift of 1e-13) need exponents to be read at all
    let scientific = y1 - y0 < 1e-3 || y0.abs().max(y1.abs()) > 1e5;
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(&fig.title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(90);
    let palette = |i: usize| Palette99::pick(i).to_rgba();
    macro_rules! series {
        ($chart:expr, $legend:expr) => {{
            let chart = &mut $chart;
            chart
                .configure_mesh()
                .y_label_formatter(&|&v| {
                    // a tick at zero computed as 1e-29
                    let v = if v.abs() < 1e-9 * (y1 - y0) { 0.0 } else { v };
                    if fig.log_y {
                        format!("{v:.0e}")
                    } else if scientific {
                        format!("{v:.2e}")
                    } else {
                        format!("{v}")
                    }
                })
                .x_desc(X_LABEL)
                .y_desc(fig.y_label)
                .label_style(("sans-serif", 15))
                .axis_desc_style(("sans-serif", 17))
                .draw()
                .map_err(e)?;
            for s in &fig.series {
                // 1 px: plotters' bitmap backend draws wider near-vertical segments past the plot area
                let style = palette(s.colour).stroke_width(1);
                let c = palette(s.colour);
                if s.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(s.points.iter().copied(), 6, 4, style))
                        .map_err(e)?
                        .label(&s.label)
                        .legend(move |(x, y)| {
                            EmptyElement::at((x, y))
                                + PathElement::new(vec![(0, 0), (7, 0)], c.stroke_width(2))
                                + PathElement::new(vec![(13, 0), (20, 0)], c.stroke_width(2))
                        });
                } else {
                    chart
                        .draw_series(LineSeries::new(s.points.iter().copied(), style))
                        .map_err(e)?
                        .label(&s.label)
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                        });
                }
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .position($legend)
                .draw()
                .map_err(e)?;
        }};
    }
    if fig.log_y {
        let mut chart = builder
            .build_cartesian_2d(x0..x1, (y0.max(1e-18)..y1.max(1e-17)).log_scale())
            .map_err(e)?;
        series!(chart, SeriesLabelPosition::MiddleRight);
    } else {
        let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?;
        series!(chart, SeriesLabelPosition::UpperRight);
    }
    root.present().map_err(e)
}

/// The tradeoff figure: one point per setting on log-log axes, the Pareto
/// front filled and joined.
fn draw_tradeoff<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &TradeoffFigure,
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
        .caption(&fig.title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(90)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .x_desc("wall time of the run on one core [s] (log)")
        .y_desc("Δυ RMS error [deg] (log)")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .draw()
        .map_err(e)?;
    let colour = Palette99::pick(0).to_rgba();
    let mut front: Vec<(f64, f64)> = fig
        .settings
        .iter()
        .filter(|s| s.pareto)
        .map(|s| (s.wall, s.error))
        .collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    chart
        .draw_series(LineSeries::new(front, colour.stroke_width(1)))
        .map_err(e)?;
    for s in &fig.settings {
        let style = if s.pareto {
            colour.filled()
        } else {
            colour.stroke_width(1)
        };
        chart
            .draw_series(std::iter::once(Circle::new((s.wall, s.error), 4, style)))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(Text::new(
                s.label.clone(),
                (s.wall, s.error),
                ("sans-serif", 12),
            )))
            .map_err(e)?;
    }
    root.present().map_err(e)
}

fn draw_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &Chart,
) -> Result<(), String> {
    match chart {
        Chart::Lines(fig) => draw(root, fig),
        Chart::Tradeoff(fig) => draw_tradeoff(root, fig),
    }
}

fn render(fig: &Chart, path: &Path, format: Format) -> Result<(), PlotError> {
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
                &SVGBackend::with_string(&mut svg, SIZE).into_drawing_area(),
                fig,
            )
            .map_err(fail)?;
            file.writer().write_all(svg.as_bytes()).map_err(io)?;
        }
        Format::Png => {
            let mut rgb = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
            draw_chart(
                &BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area(),
                fig,
            )
            .map_err(fail)?;
            image::codecs::png::PngEncoder::new(file.writer())
                .write_image(&rgb, SIZE.0, SIZE.1, image::ColorType::Rgb8)
                .map_err(|e| fail(e.to_string()))?;
        }
    }
    file.commit()?;
    Ok(())
}

/// Draws every figure that `dir`'s runs support into `out_dir`; returns the files.
pub fn plot(
    dir: &Path,
    out_dir: &Path,
    format: Format,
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
        render(&Chart::Tradeoff(fig), &path, format)?;
        return Ok(vec![path]);
    }
    let (scenario, runs) = load_runs(dir, select)?;
    let mut written = Vec::new();
    for fig in figures(&scenario, &runs) {
        let path = out_dir.join(format!("{}.{}", fig.file, format.extension()));
        render(&Chart::Lines(fig), &path, format)?;
        written.push(path);
    }
    Ok(written)
}
