use super::*;

#[test]
fn span_pads_and_keeps_a_minimum_width() {
    assert_eq!(span([1.0, 1.0].into_iter(), 0.2), (0.9, 1.1));
    let (lo, hi) = span([0.0, 10.0, f64::NAN].into_iter(), 0.2);
    assert!((lo + 0.5).abs() < 1e-12 && (hi - 10.5).abs() < 1e-12);
    assert_eq!(span(std::iter::empty(), 2.0), (-1.0, 1.0));
}

#[test]
fn ticks_have_the_decimals_the_step_needs_and_no_negative_zero() {
    assert_eq!(tick(25.0, 60.0, 13), "25");
    assert_eq!(tick(2.0, 4.4, 6), "2");
    assert_eq!(tick(0.2, 1.0, 6), "0.2");
    assert_eq!(tick(0.05, 0.2, 6), "0.05");
    assert_eq!(tick(-0.0001, 1.0, 6), "0.0");
}

#[test]
fn envelope_keeps_the_peaks_and_thins_the_rest() {
    let points: Vec<(f64, f64)> = (0..10_000)
        .map(|k| (k as f64 * 1e-3, if k == 4321 { 5.0 } else { 0.0 }))
        .collect();
    let thinned = envelope(&points, (0.0, 10.0), 100);
    assert!(thinned.len() <= 200);
    assert!(thinned.contains(&(4.321, 5.0)));
    assert!(thinned.windows(2).all(|w| w[0].0 < w[1].0), "time order kept");
}

#[test]
fn thin_path_keeps_the_ends_and_drops_tiny_steps() {
    let path = thin_path((0..=1000).map(|k| [k as f64 * 1e-3, 0.0, 0.0]), 0.1);
    assert_eq!(path.first(), Some(&[0.0, 0.0, 0.0]));
    assert_eq!(path.last(), Some(&[1.0, 0.0, 0.0]));
    assert!(path.len() <= 12, "{}", path.len());
}

#[test]
fn the_vendored_font_registers() {
    assert_eq!(ensure_font(), Ok(()));
}
