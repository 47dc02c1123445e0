//! Box plots of many flights' figures (`quadsim batch`): one panel per case,
//! one box per controller. The box spans the 25th to 75th percentile with the
//! median across it; the whiskers reach the 5th and 95th percentiles (the same
//! p5 and p95 the summary tables give); flights beyond them are dots.

use std::path::Path;

use plotters::prelude::*;

use crate::axes::{draw_title, span, tick};
use crate::plot::{render, Area, DrawResult, FONT, GRID_BOLD, GRID_LIGHT};
use crate::ReportError;

/// One box: a label, a colour, and the values (non-finite ones are left out).
#[derive(Debug, Clone, PartialEq)]
pub struct BoxGroup {
    /// Under the box (a controller's name).
    pub label: String,
    /// Fill colour, RGB.
    pub color: (u8, u8, u8),
    /// The values.
    pub values: Vec<f64>,
}

/// One panel: a title (a case's name) and its boxes.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxPanel {
    /// Over the panel.
    pub title: String,
    /// The boxes, left to right.
    pub groups: Vec<BoxGroup>,
}

/// Linear interpolation between order statistics (Hyndman and Fan's type 7,
/// numpy's default) of sorted `values`, `q` in [0, 1].
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let h = q * (n - 1) as f64;
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
        }
    }
}

/// Writes the panels side by side into the PNG `path`, with a common y axis
/// titled `y_desc` and the figure titled `title`.
pub fn write_box_plot(path: &Path, title: &str, y_desc: &str, panels: &[BoxPanel]) -> Result<(), ReportError> {
    let width = (260 + 90 * panels.iter().map(|p| p.groups.len().max(1)).sum::<usize>()).clamp(700, 2400) as u32;
    render(path, (width, 700), |root| draw(root, title, y_desc, panels))
}

fn draw(root: &Area, title: &str, y_desc: &str, panels: &[BoxPanel]) -> DrawResult<()> {
    draw_title(root, title)?;
    let (w, _) = root.dim_in_pixel();
    let body = root.margin(44, 0, 0, 0);
    let (lo, hi) = span(
        panels
            .iter()
            .flat_map(|p| p.groups.iter().flat_map(|g| g.values.iter().copied())),
        1e-6,
    );
    let count = panels.len().max(1);
    // The first panel also carries the y axis labels.
    let axis_px = 110u32;
    let inner = w.saturating_sub(axis_px);
    let mut breaks = Vec::with_capacity(count);
    for i in 1..count {
        breaks.push((axis_px + inner * i as u32 / count as u32) as i32);
    }
    let areas = body.split_by_breakpoints::<i32, i32, Vec<i32>, [i32; 0]>(breaks, []);
    for (i, (panel, area)) in panels.iter().zip(areas).enumerate() {
        let n = panel.groups.len().max(1);
        let mut chart = ChartBuilder::on(&area)
            .caption(&panel.title, (FONT, 20))
            .margin(8)
            .x_label_area_size(40)
            .y_label_area_size(if i == 0 { axis_px - 10 } else { 0 })
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), lo..hi)?;
        let labels: Vec<String> = panel.groups.iter().map(|g| g.label.clone()).collect();
        let fx = |v: &f64| {
            let k = v.round();
            if (v - k).abs() < 1e-6 && k >= 0.0 {
                labels.get(k as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        let fy = |v: &f64| tick(*v, hi - lo, 8);
        let mut mesh = chart.configure_mesh();
        mesh.label_style((FONT, 15))
            .axis_desc_style((FONT, 18))
            .light_line_style(GRID_LIGHT)
            .bold_line_style(GRID_BOLD)
            .disable_x_mesh()
            .x_labels(2 * n + 1)
            .y_labels(8)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy);
        if i == 0 {
            mesh.y_desc(y_desc);
        }
        mesh.draw()?;
        for (k, group) in panel.groups.iter().enumerate() {
            let mut v: Vec<f64> = group.values.iter().copied().filter(|v| v.is_finite()).collect();
            if v.is_empty() {
                continue;
            }
            v.sort_by(f64::total_cmp);
            let q = |p: f64| quantile_sorted(&v, p);
            let (p5, p25, p50, p75, p95) = (q(0.05), q(0.25), q(0.5), q(0.75), q(0.95));
            let x = k as f64;
            let half = 0.3;
            let color = RGBColor(group.color.0, group.color.1, group.color.2);
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x - half, p25), (x + half, p75)],
                color.mix(0.35).filled(),
            )))?;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x - half, p25), (x + half, p75)],
                color.stroke_width(2),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x - half, p50), (x + half, p50)],
                BLACK.stroke_width(3),
            )))?;
            for (from, to) in [(p25, p5), (p75, p95)] {
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x, from), (x, to)],
                    color.stroke_width(2),
                )))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(x - 0.5 * half, to), (x + 0.5 * half, to)],
                    color.stroke_width(2),
                )))?;
            }
            chart.draw_series(
                v.iter()
                    .filter(|y| **y < p5 || **y > p95)
                    .map(|y| Circle::new((x, *y), 2, color.filled())),
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile_sorted(&v, 0.0), 1.0);
        assert_eq!(quantile_sorted(&v, 0.5), 3.0);
        assert_eq!(quantile_sorted(&v, 1.0), 5.0);
        assert!((quantile_sorted(&v, 0.05) - 1.2).abs() < 1e-12);
        assert!((quantile_sorted(&[0.0, 10.0], 0.95) - 9.5).abs() < 1e-12);
        assert!(quantile_sorted(&[], 0.5).is_nan());
    }
}
