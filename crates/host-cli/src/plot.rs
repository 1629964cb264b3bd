//! The paper's Fig. 2 for one run pair (one axis and trial, without and with compensation):
//! (a) time against bending angle without compensation, (b) with, (c) input against output
//! angle without compensation (the hysteresis loop), (d) with.
//!
//! Drawn with plotters' bitmap backend into a PNG. Text is rendered with a font embedded in
//! the binary (Ubuntu Light from `epaint_default_fonts`, registered with plotters' `ab_glyph`
//! backend), so no system font or fontconfig is needed.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;
use zeroslack_core::geometry::Axis;

use crate::error::CliError;
use crate::log::records::axis_name;
use crate::metrics::{RunResult, Table1};
use crate::pose::on_axis;

/// Size of the figure (px).
pub const SIZE: (u32, u32) = (1400, 1000);
const FONT: &str = "sans-serif";

fn register_font() -> Result<(), CliError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT)
            .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(CliError::failure("plot: the embedded font does not load"))
    }
}

fn err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> CliError + '_ {
    move |e| CliError::input(format!("{}: cannot draw: {e:?}", path.display()))
}

fn deg(v: f64) -> f64 {
    v.to_degrees()
}

/// `[lo, hi]` of `values` with a 5 % margin; `(-1, 1)` for nothing.
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !(lo.is_finite() && hi.is_finite()) {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

/// Draws the series labels of `chart` at `position`, the same style in every panel.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    position: SeriesLabelPosition,
    path: &Path,
) -> Result<(), CliError>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .label_font((FONT, 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(err(path))
}

const INPUT: RGBColor = RGBColor(31, 119, 180);
const OUTPUT: RGBColor = RGBColor(255, 127, 14);

fn time_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    run: &RunResult,
    y_range: (f64, f64),
    path: &Path,
) -> Result<(), CliError>
where
    DB::ErrorType: 'static,
{
    let axis = run.axis;
    let t0 = run.samples.first().map_or(0.0, |s| s.t_s);
    let t1 = run.samples.last().map_or(1.0, |s| s.t_s);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 24))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..(t1 - t0).max(1e-3), y_range.0..y_range.1)
        .map_err(err(path))?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc("bending angle [deg]")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(err(path))?;
    chart
        .draw_series(LineSeries::new(
            run.samples
                .iter()
                .map(|s| (s.t_s - t0, deg(on_axis(s.measured, axis)))),
            OUTPUT.stroke_width(2),
        ))
        .map_err(err(path))?
        .label("output (EM tracker)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], OUTPUT.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            run.samples
                .iter()
                .map(|s| (s.t_s - t0, deg(on_axis(s.desired, axis)))),
            INPUT.stroke_width(2),
        ))
        .map_err(err(path))?
        .label("input (desired)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], INPUT.stroke_width(2)));
    legend(&mut chart, SeriesLabelPosition::UpperRight, path)
}

fn loop_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    run: &RunResult,
    xy_range: (f64, f64),
    path: &Path,
) -> Result<(), CliError>
where
    DB::ErrorType: 'static,
{
    let axis = run.axis;
    let width = run.loop_width.map_or_else(
        || "-".to_owned(),
        |w| format!("{:.1} deg", w.mean.to_degrees()),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{title} (loop width {width})"), (FONT, 24))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(xy_range.0..xy_range.1, xy_range.0..xy_range.1)
        .map_err(err(path))?;
    chart
        .configure_mesh()
        .x_desc("input angle [deg]")
        .y_desc("output angle [deg]")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(err(path))?;
    chart
        .draw_series(LineSeries::new(
            [(xy_range.0, xy_range.0), (xy_range.1, xy_range.1)],
            BLACK.mix(0.3).stroke_width(1),
        ))
        .map_err(err(path))?
        .label("output = input")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLACK.mix(0.3)));
    chart
        .draw_series(LineSeries::new(
            run.samples.iter().map(|s| {
                (
                    deg(on_axis(s.desired, axis)),
                    deg(on_axis(s.measured, axis)),
                )
            }),
            OUTPUT.stroke_width(2),
        ))
        .map_err(err(path))?
        .label("measured")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], OUTPUT.stroke_width(2)));
    legend(&mut chart, SeriesLabelPosition::UpperLeft, path)
}

/// Picks the runs of `axis` and `trial` without and with compensation.
pub fn pick(table: &Table1, axis: Axis, trial: u32) -> Result<(&RunResult, &RunResult), CliError> {
    let find = |comp: bool| {
        table
            .runs
            .iter()
            .find(|r| r.axis == axis && r.trial == trial && r.compensated == comp)
    };
    match (find(false), find(true)) {
        (Some(a), Some(b)) => Ok((a, b)),
        _ => Err(CliError::input(format!(
            "--plot: the log has no {} trial {trial} both without and with compensation \
             (choose with --plot-axis and --plot-trial)",
            axis_name::as_str(axis)
        ))),
    }
}

/// Draws Fig. 2 for `axis` and `trial` into the PNG at `path`, written whole or not at all.
/// `source` names the data in the title.
pub fn fig2(
    path: &Path,
    table: &Table1,
    axis: Axis,
    trial: u32,
    source: &str,
) -> Result<(), CliError> {
    let (off, on) = pick(table, axis, trial)?;
    register_font()?;
    let all = off.samples.iter().chain(on.samples.iter());
    let yr = range(all.flat_map(|s| {
        [
            deg(on_axis(s.desired, axis)),
            deg(on_axis(s.measured, axis)),
        ]
    }));
    let name = axis_name::as_str(axis).to_uppercase();
    crate::output::write_atomic_as(
        path,
        "png",
        |tmp| {
            {
                let root = BitMapBackend::new(tmp, SIZE).into_drawing_area();
                root.fill(&WHITE).map_err(err(path))?;
                let root = root
                    .titled(
                        &format!("{name} bending, trial {trial} ({source})"),
                        (FONT, 28),
                    )
                    .map_err(err(path))?;
                let panels = root.split_evenly((2, 2));
                let [a, b, c, d] = panels.as_slice() else {
                    return Err(CliError::failure("plot: cannot split the figure"));
                };
                time_panel(a, "(a) without compensation", off, yr, path)?;
                time_panel(b, "(b) with hysteresis compensation", on, yr, path)?;
                loop_panel(c, "(c) without compensation", off, yr, path)?;
                loop_panel(d, "(d) with compensation", on, yr, path)?;
                root.present().map_err(err(path))?;
            }
            Ok(())
        },
        |e| CliError::input(format!("{}: cannot write: {e}", path.display())),
    )
}
