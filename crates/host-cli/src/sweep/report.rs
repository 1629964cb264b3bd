//! `zeroslack report RESULTS`: a sweep's results as the figures a paper would show: for each
//! varied parameter, the angle and position errors (MAE) of each compensator, and of the runs
//! without compensation, against the parameter's value, with the spread across seeds.
//!
//! # What a point is
//!
//! For a varied key `k` and a value `x` of it, the point of a series is the mean over every
//! successful run with `k = x` (every seed, and every value of the other varied keys) of that
//! series' MAE; its bar spans the smallest and largest of them. The series are "no comp."
//! (Table 1's first row, pooled over all compensators' runs) and one per compensator
//! (Table 1's second row of the runs comparing it). Keys with non-numeric values are listed
//! in the text, not drawn.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;

use super::run::{RunRecord, Status};
use crate::error::CliError;
use crate::plot::{FONT, err, legend, range, register_font};

/// One series' points: `x -> errors` of every run at that `x`.
type Points = BTreeMap<u64, (f64, Vec<f64>)>;

/// The figures' quantities: (title, JSON pointer of the uncompensated row's MAE, of the
/// compensated one's, unit).
const METRICS: [(&str, &str, &str, &str); 2] = [
    (
        "angle MAE",
        "/no_comp/angle_mae_deg",
        "/comp/angle_mae_deg",
        "deg",
    ),
    (
        "position MAE",
        "/no_comp/position_mae_mm",
        "/comp/position_mae_mm",
        "mm",
    ),
];

/// The series of one varied key and one metric: name -> points.
fn series(
    records: &[RunRecord],
    key: &str,
    no_comp: &str,
    comp: &str,
) -> Option<BTreeMap<String, Points>> {
    let mut out: BTreeMap<String, Points> = BTreeMap::new();
    for r in records.iter().filter(|r| r.status == Status::Ok) {
        let x = r.params.get(key)?.as_f64()?;
        let Some(table) = &r.table else { continue };
        for (name, pointer) in [
            ("no comp.".to_owned(), no_comp),
            (r.compensator.clone(), comp),
        ] {
            if let Some(y) = table.pointer(pointer).and_then(serde_json::Value::as_f64) {
                out.entry(name)
                    .or_default()
                    .entry(x.to_bits())
                    .or_insert_with(|| (x, Vec::new()))
                    .1
                    .push(y);
            }
        }
    }
    Some(out)
}

fn stats(ys: &[f64]) -> (f64, f64, f64) {
    let n = ys.len().max(1) as f64;
    let mean = ys.iter().sum::<f64>() / n;
    let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean, lo, hi)
}

/// The varied keys of the records, in the order they first appear.
fn keys(records: &[RunRecord]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in records {
        for k in r.params.keys() {
            if !out.contains(k) {
                out.push(k.clone());
            }
        }
    }
    out
}

/// The report's text: how many runs ended how, then per varied key and series the mean
/// (smallest - largest) at each value.
pub fn text(records: &[RunRecord], source: &str) -> String {
    let count = |s: Status| records.iter().filter(|r| r.status == s).count();
    let mut s = format!(
        "{source}: {} runs ({} ok, {} failed, {} interrupted)\n",
        records.len(),
        count(Status::Ok),
        count(Status::Failed),
        count(Status::Interrupted)
    );
    for r in records.iter().filter(|r| r.status == Status::Failed) {
        let _ = writeln!(
            s,
            "  run {} failed: {}",
            r.run,
            r.error.as_deref().unwrap_or("-")
        );
    }
    for key in keys(records) {
        for (title, no_comp, comp, unit) in METRICS {
            let Some(all) = series(records, &key, no_comp, comp) else {
                let _ = writeln!(s, "\n{key}: not numeric, not drawn");
                break;
            };
            let _ = writeln!(
                s,
                "\n{title} [{unit}] against {key}: mean (min - max) over the runs"
            );
            for (name, points) in &all {
                let cells: Vec<String> = points
                    .values()
                    .map(|(x, ys)| {
                        let (m, lo, hi) = stats(ys);
                        format!("{x}: {m:.2} ({lo:.2} - {hi:.2})")
                    })
                    .collect();
                let _ = writeln!(s, "  {name:<12} {}", cells.join("   "));
            }
        }
    }
    s
}

const COLORS: [RGBColor; 6] = [
    RGBColor(127, 127, 127),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
];

/// Draws one panel per numeric varied key and metric (a row per metric) into the PNG at
/// `path`, written whole or not at all.
pub fn figure(path: &Path, records: &[RunRecord], source: &str) -> Result<(), CliError> {
    let numeric: Vec<String> = keys(records)
        .into_iter()
        .filter(|k| series(records, k, METRICS[0].1, METRICS[0].2).is_some_and(|s| !s.is_empty()))
        .collect();
    if numeric.is_empty() {
        return Err(CliError::input(format!(
            "--plot: {source} has no successful run with a numeric varied parameter to draw"
        )));
    }
    register_font()?;
    let cols = numeric.len();
    let size = ((700 * cols).min(2800) as u32, 1000);
    crate::output::write_atomic(
        path,
        |tmp| {
            {
                let root = BitMapBackend::new(tmp, size).into_drawing_area();
                root.fill(&WHITE).map_err(err(path))?;
                let root = root
                    .titled(&format!("sweep: {source}"), (FONT, 28))
                    .map_err(err(path))?;
                let panels = root.split_evenly((METRICS.len(), cols));
                for (i, area) in panels.iter().enumerate() {
                    let (Some((title, no_comp, comp, unit)), Some(key)) =
                        (METRICS.get(i / cols), numeric.get(i % cols))
                    else {
                        continue;
                    };
                    let all = series(records, key, no_comp, comp).unwrap_or_default();
                    panel(
                        area,
                        &format!("{title} against {key}"),
                        key,
                        unit,
                        &all,
                        path,
                    )?;
                }
                root.present().map_err(err(path))?;
            }
            Ok(())
        },
        |e| CliError::input(format!("{}: cannot write: {e}", path.display())),
    )
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    key: &str,
    unit: &str,
    all: &BTreeMap<String, Points>,
    path: &Path,
) -> Result<(), CliError>
where
    DB::ErrorType: 'static,
{
    let xs = range(all.values().flat_map(|p| p.values().map(|(x, _)| *x)));
    let ys = range(
        all.values()
            .flat_map(|p| p.values().flat_map(|(_, ys)| ys.iter().copied())),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(xs.0..xs.1, ys.0.min(0.0)..ys.1)
        .map_err(err(path))?;
    chart
        .configure_mesh()
        .x_desc(key)
        .y_desc(format!("MAE [{unit}]"))
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(err(path))?;
    for (i, (name, points)) in all.iter().enumerate() {
        let color = COLORS.get(i % COLORS.len()).copied().unwrap_or(BLACK);
        let line: Vec<(f64, f64)> = points.values().map(|(x, ys)| (*x, stats(ys).0)).collect();
        chart
            .draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))
            .map_err(err(path))?
            .label(name.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(2))
            });
        // The spread: a bar from the smallest to the largest, with a dot at the mean.
        chart
            .draw_series(points.values().map(|(x, ys)| {
                let (_, lo, hi) = stats(ys);
                PathElement::new(vec![(*x, lo), (*x, hi)], color.stroke_width(2))
            }))
            .map_err(err(path))?;
        chart
            .draw_series(
                points
                    .values()
                    .map(|(x, ys)| Circle::new((*x, stats(ys).0), 4, color.filled())),
            )
            .map_err(err(path))?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperRight, path)
}
