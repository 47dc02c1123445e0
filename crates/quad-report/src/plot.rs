//! PNG figures of a run, drawn with plotters' bitmap backend and a vendored font
//! (DejaVu Sans, `assets/fonts/`), so they render the same on any machine with no
//! system fonts installed. The PNG encoding is done here with the `png` crate.
//!
//! - `position.png`: x, y, z against time, reference and controllers overlaid,
//!   disturbance onset marked (the paper's Fig. 3).
//! - `attitude.png`: roll, pitch, yaw against time (the paper's Fig. 4).
//! - `trajectory.png`: top view and 3-D view of the flown path against the reference.
//! - `error.png`: position error norm against time with the recovery band, and the wind.
//! - `inputs.png`: collective thrust and the three body moments against time.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::chart::MeshStyle;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use quad_control::ControllerKind;
use quad_sim::{Sample, Scenario};

use crate::axes::{draw_title, span, tick};
use crate::{Disturbance, FlightRecord, ReportError};

/// The figure files, in the order they are written.
pub const FIGURES: [&str; 5] = [
    "position.png",
    "attitude.png",
    "trajectory.png",
    "error.png",
    "inputs.png",
];

pub(crate) static FONT_BYTES: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
pub(crate) const FONT: &str = "sans-serif";

pub(crate) type DrawResult<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;
pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
/// A path of world positions, m.
type Path3 = Vec<[f64; 3]>;

const REFERENCE_COLOR: RGBColor = RGBColor(0, 0, 0);
const DISTURBANCE_COLOR: RGBColor = RGBColor(120, 120, 120);
pub(crate) const GRID_LIGHT: RGBColor = RGBColor(242, 242, 242);
pub(crate) const GRID_BOLD: RGBColor = RGBColor(218, 218, 218);

/// The colour a controller has on every figure.
pub fn controller_color(kind: ControllerKind) -> RGBColor {
    match kind {
        ControllerKind::Pid => RGBColor(214, 39, 40),
        ControllerKind::Backstepping => RGBColor(31, 119, 180),
        ControllerKind::IntegralBackstepping => RGBColor(44, 160, 44),
        ControllerKind::Se3 => RGBColor(148, 103, 189),
    }
}

fn ensure_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            register_font(FONT, FontStyle::Normal, FONT_BYTES)
                .map_err(|_| "the vendored font assets/fonts/DejaVuSans.ttf does not parse".to_owned())
        })
        .clone()
}

/// How a line is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stroke {
    Solid,
    Dashed,
    /// A filled circle (legend only).
    Marker,
}

/// One series on a panel.
struct Line {
    color: RGBColor,
    stroke: Stroke,
    points: Vec<(f64, f64)>,
}

/// An entry of a figure's legend strip.
struct LegendEntry {
    label: String,
    color: RGBColor,
    stroke: Stroke,
}

/// Writes every figure of [`FIGURES`] into `dir` and returns their paths. The
/// flights are overlaid in the order given; the reference and the wind are drawn
/// from the first (every flight of one scenario has the same). The scenario gives
/// the time axis, the title, the recovery band, the transient and the
/// disturbance marks.
pub fn write_figures(
    dir: &Path,
    scenario: &Scenario,
    flights: &[FlightRecord<'_>],
) -> Result<Vec<PathBuf>, ReportError> {
    let figures = Figures {
        scenario,
        runs: flights,
        disturbance: Disturbance::of(&scenario.wind),
    };
    let mut written = Vec::with_capacity(FIGURES.len());
    for name in FIGURES {
        let path = dir.join(name);
        let result = match name {
            "position.png" => render(&path, (1400, 1050), |a| figures.position(a)),
            "attitude.png" => render(&path, (1400, 1050), |a| figures.attitude(a)),
            "trajectory.png" => render(&path, (1600, 820), |a| figures.trajectory(a)),
            "error.png" => render(&path, (1400, 1400), |a| figures.error(a)),
            _ => render(&path, (1400, 1250), |a| figures.inputs(a)),
        };
        result?;
        written.push(path);
    }
    Ok(written)
}

/// Draws into an RGB buffer and encodes it as PNG at `path`.
pub(crate) fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area) -> DrawResult<()>,
) -> Result<(), ReportError> {
    let plot_err = |message: String| ReportError::Draw {
        path: path.to_owned(),
        message,
    };
    ensure_font().map_err(plot_err)?;
    let mut buffer = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(e.to_string()))?;
        draw(&root).map_err(|e| plot_err(e.to_string()))?;
        root.present().map_err(|e| plot_err(e.to_string()))?;
    }
    let io_err = |error| ReportError::Io {
        path: path.to_owned(),
        error,
    };
    let file = File::create(path).map_err(io_err)?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().map_err(|e| plot_err(e.to_string()))?;
    writer.write_image_data(&buffer).map_err(|e| plot_err(e.to_string()))?;
    writer.finish().map_err(|e| plot_err(e.to_string()))
}

struct Figures<'a> {
    scenario: &'a Scenario,
    runs: &'a [FlightRecord<'a>],
    disturbance: Option<Disturbance>,
}

/// One panel of values against time.
struct Panel<'a> {
    y_desc: &'a str,
    lines: Vec<Line>,
    /// Smallest y span, in the panel's unit (keeps numerical noise from filling a panel).
    min_span: f64,
    /// A horizontal dashed line at this value (the recovery band).
    band: Option<f64>,
    /// The y range is fitted to the samples at or after this time; earlier peaks are clipped.
    range_from_s: f64,
    /// Whether to write "time (s)" under this panel (the bottom one of a stack).
    time_desc: bool,
    /// The values cannot be negative (a norm): the range starts just below zero.
    nonnegative: bool,
}

impl<'a> Panel<'a> {
    fn new(y_desc: &'a str, lines: Vec<Line>, min_span: f64) -> Self {
        Self {
            y_desc,
            lines,
            min_span,
            band: None,
            range_from_s: f64::NEG_INFINITY,
            time_desc: false,
            nonnegative: false,
        }
    }
}

/// Splits `area` into rows whose heights are proportional to `weights`.
fn rows<'a>(area: &Area<'a>, weights: &[u32]) -> Vec<Area<'a>> {
    let total: u32 = weights.iter().sum::<u32>().max(1);
    let height = area.dim_in_pixel().1;
    let mut breaks = Vec::with_capacity(weights.len());
    let mut acc = 0;
    for w in &weights[..weights.len().saturating_sub(1)] {
        acc += w;
        breaks.push((height * acc / total) as i32);
    }
    area.split_by_breakpoints::<i32, i32, [i32; 0], Vec<i32>>([], breaks)
}

impl Figures<'_> {
    fn time_range(&self) -> (f64, f64) {
        (0.0, self.scenario.duration_s)
    }

    fn title(&self, what: &str) -> String {
        format!("{what}: scenario `{}`", self.scenario.name)
    }

    /// Reference line from the first run (every run of one scenario has the same).
    fn reference_line(&self, axis: usize) -> Option<Line> {
        let run = self.runs.first()?;
        Some(Line {
            color: REFERENCE_COLOR,
            stroke: Stroke::Dashed,
            points: run
                .samples
                .iter()
                .map(|s| (s.t_s, s.reference_position_m[axis]))
                .collect(),
        })
    }

    fn controller_lines(&self, value: impl Fn(&Sample) -> f64) -> Vec<Line> {
        self.runs
            .iter()
            .map(|run| Line {
                color: controller_color(run.kind),
                stroke: Stroke::Solid,
                points: run.samples.iter().map(|s| (s.t_s, value(s))).collect(),
            })
            .collect()
    }

    fn legend(&self, with_reference: bool) -> Vec<LegendEntry> {
        let mut entries = Vec::new();
        if with_reference {
            entries.push(LegendEntry {
                label: "reference".into(),
                color: REFERENCE_COLOR,
                stroke: Stroke::Dashed,
            });
        }
        for run in self.runs {
            let mut label = run.kind.to_string();
            if run.metrics.diverged {
                label.push_str(" (diverged)");
            }
            entries.push(LegendEntry {
                label,
                color: controller_color(run.kind),
                stroke: Stroke::Solid,
            });
        }
        if let Some(d) = &self.disturbance {
            entries.push(LegendEntry {
                label: d.label.clone(),
                color: DISTURBANCE_COLOR,
                stroke: Stroke::Dashed,
            });
        }
        entries
    }

    fn panel(&self, area: &Area, panel: &Panel) -> DrawResult<()> {
        time_panel(area, panel, self.time_range(), self.disturbance.as_ref())
    }

    fn position(&self, root: &Area) -> DrawResult<()> {
        let (head, body) = root.split_vertically(80);
        header(&head, &self.title("Position against time"), &[self.legend(true)], None)?;
        let areas = rows(&body, &[1, 1, 1]);
        for (axis, name) in ["x, east (m)", "y, north (m)", "z, up (m)"].iter().enumerate() {
            let mut lines = self.controller_lines(|s| s.position_m[axis]);
            // The reference goes on top, thin, so it stays visible where the lines overlap.
            lines.extend(self.reference_line(axis));
            let mut panel = Panel::new(name, lines, 0.2);
            panel.time_desc = axis == 2;
            self.panel(&areas[axis], &panel)?;
        }
        Ok(())
    }

    fn attitude(&self, root: &Area) -> DrawResult<()> {
        let (head, body) = root.split_vertically(80);
        header(&head, &self.title("Attitude against time"), &[self.legend(false)], None)?;
        let areas = rows(&body, &[1, 1, 1]);
        for (axis, name) in ["roll (deg)", "pitch (deg)", "yaw (deg)"].iter().enumerate() {
            let mut panel = Panel::new(name, self.controller_lines(|s| s.attitude_rad[axis].to_degrees()), 1.0);
            panel.time_desc = axis == 2;
            self.panel(&areas[axis], &panel)?;
        }
        Ok(())
    }

    fn error(&self, root: &Area) -> DrawResult<()> {
        let band = self.scenario.metrics.recovery_band_m;
        let mut legend = self.legend(false);
        legend.push(LegendEntry {
            label: format!("recovery band {band} m"),
            color: REFERENCE_COLOR,
            stroke: Stroke::Dashed,
        });
        let wind_colors = [RGBColor(90, 40, 140), RGBColor(230, 140, 20), RGBColor(20, 150, 160)];
        let wind_labels = ["wind x, east", "wind y, north", "wind z, up"];
        let wind_legend: Vec<LegendEntry> = wind_labels
            .iter()
            .zip(wind_colors)
            .map(|(label, color)| LegendEntry {
                label: format!("{label} (bottom panel)"),
                color,
                stroke: Stroke::Solid,
            })
            .collect();
        let (head, body) = root.split_vertically(110);
        header(
            &head,
            &self.title("Position error against time"),
            &[legend, wind_legend],
            None,
        )?;
        let areas = rows(&body, &[34, 16, 16, 16, 18]);
        let mut norm = Panel::new(
            "|reference - position| (m)",
            self.controller_lines(|s| s.error_m),
            2.0 * band,
        );
        norm.band = Some(band);
        norm.nonnegative = true;
        self.panel(&areas[0], &norm)?;
        for (axis, name) in ["error x (m)", "error y (m)", "error z (m)"].iter().enumerate() {
            let lines = self.controller_lines(|s| s.reference_position_m[axis] - s.position_m[axis]);
            self.panel(&areas[axis + 1], &Panel::new(name, lines, 0.05))?;
        }
        let wind: Vec<Line> = match self.runs.first() {
            Some(run) => (0..3)
                .map(|axis| Line {
                    color: wind_colors[axis],
                    stroke: Stroke::Solid,
                    points: run.samples.iter().map(|s| (s.t_s, s.wind_mps[axis])).collect(),
                })
                .collect(),
            None => Vec::new(),
        };
        let mut wind_panel = Panel::new("wind (m/s)", wind, 1.0);
        wind_panel.time_desc = true;
        self.panel(&areas[4], &wind_panel)
    }

    fn inputs(&self, root: &Area) -> DrawResult<()> {
        let from = self.scenario.metrics.transient_s.min(0.5 * self.scenario.duration_s);
        let (head, body) = root.split_vertically(110);
        header(
            &head,
            &self.title("Control inputs (after allocation) against time"),
            &[self.legend(false)],
            Some(&format!(
                "y ranges fitted to t >= {from} s (after the initial transient, as the metrics are); \
                 earlier peaks are clipped"
            )),
        )?;
        let areas = rows(&body, &[1, 1, 1, 1]);
        let mut thrust = Panel::new("thrust u1 (N)", self.controller_lines(|s| s.thrust_n), 0.5);
        thrust.range_from_s = from;
        self.panel(&areas[0], &thrust)?;
        for (axis, name) in ["roll moment u2 (N m)", "pitch moment u3 (N m)", "yaw moment u4 (N m)"]
            .iter()
            .enumerate()
        {
            let mut panel = Panel::new(name, self.controller_lines(|s| s.moment_nm[axis]), 0.002);
            panel.range_from_s = from;
            panel.time_desc = axis == 2;
            self.panel(&areas[axis + 1], &panel)?;
        }
        Ok(())
    }

    fn trajectory(&self, root: &Area) -> DrawResult<()> {
        let (head, body) = root.split_vertically(80);
        let mut legend = self.legend(true);
        if let Some(d) = &self.disturbance {
            // The onset entry of the time plots becomes a marker here.
            legend.pop();
            legend.push(LegendEntry {
                label: format!("position at onset ({})", d.label),
                color: DISTURBANCE_COLOR,
                stroke: Stroke::Marker,
            });
        }
        header(&head, &self.title("Trajectory against the reference"), &[legend], None)?;
        let (left, right) = body.split_horizontally(body.dim_in_pixel().0 / 2);
        self.top_view(&left)?;
        self.view_3d(&right)
    }

    fn all_points(&self) -> impl Iterator<Item = [f64; 3]> + '_ {
        self.runs
            .iter()
            .flat_map(|r| r.samples.iter().flat_map(|s| [s.position_m, s.reference_position_m]))
    }

    /// Reference path and each controller's path, thinned for drawing.
    fn paths(&self, min_step_m: f64) -> (Path3, Vec<(ControllerKind, Path3)>) {
        let reference = self
            .runs
            .first()
            .map(|r| thin_path(r.samples.iter().map(|s| s.reference_position_m), min_step_m))
            .unwrap_or_default();
        let flown = self
            .runs
            .iter()
            .map(|r| (r.kind, thin_path(r.samples.iter().map(|s| s.position_m), min_step_m)))
            .collect();
        (reference, flown)
    }

    fn top_view(&self, area: &Area) -> DrawResult<()> {
        let xs = span(self.all_points().map(|p| p[0]), 0.5);
        let ys = span(self.all_points().map(|p| p[1]), 0.5);
        let (w, h) = area.dim_in_pixel();
        // Equal scale on both axes: widen the narrower range to the plot's aspect.
        let (label_x, label_y, margin) = (55.0, 80.0, 20.0);
        let px_w = (f64::from(w) - label_y - 2.0 * margin).max(1.0);
        let px_h = (f64::from(h) - label_x - 2.0 * margin - 30.0).max(1.0);
        let scale = ((xs.1 - xs.0) / px_w).max((ys.1 - ys.0) / px_h);
        let widen = |r: (f64, f64), px: f64| {
            let c = 0.5 * (r.0 + r.1);
            (c - 0.5 * scale * px, c + 0.5 * scale * px)
        };
        let (xs, ys) = (widen(xs, px_w), widen(ys, px_h));
        let mut chart = ChartBuilder::on(area)
            .margin(20)
            .caption("top view", (FONT, 20))
            .x_label_area_size(55)
            .y_label_area_size(80)
            .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)?;
        let fx = |v: &f64| tick(*v, xs.1 - xs.0, 10);
        let fy = |v: &f64| tick(*v, ys.1 - ys.0, 10);
        let mut mesh = chart.configure_mesh();
        house_mesh(&mut mesh, (10, 10), &fx, &fy)
            .x_desc("x, east (m)")
            .y_desc("y, north (m)")
            .draw()?;
        let (reference, flown) = self.paths(2.0 * scale);
        for (kind, path) in &flown {
            let points: Vec<(f64, f64)> = path.iter().map(|p| (p[0], p[1])).collect();
            chart.draw_series(segments(&points, controller_color(*kind).stroke_width(2)))?;
        }
        chart.draw_series(DashedLineSeries::new(
            reference.iter().map(|p| (p[0], p[1])),
            10,
            6,
            REFERENCE_COLOR.stroke_width(1),
        ))?;
        // The reference's start (for a hover or a set-point, all there is of it) and end.
        for p in [reference.first(), reference.last()].into_iter().flatten() {
            chart.draw_series(std::iter::once(Cross::new(
                (p[0], p[1]),
                7,
                REFERENCE_COLOR.stroke_width(2),
            )))?;
        }
        // Where each controller was when the disturbance started.
        if let Some(d) = &self.disturbance {
            for run in self.runs {
                if let Some(s) = run.samples.iter().find(|s| s.t_s >= d.onset_s) {
                    let at = (s.position_m[0], s.position_m[1]);
                    chart.draw_series([
                        Circle::new(at, 7, controller_color(run.kind).filled()),
                        Circle::new(at, 7, BLACK.stroke_width(1)),
                    ])?;
                }
            }
        }
        Ok(())
    }

    fn view_3d(&self, area: &Area) -> DrawResult<()> {
        let xs = span(self.all_points().map(|p| p[0]), 0.5);
        let ys = span(self.all_points().map(|p| p[1]), 0.5);
        let zs = span(self.all_points().map(|p| p[2]), 0.5);
        // plotters' 3-D y axis is vertical: (x, z, y) -> (east, up, north).
        let mut chart = ChartBuilder::on(area)
            .margin(30)
            .caption("3-D view", (FONT, 20))
            .build_cartesian_3d(xs.0..xs.1, zs.0..zs.1, ys.0..ys.1)?;
        chart.with_projection(|mut p| {
            p.yaw = 0.65;
            p.pitch = 0.35;
            p.scale = 0.8;
            p.into_matrix()
        });
        let fx = |v: &f64| tick(*v, xs.1 - xs.0, 6);
        let fy = |v: &f64| tick(*v, zs.1 - zs.0, 6);
        let fz = |v: &f64| tick(*v, ys.1 - ys.0, 6);
        chart
            .configure_axes()
            .label_style((FONT, 14))
            .light_grid_style(GRID_LIGHT)
            .bold_grid_style(GRID_BOLD)
            .max_light_lines(1)
            .x_labels(6)
            .y_labels(6)
            .z_labels(6)
            .x_formatter(&fx)
            .y_formatter(&fy)
            .z_formatter(&fz)
            .draw()?;
        let diagonal = ((xs.1 - xs.0).powi(2) + (ys.1 - ys.0).powi(2) + (zs.1 - zs.0).powi(2)).sqrt();
        let (reference, flown) = self.paths(diagonal / 600.0);
        for (kind, path) in &flown {
            let points: Vec<(f64, f64, f64)> = path.iter().map(|p| (p[0], p[2], p[1])).collect();
            chart.draw_series(segments(&points, controller_color(*kind).stroke_width(2)))?;
        }
        chart.draw_series(DashedLineSeries::new(
            reference.iter().map(|p| (p[0], p[2], p[1])),
            10,
            6,
            REFERENCE_COLOR.stroke_width(1),
        ))?;
        // Axis names beside the tick labels: the x ticks run along the north-most
        // edge, the y (north) ticks along the east-most edge.
        let style = (FONT, 18).into_font().color(&BLACK);
        let mid = |r: (f64, f64)| 0.5 * (r.0 + r.1);
        chart.draw_series([
            Text::new(
                "x, east (m)",
                (mid(xs), zs.0, ys.1 + 0.35 * (ys.1 - ys.0)),
                style.clone(),
            ),
            Text::new("z, up (m)", (xs.0, zs.1 + 0.08 * (zs.1 - zs.0), ys.1), style.clone()),
            Text::new("y, north (m)", (xs.1 + 0.3 * (xs.1 - xs.0), zs.0, mid(ys)), style),
        ])?;
        Ok(())
    }
}

/// Title, legend rows and an optional note across the top of a figure.
fn header(area: &Area, title: &str, legend_rows: &[Vec<LegendEntry>], note: Option<&str>) -> DrawResult<()> {
    draw_title(area, title)?;
    let (w, _) = area.dim_in_pixel();
    let font = (FONT, 18).into_font().color(&BLACK);
    let mut y = 52;
    for entries in legend_rows {
        // Centre the row: measure first, then draw.
        let mut widths = Vec::with_capacity(entries.len());
        for e in entries {
            widths.push(area.estimate_text_size(&e.label, &font)?.0 as i32 + 46);
        }
        let gap = 28;
        let total: i32 = widths.iter().sum::<i32>() + gap * (entries.len() as i32 - 1).max(0);
        let mut x = ((w as i32 - total) / 2).max(10);
        for (e, width) in entries.iter().zip(widths) {
            legend_item(area, x, y, &e.label, e.color, e.stroke)?;
            x += width + gap;
        }
        y += 28;
    }
    if let Some(note) = note {
        let style = (FONT, 16).into_font().color(&DISTURBANCE_COLOR);
        let (nw, _) = area.estimate_text_size(note, &style)?;
        area.draw(&Text::new(note.to_owned(), ((w as i32 - nw as i32) / 2, y - 8), style))?;
    }
    Ok(())
}

/// A line sample and its label at (`x`, `y`) (the line's vertical centre).
fn legend_item(area: &Area, x: i32, y: i32, label: &str, color: RGBColor, stroke: Stroke) -> DrawResult<()> {
    let style = color.stroke_width(3);
    match stroke {
        Stroke::Solid => area.draw(&PathElement::new(vec![(x, y), (x + 36, y)], style))?,
        Stroke::Dashed => {
            for k in 0..3 {
                let x0 = x + 14 * k;
                area.draw(&PathElement::new(vec![(x0, y), (x0 + 8, y)], style))?;
            }
        }
        Stroke::Marker => {
            area.draw(&Circle::new((x + 18, y), 7, color.filled()))?;
            area.draw(&Circle::new((x + 18, y), 7, BLACK.stroke_width(1)))?;
        }
    }
    let font = (FONT, 18).into_font().color(&BLACK);
    let (_, th) = area.estimate_text_size(label, &font)?;
    area.draw(&Text::new(label.to_owned(), (x + 46, y - th as i32 / 2 - 2), font))?;
    Ok(())
}

/// Gives a chart's mesh the style of every line chart here: the fonts, the two
/// grid greys, at most four light lines between bold ones, and `x_labels` by
/// `y_labels` ticks written by `fx` and `fy`.
fn house_mesh<'m, 'a, 'b, DB: DrawingBackend>(
    mesh: &'m mut MeshStyle<'a, 'b, RangedCoordf64, RangedCoordf64, DB>,
    (x_labels, y_labels): (usize, usize),
    fx: &'b dyn Fn(&f64) -> String,
    fy: &'b dyn Fn(&f64) -> String,
) -> &'m mut MeshStyle<'a, 'b, RangedCoordf64, RangedCoordf64, DB> {
    mesh.label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(GRID_LIGHT)
        .bold_line_style(GRID_BOLD)
        .max_light_lines(4)
        .x_labels(x_labels)
        .y_labels(y_labels)
        .x_label_formatter(fx)
        .y_label_formatter(fy)
}

/// Draws one [`Panel`], with the disturbance onset (and a gust's extent) marked.
fn time_panel(area: &Area, panel: &Panel, t: (f64, f64), disturbance: Option<&Disturbance>) -> DrawResult<()> {
    let mut values: Vec<f64> = panel
        .lines
        .iter()
        .flat_map(|l| l.points.iter().filter(|p| p.0 >= panel.range_from_s).map(|p| p.1))
        .collect();
    if let Some(b) = panel.band {
        values.push(b);
        values.push(0.0);
    }
    let (mut lo, mut hi) = span(values.into_iter(), panel.min_span);
    if panel.nonnegative && lo < 0.0 {
        let floor = -0.03 * (hi - lo);
        hi += floor - lo;
        lo = floor;
    }
    let mut chart = ChartBuilder::on(area)
        .margin_left(12)
        .margin_right(30)
        .margin_top(10)
        .margin_bottom(if panel.time_desc { 6 } else { 2 })
        .x_label_area_size(if panel.time_desc { 50 } else { 28 })
        .y_label_area_size(95)
        .build_cartesian_2d(t.0..t.1, lo..hi)?;
    let fx = |v: &f64| tick(*v, t.1 - t.0, 13);
    let fy = |v: &f64| tick(*v, hi - lo, 6);
    let mut mesh = chart.configure_mesh();
    house_mesh(&mut mesh, (13, 6), &fx, &fy).y_desc(panel.y_desc);
    if panel.time_desc {
        mesh.x_desc("time (s)");
    }
    mesh.draw()?;
    if let Some(d) = disturbance {
        if let Some(end) = d.end_s {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(d.onset_s, lo), (end.min(t.1), hi)],
                DISTURBANCE_COLOR.mix(0.15).filled(),
            )))?;
        }
        if d.onset_s > t.0 {
            chart.draw_series(DashedLineSeries::new(
                [(d.onset_s, lo), (d.onset_s, hi)],
                10,
                6,
                DISTURBANCE_COLOR.stroke_width(2),
            ))?;
        }
    }
    if let Some(b) = panel.band {
        chart.draw_series(DashedLineSeries::new(
            [(t.0, b), (t.1, b)],
            6,
            6,
            REFERENCE_COLOR.stroke_width(1),
        ))?;
    }
    let buckets = area.dim_in_pixel().0 as usize;
    for line in &panel.lines {
        let points = envelope(&line.points, t, buckets);
        match line.stroke {
            Stroke::Dashed => {
                chart.draw_series(DashedLineSeries::new(points, 10, 6, line.color.stroke_width(1)))?;
            }
            Stroke::Solid | Stroke::Marker => {
                chart.draw_series(segments(&points, line.color.stroke_width(2)))?;
            }
        }
    }
    Ok(())
}

/// A polyline as separate two-point paths. plotters fills a line wider than one
/// pixel as one polygon, and where such a polygon overlaps itself (a path that
/// comes back over itself, like a second lap of a circle or a jittery signal) the
/// fill leaves holes; single segments never overlap themselves.
fn segments<C: Copy + PartialEq>(points: &[C], style: ShapeStyle) -> impl Iterator<Item = PathElement<C>> + '_ {
    points
        .windows(2)
        .filter(|w| w[0] != w[1])
        .map(move |w| PathElement::new(vec![w[0], w[1]], style))
}

/// At most two points per time bucket (the bucket's lowest and highest, in time
/// order), so a line keeps its peaks but has no sub-pixel segments to draw.
fn envelope(points: &[(f64, f64)], t: (f64, f64), buckets: usize) -> Vec<(f64, f64)> {
    if points.len() <= 2 * buckets || buckets == 0 {
        return points.to_vec();
    }
    let width = (t.1 - t.0) / buckets as f64;
    let bucket = |p: &(f64, f64)| ((p.0 - t.0) / width).floor() as i64;
    let mut out = Vec::with_capacity(2 * buckets + 2);
    let mut i = 0;
    while i < points.len() {
        let b = bucket(&points[i]);
        let (mut lo, mut hi, mut j) = (i, i, i);
        while j < points.len() && bucket(&points[j]) == b {
            if points[j].1 < points[lo].1 {
                lo = j;
            }
            if points[j].1 > points[hi].1 {
                hi = j;
            }
            j += 1;
        }
        out.push(points[lo.min(hi)]);
        if lo != hi {
            out.push(points[lo.max(hi)]);
        }
        i = j;
    }
    out
}

/// Keeps a point when it is at least `min_step` from the last one kept (and always
/// the last point), so thick lines have no sub-pixel segments.
fn thin_path(points: impl Iterator<Item = [f64; 3]>, min_step: f64) -> Vec<[f64; 3]> {
    let mut out: Vec<[f64; 3]> = Vec::new();
    let mut last_skipped = None;
    for p in points {
        match out.last() {
            Some(q) if ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt() < min_step => {
                last_skipped = Some(p);
            }
            _ => {
                out.push(p);
                last_skipped = None;
            }
        }
    }
    out.extend(last_skipped);
    out
}

#[cfg(test)]
mod tests;
