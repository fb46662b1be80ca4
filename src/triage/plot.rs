//! The report's plots as SVG (plotters): error by horizon, bars by group, heat maps (error
//! by maneuver, the maneuver confusion matrices) and the reliability of the uncertainty.

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// A plot that could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("plot {name}: {message}")]
pub struct PlotError {
    /// The plot.
    pub name: String,
    /// What plotters said.
    pub message: String,
}

fn plot_error(name: &str) -> impl Fn(String) -> PlotError + '_ {
    move |message| PlotError {
        name: name.to_string(),
        message,
    }
}

/// The colour of series `k` (the style's series colours, in order).
fn series_color(k: usize) -> RGBColor {
    let [r, g, b] = crate::style::SERIES_COLORS[k % crate::style::SERIES_COLORS.len()];
    RGBColor(r, g, b)
}

fn draw<F>(name: &str, size: (u32, u32), body: F) -> Result<String, PlotError>
where
    F: FnOnce(&DrawingArea<SVGBackend, Shift>) -> Result<(), String>,
{
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| plot_error(name)(e.to_string()))?;
        body(&root).map_err(plot_error(name))?;
        root.present()
            .map_err(|e| plot_error(name)(e.to_string()))?;
    }
    Ok(svg)
}

/// A chart with two real axes.
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws named polylines with a dot of `dot` px at each point, in the series colours, and
/// the legend (upper left).
fn draw_lines<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    lines: &[(&str, Vec<(f64, f64)>)],
    dot: i32,
) -> Result<(), String> {
    for (k, (name, points)) in lines.iter().enumerate() {
        let color = series_color(k);
        chart
            .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(points.iter().map(|p| Circle::new(*p, dot, color.filled())))
            .map_err(|e| e.to_string())?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

/// Lines of RMSE (m) at 1..4 s, one per named series.
pub fn horizons(title: &str, series: &[(String, [f64; 4])]) -> Result<String, PlotError> {
    let top = series
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max)
        * 1.1;
    draw(title, (640, 400), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.8f64..4.2f64, 0.0f64..top)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_labels(4)
            .x_label_formatter(&|x| format!("{x:.0} s"))
            .x_desc("horizon")
            .y_desc("RMSE (m)")
            .draw()
            .map_err(|e| e.to_string())?;
        let lines: Vec<(&str, Vec<(f64, f64)>)> = series
            .iter()
            .map(|(name, values)| {
                let points = values
                    .iter()
                    .enumerate()
                    .filter(|(_, v)| v.is_finite())
                    .map(|(h, v)| ((h + 1) as f64, *v))
                    .collect();
                (name.as_str(), points)
            })
            .collect();
        draw_lines(&mut chart, &lines, 4)
    })
}

/// A reliability diagram: the observed share of truths at or below each expected coverage
/// level, one line per named series, against the diagonal of calibrated uncertainty.
pub fn reliability(
    title: &str,
    levels: &[f64],
    series: &[(String, Vec<f64>)],
) -> Result<String, PlotError> {
    draw(title, (520, 480), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0f64..1.0f64, 0.0f64..1.0f64)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_labels(6)
            .y_labels(6)
            .x_desc("expected coverage (Gaussian)")
            .y_desc("observed share of truths")
            .draw()
            .map_err(|e| e.to_string())?;
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (1.0, 1.0)],
                grey.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?
            .label("calibrated")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
        let lines: Vec<(&str, Vec<(f64, f64)>)> = series
            .iter()
            .map(|(name, observed)| {
                let points = levels
                    .iter()
                    .zip(observed)
                    .filter(|(_, v)| v.is_finite())
                    .map(|(l, v)| (*l, *v))
                    .collect();
                (name.as_str(), points)
            })
            .collect();
        draw_lines(&mut chart, &lines, 3)
    })
}

/// Grouped bars: one group per label, one bar per series (values in m; NaN leaves a gap).
pub fn bars(
    title: &str,
    y_desc: &str,
    labels: &[String],
    series: &[(String, Vec<f64>)],
) -> Result<String, PlotError> {
    let top = series
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max)
        * 1.3;
    let n = labels.len().max(1);
    let width = (160 + 44 * n as u32).clamp(640, 1400);
    draw(title, (width, 420), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(70)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0f64..n as f64, 0.0f64..top)
            .map_err(|e| e.to_string())?;
        let labels_owned = labels.to_vec();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc(y_desc)
            .draw()
            .map_err(|e| e.to_string())?;
        let k = series.len().max(1) as f64;
        for (s, (name, values)) in series.iter().enumerate() {
            let color = series_color(s);
            let rects = values
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .map(|(i, v)| {
                    let x0 = i as f64 + 0.1 + 0.8 * s as f64 / k;
                    Rectangle::new([(x0, 0.0), (x0 + 0.8 / k, *v)], color.filled())
                });
            chart
                .draw_series(rects)
                .map_err(|e| e.to_string())?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 14, y + 5)], color.filled())
                });
        }
        let style = TextStyle::from(("sans-serif", 13).into_font())
            .transform(FontTransform::Rotate270)
            .color(&BLACK);
        for (i, label) in labels_owned.iter().enumerate() {
            let (x, _) = chart.backend_coord(&(i as f64 + 0.5, 0.0));
            let (_, y) = chart.backend_coord(&(0.0, 0.0));
            root.draw(&Text::new(label.clone(), (x - 6, y + 64), style.clone()))
                .map_err(|e| e.to_string())?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())
    })
}

/// A heat map of `values[row][column]` with each cell's text written in it; colour by
/// `shade[row][column]` in 0..=1 (NaN: empty cell).
pub fn heatmap(
    title: &str,
    (x_desc, y_desc): (&str, &str),
    (columns, rows): (&[String], &[String]),
    text: &[Vec<String>],
    shade: &[Vec<f64>],
) -> Result<String, PlotError> {
    let (nc, nr) = (columns.len().max(1), rows.len().max(1));
    let cell = 62u32;
    let size = (170 + cell * nc as u32, 110 + cell * nr as u32);
    draw(title, size, |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(110)
            .build_cartesian_2d(0.0f64..nc as f64, 0.0f64..nr as f64)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(0)
            .y_labels(0)
            .x_desc(x_desc)
            .y_desc(y_desc)
            .draw()
            .map_err(|e| e.to_string())?;
        for (r, row) in shade.iter().enumerate() {
            for (c, &v) in row.iter().enumerate() {
                // Row 0 at the top.
                let y0 = (nr - 1 - r) as f64;
                let color = if v.is_finite() {
                    let t = v.clamp(0.0, 1.0);
                    RGBColor(255, (245.0 - 190.0 * t) as u8, (235.0 - 215.0 * t) as u8)
                } else {
                    RGBColor(245, 245, 245)
                };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(c as f64, y0), (c as f64 + 1.0, y0 + 1.0)],
                        color.filled(),
                    )))
                    .map_err(|e| e.to_string())?;
                if let Some(label) = text.get(r).and_then(|t| t.get(c)) {
                    let (x, y) = chart.backend_coord(&(c as f64 + 0.5, y0 + 0.5));
                    root.draw(&Text::new(
                        label.clone(),
                        (x - 4 * label.len() as i32, y - 7),
                        ("sans-serif", 14).into_font().color(&BLACK),
                    ))
                    .map_err(|e| e.to_string())?;
                }
            }
        }
        for (c, name) in columns.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(c as f64 + 0.5, 0.0));
            root.draw(&Text::new(
                name.clone(),
                (x - 4 * name.len() as i32, y + 6),
                ("sans-serif", 13).into_font().color(&BLACK),
            ))
            .map_err(|e| e.to_string())?;
        }
        for (r, name) in rows.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(0.0, (nr - 1 - r) as f64 + 0.5));
            root.draw(&Text::new(
                name.clone(),
                (x - 8 - 7 * name.len() as i32, y - 7),
                ("sans-serif", 13).into_font().color(&BLACK),
            ))
            .map_err(|e| e.to_string())?;
        }
        Ok(())
    })
}
