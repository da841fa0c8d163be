//! The sweep's figures, as SVG (plotters' SVG backend): a quantity over time for a list of cases, capsule
//! cases as solid coloured lines, no-capsule flows dashed in black and grey, and a legend beside the chart (not
//! over the curves) with each case's capsule and ramp.

use super::file::{Case, FigureSpec, Quantity};
use super::results::CaseData;
use capflow_solver::scene::{RampKind, Scene, ShapeSpec};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Figure size (px): wide enough for the legend column beside a readable chart.
const SIZE: (u32, u32) = (1000, 580);
/// Width of the legend column (px).
const LEGEND_PX: u32 = 250;
const FONT: &str = "sans-serif";

/// Colours of the capsule cases: Tableau 10, distinguishable and print-safe.
const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
/// Colours of the no-capsule curves (dashed).
const BASELINE_COLOURS: [RGBColor; 3] = [RGBColor(0, 0, 0), RGBColor(120, 120, 120), RGBColor(70, 70, 160)];

/// One line of a figure.
struct Curve<'a> {
    name: &'a str,
    detail: [String; 2],
    points: Vec<(f64, f64)>,
    colour: RGBColor,
    dashed: bool,
}

/// What the legend says of a case under its name: the capsule (shape, d, E), and the inflow ramp.
fn detail(scene: &Scene) -> [String; 2] {
    let ramp = match scene.inflow.ramp.kind {
        RampKind::Parabolic => format!("parabolic ramp {} s", scene.inflow.ramp.time_s),
        RampKind::Tanh => format!("tanh ramp {} s", scene.inflow.ramp.time_s),
        RampKind::None => "no ramp".to_string(),
    };
    let capsule = match scene.capsules.as_slice() {
        [] => "no capsule".to_string(),
        [c, rest @ ..] => {
            let shape = match c.shape {
                ShapeSpec::Circle { diameter_mm } => format!("d {diameter_mm} mm"),
                ShapeSpec::Biconcave { diameter_mm } => format!("biconcave d {diameter_mm} mm"),
                ShapeSpec::Ellipse { major_axis_mm, minor_axis_mm, .. } => {
                    format!("ellipse {major_axis_mm} x {minor_axis_mm} mm")
                }
            };
            let more = if rest.is_empty() { String::new() } else { format!(" (+{})", rest.len()) };
            format!("{shape}, E {} N/m{more}", c.membrane.modulus_n_per_m)
        }
    };
    [capsule, ramp]
}

/// Tick labels with as many decimals as the axis span needs (plotters' default shows a span of 1e-3 as
/// "-0.0, -0.0, ..."); exponent notation for spans below 1e-3 or above 1e5.
fn tick(v: f64, span: f64) -> String {
    // A tick at zero computed with round-off (6e-27) is zero.
    if v.abs() <= 1e-9 * span {
        return "0".into();
    }
    if !(1e-3..=1e5).contains(&span) {
        return format!("{v:.1e}");
    }
    let decimals = (-(span / 10.0).log10()).ceil().clamp(0.0, 6.0) as usize;
    let s = format!("{v:.decimals$}");
    // A value that rounds to zero is shown as 0, never -0.000.
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        "0".into()
    } else {
        s
    }
}

/// The finite (t, value) pairs of a case for the quantity.
fn points(d: &CaseData, quantity: Quantity) -> Vec<(f64, f64)> {
    let values: &[f64] = match quantity {
        Quantity::PressureDrop => &d.dp_pa,
        Quantity::AreaChange => d.area_change_pct.as_deref().unwrap_or(&[]),
        Quantity::RestoredArea => d.restored_area_series.as_deref().unwrap_or(&[]),
        Quantity::PeakErrorVsWallTime => &[],
    };
    d.time_s.iter().zip(values).map(|(&t, &v)| (t, v)).filter(|(t, v)| t.is_finite() && v.is_finite()).collect()
}

/// The legend's text styles: an entry's name, and the smaller grey lines beneath it.
fn legend_styles() -> (TextStyle<'static>, TextStyle<'static>) {
    let left = Pos::new(HPos::Left, VPos::Center);
    let name = TextStyle::from((FONT, 16).into_font()).pos(left);
    let detail = TextStyle::from((FONT, 12).into_font()).color(&RGBColor(90, 90, 90)).pos(left);
    (name, detail)
}

/// Draws one figure as an SVG document.
///
/// # Errors
/// A drawing error of plotters (in words).
pub fn figure(spec: &FigureSpec, cases: &[Case], data: &[CaseData]) -> anyhow::Result<String> {
    if spec.quantity == Quantity::PeakErrorVsWallTime {
        return cost_figure(spec, cases, data);
    }
    let (mut capsule_no, mut baseline_no) = (0, 0);
    let curves: Vec<Curve> = spec
        .cases
        .iter()
        .filter_map(|name| cases.iter().position(|c| &c.name == name))
        .map(|i| {
            let dashed = !cases[i].has_capsule();
            let colour = if dashed {
                baseline_no += 1;
                BASELINE_COLOURS[(baseline_no - 1) % BASELINE_COLOURS.len()]
            } else {
                capsule_no += 1;
                COLOURS[(capsule_no - 1) % COLOURS.len()]
            };
            let status = &data[i].status;
            let mut detail = detail(&cases[i].scene);
            if status != "completed" {
                detail[1] = format!("{}; {status}", detail[1]);
            }
            Curve { name: &cases[i].name, detail, points: points(&data[i], spec.quantity), colour, dashed }
        })
        .collect();

    // Axes: time from 0 to the last sample; dp from 0; the area change around 0, padded by 8%.
    let all = || curves.iter().flat_map(|c| c.points.iter());
    let t_max = all().map(|p| p.0).fold(0.0, f64::max);
    let t_max = if t_max > 0.0 { t_max } else { 1.0 };
    let (lo, hi) = all().fold((0.0f64, 0.0f64), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    let pad = if hi > lo { 0.08 * (hi - lo) } else { 1.0 };
    let (y_lo, y_hi) = match spec.quantity {
        Quantity::PressureDrop | Quantity::RestoredArea if lo >= 0.0 => (0.0, hi + pad),
        _ => (lo - pad, hi + pad),
    };
    let y_desc = match spec.quantity {
        Quantity::PressureDrop => "pressure drop dp (Pa)",
        Quantity::AreaChange => "area change of capsule 1 (%)",
        Quantity::RestoredArea => "area made up by the exact constraint (%)",
        Quantity::PeakErrorVsWallTime => unreachable!("drawn by cost_figure"),
    };

    // Room for the longest tick label (about 8 px a character at 15 px) and the axis title beside it.
    let widest = [y_lo, y_hi, 0.5 * (y_lo + y_hi)].map(|v| tick(v, y_hi - y_lo).len()).into_iter().max().unwrap_or(4);
    let label_px = 34 + 8 * widest as u32;

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        let (chart_area, legend_area) = root.split_horizontally(SIZE.0 - LEGEND_PX);
        let mut chart = ChartBuilder::on(&chart_area)
            .caption(&spec.title, (FONT, 22))
            .margin(14)
            .x_label_area_size(52)
            .y_label_area_size(label_px)
            .build_cartesian_2d(0.0..t_max, y_lo..y_hi)?;
        chart
            .configure_mesh()
            .x_desc("time t (s)")
            .y_desc(y_desc)
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(RGBColor(244, 244, 244))
            .bold_line_style(RGBColor(210, 210, 210))
            .x_label_formatter(&|v| tick(*v, t_max))
            .y_label_formatter(&|v| tick(*v, y_hi - y_lo))
            .x_labels(11)
            .y_labels(10)
            .draw()?;
        if spec.quantity == Quantity::AreaChange && y_lo < 0.0 && y_hi > 0.0 {
            chart.draw_series(LineSeries::new([(0.0, 0.0), (t_max, 0.0)], BLACK.mix(0.5).stroke_width(1)))?;
        }
        for c in &curves {
            let style = c.colour.stroke_width(if c.dashed { 2 } else { 3 });
            if c.dashed {
                chart.draw_series(DashedLineSeries::new(c.points.iter().copied(), 8, 6, style))?;
            } else {
                chart.draw_series(LineSeries::new(c.points.iter().copied(), style))?;
            }
        }

        // The legend: a line sample, the case's name, and beneath it what the case is.
        let (name_style, detail_style) = legend_styles();
        for (k, c) in curves.iter().enumerate() {
            let y = 70 + 58 * k as i32;
            let style = c.colour.stroke_width(3);
            if c.dashed {
                legend_area.draw(&PathElement::new(vec![(8, y), (20, y)], style))?;
                legend_area.draw(&PathElement::new(vec![(26, y), (38, y)], style))?;
            } else {
                legend_area.draw(&PathElement::new(vec![(8, y), (38, y)], style))?;
            }
            legend_area.draw(&Text::new(c.name.to_string(), (46, y), name_style.clone()))?;
            for (line, text) in c.detail.iter().enumerate() {
                legend_area.draw(&Text::new(text.clone(), (46, y + 17 + 14 * line as i32), detail_style.clone()))?;
            }
        }
        root.present()?;
    }
    Ok(svg)
}

/// A tick label of a log axis: as few digits as the value needs (`2`, `0.5`, `20`).
fn log_tick(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_string()
    }
}

/// A chart of an SVG drawing on log-log axes.
pub(crate) type LogLogChart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// The log-log chart of the cost figures, error (%) against wall time (s), sized to hold `points` (wall time,
/// error), its mesh drawn.
pub(crate) fn error_against_wall_time<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    title: &str,
    points: impl Iterator<Item = (f64, f64)>,
    y_desc: &str,
) -> anyhow::Result<LogLogChart<'a, 'b>> {
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for (x, y) in points {
        (x_lo, x_hi, y_lo, y_hi) = (x_lo.min(x), x_hi.max(x), y_lo.min(y), y_hi.max(y));
    }
    let (x_lo, x_hi) = if x_hi > 0.0 { (x_lo / 1.5, x_hi * 1.5) } else { (0.1, 100.0) };
    let (y_lo, y_hi) = if y_hi > 0.0 { (y_lo / 2.0, y_hi * 2.0) } else { (0.01, 100.0) };
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 22))
        .margin(14)
        .x_label_area_size(52)
        .y_label_area_size(80)
        .build_cartesian_2d((x_lo..x_hi).log_scale(), (y_lo..y_hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("wall time of the run (s, one core)")
        .y_desc(y_desc)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(244, 244, 244))
        .bold_line_style(RGBColor(210, 210, 210))
        .x_label_formatter(&|v| log_tick(*v))
        .y_label_formatter(&|v| log_tick(*v))
        .x_labels(12)
        .y_labels(12)
        .draw()?;
    Ok(chart)
}

/// One series of the cost figure: the cases of one scene file, coarsest first, and its reference (the last).
struct Series<'a> {
    reference: &'a str,
    reference_peak: f64,
    /// (wall time s, error %, case name) of every case but the reference.
    points: Vec<(f64, f64, &'a str)>,
}

/// The largest dp of a completed case (Pa) and its wall time (s).
fn peak_and_wall(d: &CaseData) -> Option<(f64, f64)> {
    if d.status != "completed" {
        return None;
    }
    let peak = d.dp_pa.iter().copied().filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    Some((peak, d.last_wall_time_s?)).filter(|(p, _)| p.is_finite())
}

/// The cost figure ([`Quantity::PeakErrorVsWallTime`]): each series' peak-dp error against its finest case
/// over wall time, log-log, one line per series with its cases marked and named.
fn cost_figure(spec: &FigureSpec, cases: &[Case], data: &[CaseData]) -> anyhow::Result<String> {
    let listed: Vec<usize> = spec.cases.iter().filter_map(|name| cases.iter().position(|c| &c.name == name)).collect();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for &i in &listed {
        match groups.last_mut() {
            Some(g) if cases[g[0]].scene_path == cases[i].scene_path => g.push(i),
            _ => groups.push(vec![i]),
        }
    }
    let series: Vec<Series> = groups
        .iter()
        .filter_map(|g| {
            let &last = g.last()?;
            let (reference_peak, _) = peak_and_wall(&data[last])?;
            let points = g[..g.len() - 1]
                .iter()
                .filter_map(|&i| {
                    let (peak, wall) = peak_and_wall(&data[i])?;
                    let error = 100.0 * (peak / reference_peak - 1.0).abs();
                    (error > 0.0 && wall > 0.0).then_some((wall, error, cases[i].name.as_str()))
                })
                .collect();
            Some(Series { reference: &cases[last].name, reference_peak, points })
        })
        .collect();

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        let (chart_area, legend_area) = root.split_horizontally(SIZE.0 - LEGEND_PX);
        let points = series.iter().flat_map(|s| s.points.iter().map(|p| (p.0, p.1)));
        let mut chart = error_against_wall_time(
            &chart_area,
            &spec.title,
            points,
            "error of the peak dp against the finest run (%)",
        )?;
        let label_style = TextStyle::from((FONT, 13).into_font()).color(&RGBColor(60, 60, 60));
        for (k, s) in series.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            chart.draw_series(LineSeries::new(s.points.iter().map(|p| (p.0, p.1)), colour.stroke_width(3)))?;
            chart.draw_series(s.points.iter().map(|p| Circle::new((p.0, p.1), 5, colour.filled())))?;
            for p in &s.points {
                chart.draw_series(std::iter::once(Text::new(
                    p.2.to_string(),
                    (p.0 * 1.06, p.1 * 1.12),
                    label_style.clone(),
                )))?;
            }
        }
        let (name_style, detail_style) = legend_styles();
        for (k, s) in series.iter().enumerate() {
            let y = 70 + 58 * k as i32;
            legend_area.draw(&PathElement::new(vec![(8, y), (38, y)], COLOURS[k % COLOURS.len()].stroke_width(3)))?;
            legend_area.draw(&Text::new(format!("against {}", s.reference), (46, y), name_style.clone()))?;
            legend_area.draw(&Text::new(
                format!("its peak {:.4} Pa", s.reference_peak),
                (46, y + 17),
                detail_style.clone(),
            ))?;
        }
        root.present()?;
    }
    Ok(svg)
}
