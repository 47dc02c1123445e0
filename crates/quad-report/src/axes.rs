//! What the figures of `plot` and `boxplot` share: a figure's centred title,
//! the value range of an axis and its tick labels.

use plotters::prelude::*;

use crate::plot::{Area, DrawResult, FONT};

/// The figure's title, centred across the top of `area`.
pub(crate) fn draw_title(area: &Area, title: &str) -> DrawResult<()> {
    let (w, _) = area.dim_in_pixel();
    let title_style = (FONT, 26).into_font().color(&BLACK);
    let (tw, _) = area.estimate_text_size(title, &title_style)?;
    area.draw(&Text::new(
        title.to_owned(),
        ((w as i32 - tw as i32) / 2, 8),
        title_style,
    ))?;
    Ok(())
}

/// Range of the finite `values`, padded by 5 % and at least `min_span` wide.
pub(crate) fn span(values: impl Iterator<Item = f64>, min_span: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return (-0.5 * min_span, 0.5 * min_span);
    }
    let pad = 0.05 * (hi - lo);
    let (mut lo, mut hi) = (lo - pad, hi + pad);
    if hi - lo < min_span {
        let c = 0.5 * (lo + hi);
        lo = c - 0.5 * min_span;
        hi = c + 0.5 * min_span;
    }
    (lo, hi)
}

/// Tick label with the decimals that a 1-2-5 step for about `labels` ticks over
/// `span` needs.
pub(crate) fn tick(v: f64, span: f64, labels: usize) -> String {
    let raw = (span / labels.max(1) as f64).abs().max(1e-12);
    let magnitude = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * magnitude)
        .find(|s| *s >= raw * (1.0 - 1e-9))
        .unwrap_or(10.0 * magnitude);
    let mut decimals = (-(step.log10() + 1e-9).floor()).clamp(0.0, 6.0) as usize;
    // More if the plotting library chose a finer tick than the estimate.
    while decimals < 6 {
        let unit = 10f64.powi(-(decimals as i32));
        if (v - (v / unit).round() * unit).abs() < 1e-3 * step {
            break;
        }
        decimals += 1;
    }
    let text = format!("{v:.decimals$}");
    // No "-0" or "-0.00".
    if text.starts_with('-') && text[1..].chars().all(|c| c == '0' || c == '.') {
        text[1..].to_owned()
    } else {
        text
    }
}
