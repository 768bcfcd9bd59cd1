//! Figures (SVG and PNG) from a run's `ticks.csv`, a tuner's `history.csv`, or one IT2
//! block: the paper's Figs. 10-19 and more.

use anyhow::{anyhow, bail, Context, Result};
use it2track_services::model::fuzzy::FisConfig;
use it2track_services::record::{read_csv, TickRecord};
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// Log-scale panels show values below this as this.
const LOG_FLOOR: f64 = 1e-14;

const BLACK_: RGBColor = RGBColor(0, 0, 0);
const BLUE_: RGBColor = RGBColor(0, 90, 181);
const RED_: RGBColor = RGBColor(220, 50, 32);
const GREEN_: RGBColor = RGBColor(0, 140, 70);
const ORANGE_: RGBColor = RGBColor(230, 130, 0);
pub const PALETTE: [RGBColor; 10] = [
    BLUE_,
    RED_,
    GREEN_,
    ORANGE_,
    RGBColor(120, 60, 160),
    RGBColor(100, 100, 100),
    RGBColor(0, 160, 200),
    RGBColor(170, 120, 0),
    RGBColor(220, 0, 140),
    RGBColor(0, 120, 110),
];

/// One curve, or a shaded band between two curves.
pub struct Series {
    label: String,
    color: RGBColor,
    dashed: bool,
    points: Vec<(f64, f64)>,
    /// With a band, `points` is the lower edge and this the upper.
    upper: Option<Vec<(f64, f64)>>,
}

pub fn line(label: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.to_string(),
        color,
        dashed: false,
        points,
        upper: None,
    }
}

/// A shaded band between `lower` and `upper`, given at the same x values.
pub fn band(
    label: &str,
    color: RGBColor,
    lower: Vec<(f64, f64)>,
    upper: Vec<(f64, f64)>,
) -> Series {
    Series {
        upper: Some(upper),
        ..line(label, color, lower)
    }
}

fn dashed(label: &str, color: RGBColor, points: Vec<(f64, f64)>) -> Series {
    Series {
        dashed: true,
        ..line(label, color, points)
    }
}

pub struct Panel {
    pub x_label: String,
    pub y_label: String,
    pub log_x: bool,
    pub log_y: bool,
    pub series: Vec<Series>,
}

pub fn panel(x_label: &str, y_label: &str, series: Vec<Series>) -> Panel {
    Panel {
        x_label: x_label.to_string(),
        y_label: y_label.to_string(),
        log_x: false,
        log_y: false,
        series,
    }
}

/// Panels stacked top to bottom under one title.
pub struct Figure {
    pub name: &'static str,
    pub title: String,
    pub panels: Vec<Panel>,
}

fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        let v = if log { v.max(LOG_FLOOR) } else { v };
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return if log { (LOG_FLOOR, 1.0) } else { (-1.0, 1.0) };
    }
    if log {
        return (lo / 2.0, hi * 2.0);
    }
    let pad = if hi > lo { 0.05 * (hi - lo) } else { 0.5 };
    (lo - pad, hi + pad)
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Panel) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let all = || {
        p.series
            .iter()
            .flat_map(|s| s.points.iter().chain(s.upper.iter().flatten()))
    };
    let (x0, x1) = range(all().map(|q| q.0), p.log_x);
    let (y0, y1) = range(all().map(|q| q.1), p.log_y);
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(86);
    let style = |size| ("sans-serif", size).into_font();
    macro_rules! finish {
        ($chart:expr, $floor:expr, $x_format:expr, $format:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_label_formatter($x_format)
                .y_label_formatter($format)
                .x_desc(p.x_label.as_str())
                .y_desc(p.y_label.as_str())
                .label_style(style(17))
                .axis_desc_style(style(19))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()?;
            let floor = $floor;
            for s in &p.series {
                let color = s.color;
                let points = s.points.iter().map(|&(x, y)| (x, floor(y)));
                let drawn = if let Some(upper) = &s.upper {
                    let outline: Vec<(f64, f64)> = points
                        .chain(upper.iter().rev().map(|&(x, y)| (x, floor(y))))
                        .collect();
                    chart.draw_series(std::iter::once(Polygon::new(outline, color.mix(0.3))))?
                } else if s.dashed {
                    chart.draw_series(DashedLineSeries::new(points, 8, 5, color.stroke_width(2)))?
                } else {
                    chart.draw_series(LineSeries::new(points, color.stroke_width(2)))?
                };
                drawn.label(s.label.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
                });
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK_)
                .label_font(style(16))
                .position(SeriesLabelPosition::UpperRight)
                .draw()?;
        }};
    }
    // Adding 0.0 turns -0 into 0.
    let linear = &|v: &f64| format!("{}", (v * 1e6).round() / 1e6 + 0.0);
    // Label 1, 2 and 5 times powers of ten only: the minor ticks would crowd each other.
    let log = &|v: &f64| {
        let label = format!("{v:.0e}");
        if ["1e", "2e", "5e"].iter().any(|p| label.starts_with(p)) {
            label
        } else {
            String::new()
        }
    };
    let floor = |y: f64| y.max(LOG_FLOOR);
    let x_floor = x0.max(LOG_FLOOR)..x1;
    match (p.log_x, p.log_y) {
        (false, false) => finish!(
            builder.build_cartesian_2d(x0..x1, y0..y1)?,
            |y: f64| y,
            linear,
            linear
        ),
        (false, true) => finish!(
            builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?,
            floor,
            linear,
            log
        ),
        (true, false) => finish!(
            builder.build_cartesian_2d(x_floor.log_scale(), y0..y1)?,
            |y: f64| y,
            log,
            linear
        ),
        (true, true) => finish!(
            builder.build_cartesian_2d(x_floor.log_scale(), (y0..y1).log_scale())?,
            floor,
            log,
            log
        ),
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, figure: &Figure) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let body = root.titled(&figure.title, ("sans-serif", 24).into_font())?;
    let panels = body.split_evenly((figure.panels.len(), 1));
    for (area, p) in panels.iter().zip(&figure.panels) {
        draw_panel(area, p)?;
    }
    root.present()?;
    Ok(())
}

/// Writes `figure` as `<dir>/<name>.svg` and `.png`; returns both paths.
pub fn save(figure: &Figure, dir: &Path) -> Result<[PathBuf; 2]> {
    // Registering twice is harmless; the font is compiled in.
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("the embedded font is invalid"))?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let size = (1000, 360 * figure.panels.len().max(2) as u32);
    let svg = dir.join(format!("{}.svg", figure.name));
    let png = dir.join(format!("{}.png", figure.name));
    draw(SVGBackend::new(&svg, size).into_drawing_area(), figure)
        .with_context(|| format!("{}", svg.display()))?;
    draw(BitMapBackend::new(&png, size).into_drawing_area(), figure)
        .with_context(|| format!("{}", png.display()))?;
    Ok([svg, png])
}

/// A run's ticks from its `ticks.csv`: each row's time and record.
type Row = (f64, TickRecord);

fn read_rows(path: &Path) -> Result<Vec<Row>> {
    let rows = read_csv(path)?;
    if rows.is_empty() {
        bail!("{}: no ticks to plot", path.display());
    }
    Ok(rows)
}

/// The paper's episode figures from a run's rows.
fn episode_figures(rows: &[Row], name: &str) -> Vec<Figure> {
    let series = |f: &dyn Fn(&TickRecord) -> f64| rows.iter().map(|(t, r)| (*t, f(r))).collect();
    let t = "time (s)";
    vec![
        path_figure(rows, name),
        Figure {
            name: "states",
            title: format!("{name}: pose against the reference"),
            panels: vec![
                panel(
                    t,
                    "x (m)",
                    vec![
                        dashed("x_r", BLACK_, series(&|r| r.reference.pose.x)),
                        line("x", BLUE_, series(&|r| r.pose.x)),
                    ],
                ),
                panel(
                    t,
                    "y (m)",
                    vec![
                        dashed("y_r", BLACK_, series(&|r| r.reference.pose.y)),
                        line("y", BLUE_, series(&|r| r.pose.y)),
                    ],
                ),
                panel(
                    t,
                    "theta (rad)",
                    vec![
                        dashed("theta_r", BLACK_, series(&|r| r.reference.pose.theta)),
                        line("theta", BLUE_, series(&|r| r.pose.theta)),
                    ],
                ),
            ],
        },
        Figure {
            name: "wheels",
            title: format!("{name}: wheel velocities"),
            panels: vec![
                panel(
                    t,
                    "v_R (m/s)",
                    vec![
                        line("commanded", BLUE_, series(&|r| r.controller.command.right)),
                        dashed("applied", RED_, series(&|r| r.applied.right)),
                    ],
                ),
                panel(
                    t,
                    "v_L (m/s)",
                    vec![
                        line("commanded", BLUE_, series(&|r| r.controller.command.left)),
                        dashed("applied", RED_, series(&|r| r.applied.left)),
                    ],
                ),
            ],
        },
        Figure {
            name: "errors",
            title: format!("{name}: tracking errors (robot frame)"),
            panels: vec![
                panel(
                    t,
                    "e_x (m)",
                    vec![line("e_x", BLUE_, series(&|r| r.error.x))],
                ),
                panel(
                    t,
                    "e_y (m)",
                    vec![line("e_y", RED_, series(&|r| r.error.y))],
                ),
                panel(
                    t,
                    "e_theta (rad)",
                    vec![line("e_theta", GREEN_, series(&|r| r.error.theta))],
                ),
            ],
        },
        mse_figure(rows, name),
    ]
}

/// The reference path and the robot's in the plane.
fn path_figure(rows: &[Row], name: &str) -> Figure {
    Figure {
        name: "path",
        title: format!("{name}: reference and actual path"),
        panels: vec![panel(
            "x (m)",
            "y (m)",
            vec![
                dashed(
                    "reference",
                    BLACK_,
                    rows.iter()
                        .map(|(_, r)| (r.reference.pose.x, r.reference.pose.y))
                        .collect(),
                ),
                line(
                    "robot",
                    BLUE_,
                    rows.iter().map(|(_, r)| (r.pose.x, r.pose.y)).collect(),
                ),
            ],
        )],
    }
}

/// The running MSE of each axis and of the path against time.
fn mse_figure(rows: &[Row], name: &str) -> Figure {
    let mut sums = [0.0; 3];
    let mut mse: [Vec<(f64, f64)>; 4] = Default::default();
    for (k, (time, r)) in rows.iter().enumerate() {
        for (s, e) in sums.iter_mut().zip(r.error.as_array()) {
            *s += e * e;
        }
        let n = (k + 1) as f64;
        for (axis, curve) in mse.iter_mut().enumerate() {
            let value = if axis == 3 {
                sums.iter().sum::<f64>() / n
            } else {
                sums[axis] / n
            };
            curve.push((*time, value));
        }
    }
    let [mse_x, mse_y, mse_theta, mse_path] = mse;
    Figure {
        name: "mse",
        title: format!("{name}: MSE up to time t"),
        panels: vec![Panel {
            log_y: true,
            ..panel(
                "time (s)",
                "MSE (m^2, rad^2)",
                vec![
                    line("MSE x", BLUE_, mse_x),
                    line("MSE y", RED_, mse_y),
                    line("MSE theta", GREEN_, mse_theta),
                    dashed("MSE path", BLACK_, mse_path),
                ],
            )
        }],
    }
}

#[derive(Deserialize)]
struct HistoryRow {
    generation: f64,
    best: f64,
    mean: f64,
}

fn convergence_figure(path: &Path, name: &str) -> Result<Figure> {
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let rows = reader
        .deserialize()
        .collect::<Result<Vec<HistoryRow>, _>>()
        .with_context(|| format!("{}", path.display()))?;
    Ok(Figure {
        name: "convergence",
        title: format!("{name}: tuner convergence"),
        panels: vec![Panel {
            log_y: true,
            ..panel(
                "generation",
                "objective",
                vec![
                    line(
                        "best so far",
                        BLUE_,
                        rows.iter().map(|r| (r.generation, r.best)).collect(),
                    ),
                    dashed(
                        "population mean",
                        RED_,
                        rows.iter().map(|r| (r.generation, r.mean)).collect(),
                    ),
                ],
            )
        }],
    })
}

/// One IT2 block: the footprint of uncertainty of its input sets and slices of its
/// control surface.
pub fn fis_figures(config: &FisConfig) -> Result<Vec<Figure>> {
    let grid: Vec<f64> = (0..=200).map(|i| -1.0 + i as f64 / 100.0).collect();
    let names = ["NB", "NM", "NS", "Z", "PS", "PM", "PB"];
    let sets = config
        .sets()
        .iter()
        .zip(names)
        .zip(PALETTE)
        .map(|((set, name), color)| {
            let membership: Vec<_> = grid.iter().map(|&x| (x, set.membership(x))).collect();
            band(
                name,
                color,
                membership.iter().map(|(x, m)| (*x, m.lower)).collect(),
                membership.iter().map(|(x, m)| (*x, m.upper)).collect(),
            )
        })
        .collect();
    let mut fis = config.build()?;
    let slices = [-1.0, -0.5, 0.0, 0.5, 1.0]
        .into_iter()
        .zip(PALETTE)
        .map(|(de, color)| {
            let points = grid
                .iter()
                .map(|&e| (e, fis.evaluate(e, de).crisp))
                .collect();
            line(&format!("DE = {de}"), color, points)
        })
        .collect();
    Ok(vec![
        Figure {
            name: "fis-footprint",
            title: "IT2 input sets: footprint of uncertainty".into(),
            panels: vec![panel("E (normalised)", "membership", sets)],
        },
        Figure {
            name: "fis-surface",
            title: format!("IT2 block output, reducer {}", config.reducer.name()),
            panels: vec![panel("E (normalised)", "crisp output", slices)],
        },
    ])
}

/// Writes every figure the directory's files allow into `<dir>/plots`; returns the paths.
/// `title` names the run in the figures (default: the directory's name).
pub fn plot_dir(dir: &Path, title: Option<&str>) -> Result<Vec<PathBuf>> {
    let name = title.map_or_else(
        || {
            dir.file_name()
                .map_or("run".to_string(), |n| n.to_string_lossy().to_string())
        },
        str::to_string,
    );
    let mut figures = Vec::new();
    let ticks = dir.join("ticks.csv");
    if ticks.exists() {
        figures.extend(episode_figures(&read_rows(&ticks)?, &name));
    }
    let history = dir.join("history.csv");
    if history.exists() {
        figures.push(convergence_figure(&history, &name)?);
    }
    if figures.is_empty() {
        bail!(
            "{}: nothing to plot (no ticks.csv from sim or run, no history.csv from tune)",
            dir.display()
        );
    }
    save_all(&figures, &dir.join("plots"))
}

pub fn save_all(figures: &[Figure], dir: &Path) -> Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    for f in figures {
        paths.extend(save(f, dir)?);
    }
    Ok(paths)
}
