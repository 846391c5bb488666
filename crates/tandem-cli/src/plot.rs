//! The error-against-time plot of `tandem converge`: SVG through `plotters`.

use std::path::Path;

use anyhow::{anyhow, Result};
use plotters::prelude::*;

/// One configuration's curve: per step (seconds, samples per pixel, relative MSE).
pub struct Curve {
    /// The legend's text.
    pub label: String,
    /// The measured steps.
    pub points: Vec<(f64, f64, f64)>,
}

/// Colours told apart also by readers with a colour-vision deficiency (Okabe and Ito), then
/// plotters' palette.
fn colour(i: usize) -> RGBAColor {
    const OKABE_ITO: [(u8, u8, u8); 7] = [
        (0, 114, 178),
        (213, 94, 0),
        (0, 158, 115),
        (204, 121, 167),
        (86, 180, 233),
        (230, 159, 0),
        (0, 0, 0),
    ];
    match OKABE_ITO.get(i) {
        Some(&(r, g, b)) => RGBColor(r, g, b).to_rgba(),
        None => Palette99::pick(i).to_rgba(),
    }
}

/// A log axis's tick: `0.05`, `2`, `300`, `1e5`.
fn tick(v: f64) -> String {
    if !(1e-3..1e5).contains(&v) {
        return format!("{v:.0e}");
    }
    let digits = (2 - v.log10().floor() as i32).clamp(0, 4) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The range of positive values of `v`, widened a little on a log scale; `(1e-3, 1)` if none.
fn log_range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| *x > 0.0 && x.is_finite())
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
    if !(lo.is_finite() && hi > 0.0) {
        return (1e-3, 1.0);
    }
    let (lo, hi) = if lo == hi {
        (lo / 2.0, hi * 2.0)
    } else {
        (lo, hi)
    };
    (lo / 1.3, hi * 1.3)
}

/// Writes two log–log panels to `path`: relative MSE against seconds and against samples per
/// pixel, one line per curve, with a dashed 1/t (1/N) line for reference through the first
/// curve's first point, the targets as dotted lines, and the reference's noise in grey.
pub fn error_plot(
    path: &Path,
    curves: &[Curve],
    targets: &[f64],
    noise: Option<f64>,
    seconds: &str,
) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| anyhow!("creating {}: {e}", dir.display()))?;
    }
    let fail = |e: &dyn std::fmt::Display| anyhow!("plotting to {}: {e}", path.display());
    let root = SVGBackend::new(path, (1280, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let panels = root.split_evenly((1, 2));
    let errors = curves.iter().flat_map(|c| c.points.iter().map(|p| p.2));
    let extra = targets.iter().copied().chain(noise.filter(|n| *n > 0.0));
    let (y0, y1) = log_range(errors.chain(extra));
    for (panel, axis) in panels.iter().zip([0usize, 1]) {
        let pick = |p: &(f64, f64, f64)| if axis == 0 { p.0 } else { p.1 };
        let (x0, x1) = log_range(curves.iter().flat_map(|c| c.points.iter().map(pick)));
        let (caption, x_desc) = if axis == 0 {
            ("relative MSE against time", seconds)
        } else {
            ("relative MSE against samples", "samples per pixel")
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(caption, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(44)
            .y_label_area_size(72)
            .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
            .map_err(|e| fail(&e))?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("relative MSE")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .x_label_formatter(&|v| tick(*v))
            .draw()
            .map_err(|e| fail(&e))?;
        for (i, c) in curves.iter().enumerate() {
            let color = colour(i);
            let pts: Vec<(f64, f64)> = c
                .points
                .iter()
                .filter(|p| pick(p) > 0.0 && p.2 > 0.0)
                .map(|p| (pick(p), p.2))
                .collect();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
                .map_err(|e| fail(&e))?
                .label(c.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                .map_err(|e| fail(&e))?;
        }
        // Error that falls as 1/t through the first curve's first point.
        if let Some(&p) = curves.first().and_then(|c| c.points.first()) {
            let (x, y) = (pick(&p), p.2);
            if x > 0.0 && y > 0.0 {
                let line = [(x0, y * x / x0), (x1, y * x / x1)];
                chart
                    .draw_series(DashedLineSeries::new(
                        line,
                        6,
                        6,
                        BLACK.mix(0.5).stroke_width(1),
                    ))
                    .map_err(|e| fail(&e))?
                    .label(if axis == 0 { "1/t" } else { "1/N" })
                    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.5)));
            }
        }
        for &t in targets {
            chart
                .draw_series(DashedLineSeries::new(
                    [(x0, t), (x1, t)],
                    2,
                    4,
                    BLACK.mix(0.35).stroke_width(1),
                ))
                .map_err(|e| fail(&e))?;
        }
        if let Some(n) = noise.filter(|n| *n > 0.0) {
            chart
                .draw_series(LineSeries::new(
                    [(x0, n), (x1, n)],
                    RGBColor(160, 160, 160).stroke_width(3),
                ))
                .map_err(|e| fail(&e))?
                .label("reference noise")
                .legend(|(x, y)| {
                    PathElement::new(
                        vec![(x, y), (x + 20, y)],
                        RGBColor(160, 160, 160).stroke_width(3),
                    )
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .draw()
            .map_err(|e| fail(&e))?;
    }
    root.present().map_err(|e| fail(&e))?;
    Ok(())
}
