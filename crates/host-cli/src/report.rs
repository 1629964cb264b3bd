//! `zeroslack report LOG.mcap`: Table 1 and the hysteresis loops recomputed from a log alone.
//!
//! The log holds what the evaluation needs: the `/experiment/run` markers (axis, trial,
//! compensation, the model's `l0` and the evaluation window of each run), the desired angles
//! on `/target` and the EM tracker's samples on `/tip/measured`. Each run is the span between
//! its `start` and `end` markers; a run without an `end` (a killed run) ends at the log's last
//! message, with a warning. The evaluation is [`crate::metrics::table1`], the same code the
//! experiment runs in process; the log's rounding (1e-4 deg, 1e-4 mm) changes the figures by
//! less than 1e-3.
//!
//! `simulated_s` is the sum of the runs' spans in board time; `wall_s` the sum of the wall
//! times the `end` markers carry (`null` when a run has none).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;
use zeroslack_core::geometry::Axis;
use zeroslack_core::protocol::DriveMode;

use crate::error::CliError;
use crate::log::records::{RunMarker, RunPhase, axis_name, drive_name};
use crate::log::{Log, Topic};
use crate::metrics::{self, Reduction, Row, RunLine, Table1, TrackerSample};
use crate::ticks::ns_to_s;

/// The paper's Table 1 (DeBuys et al.): without compensation.
pub const PAPER_NO_COMP: Row = Row {
    position_mae_mm: 4.80,
    position_std_mm: 1.97,
    angle_mae_deg: 6.11,
    angle_std_deg: 4.03,
};
/// The paper's Table 1: with the +-10 degree compensation.
pub const PAPER_COMP: Row = Row {
    position_mae_mm: 3.31,
    position_std_mm: 2.02,
    angle_mae_deg: 3.26,
    angle_std_deg: 2.90,
};
/// The paper's Table 1: % reduction.
pub const PAPER_REDUCTION: Reduction = Reduction {
    position: 31.0,
    angle: 46.6,
};

/// Runs recovered from a log, ready for [`metrics::table1`].
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedRuns {
    /// The runs without a compensator or with the directional one, in log order.
    pub runs: Vec<metrics::Run>,
    /// The runs with the fitted compensator (marker [`crate::experiment::is_fitted`]), in
    /// log order.
    pub fitted: Vec<metrics::Run>,
    /// Board time the runs span (s).
    pub simulated_s: f64,
    /// Wall time the runs took (s), when every run logged it.
    pub wall_s: Option<f64>,
    /// Problems that did not stop the evaluation (a run without an end, a cut-off file).
    pub warnings: Vec<String>,
}

fn sorted<T: Clone>(v: &[(u64, T)]) -> Vec<(u64, T)> {
    let mut out = v.to_vec();
    if !out.windows(2).all(|w| matches!(w, [a, b] if a.0 <= b.0)) {
        out.sort_by_key(|(t, _)| *t);
    }
    out
}

fn span<T>(v: &[(u64, T)], start: u64, end: u64) -> &[(u64, T)] {
    let a = v.partition_point(|(t, _)| *t < start);
    let b = v.partition_point(|(t, _)| *t <= end);
    v.get(a..b.max(a)).unwrap_or(&[])
}

/// The runs of a decoded log. Errors name the log and the run.
pub fn runs_from_log(log: &Log) -> Result<LoggedRuns, CliError> {
    let file = log.path.display();
    let mut warnings = Vec::new();
    if log.truncated {
        warnings.push(format!(
            "{file}: the log has no summary (a killed run?): read up to its last complete chunk"
        ));
    }
    let targets = sorted(&log.targets);
    let tracker = sorted(&log.tip_measured);
    let last_ns = log
        .targets
        .iter()
        .map(|(t, _)| *t)
        .chain(log.tip_measured.iter().map(|(t, _)| *t))
        .chain(log.runs.iter().map(|(t, _)| *t))
        .max()
        .unwrap_or(0);
    let mut runs = Vec::new();
    let mut fitted = Vec::new();
    let mut simulated_s = 0.0;
    let mut wall: Option<f64> = Some(0.0);
    let starts: Vec<&(u64, RunMarker)> = log
        .runs
        .iter()
        .filter(|(_, m)| m.phase == RunPhase::Start)
        .collect();
    if starts.is_empty() {
        return Err(CliError::input(format!(
            "{file}: no {} start markers: not a log of `zeroslack experiment`",
            Topic::ExperimentRun.name()
        )));
    }
    for (t0, m) in starts {
        let label = format!(
            "{file}: run {} ({} trial {}, {})",
            m.run,
            axis_name::as_str(m.axis),
            m.trial,
            if m.compensated { "comp" } else { "no comp" }
        );
        let end = log
            .runs
            .iter()
            .find(|(t, e)| e.phase == RunPhase::End && e.run == m.run && *t >= *t0);
        let t1 = match end {
            Some((t1, e)) => {
                wall = wall.zip(e.wall_s).map(|(a, b)| a + b);
                *t1
            }
            None => {
                warnings.push(format!(
                    "{label}: no end marker, using the log up to its end"
                ));
                wall = None;
                last_ns
            }
        };
        if !(m.l0_mm.is_finite() && m.l0_mm > 0.0) {
            return Err(CliError::input(format!(
                "{label}: l0_mm must be > 0, got {}",
                m.l0_mm
            )));
        }
        if !m.tip_offset_mm.iter().all(|v| v.is_finite()) {
            return Err(CliError::input(format!(
                "{label}: tip_offset_mm must be finite, got {:?}",
                m.tip_offset_mm
            )));
        }
        if !(m.eval_start_s.is_finite() && m.eval_end_s.is_finite())
            || m.eval_end_s <= m.eval_start_s
        {
            return Err(CliError::input(format!(
                "{label}: evaluation window [{}, {}] s is empty",
                m.eval_start_s, m.eval_end_s
            )));
        }
        simulated_s += ns_to_s(t1.saturating_sub(*t0));
        let desired = span(&targets, *t0, t1)
            .iter()
            .map(|(t, r)| (ns_to_s(*t), r.desired_rad()))
            .collect();
        let samples = span(&tracker, *t0, t1)
            .iter()
            .map(|(t, r)| TrackerSample {
                seq: r.seq,
                time_s: ns_to_s(*t),
                position_m: r.position_m(),
                quaternion: r.quaternion_wxyz,
            })
            .collect();
        let into = if crate::experiment::is_fitted(&m.compensator) {
            &mut fitted
        } else {
            &mut runs
        };
        into.push(metrics::Run {
            axis: m.axis,
            trial: m.trial,
            compensated: m.compensated,
            drive: m.drive,
            l0: m.l0_mm * 1e-3,
            tip_offset_m: m.tip_offset_mm.map(|v| v * 1e-3),
            window_s: (m.eval_start_s, m.eval_end_s),
            desired,
            tracker: samples,
        });
    }
    Ok(LoggedRuns {
        runs,
        fitted,
        simulated_s,
        wall_s: wall,
        warnings,
    })
}

/// The `--json` document: the keys of `zeroslack experiment --json` first, then extras.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TableJson {
    /// Without compensation.
    pub no_comp: Row,
    /// With compensation.
    pub comp: Row,
    /// MAE reductions (%).
    pub reduction_pct: Reduction,
    /// Loop width without compensation (deg); `null` if not measurable.
    pub hysteresis_width_deg: Option<f64>,
    /// Board time (s).
    pub simulated_s: f64,
    /// Wall time (s); `null` when unknown.
    pub wall_s: Option<f64>,
    /// Loop width with compensation (deg).
    pub hysteresis_width_comp_deg: Option<f64>,
    /// The drive of the runs: `zero-slack` or `knob`.
    pub drive: &'static str,
    /// Dead zone after the reversals without compensation (deg, see
    /// [`metrics::dead_zone`]); `null` if not measurable.
    pub dead_zone_deg: Option<f64>,
    /// Dead zone with compensation (deg).
    pub dead_zone_comp_deg: Option<f64>,
    /// With the fitted compensator (same keys as `no_comp`), when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fitted: Option<Row>,
    /// MAE reductions with the fitted compensator against none (%), when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fitted_reduction_pct: Option<Reduction>,
    /// Each run.
    pub runs: Vec<RunLine>,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// The `--json` document for `table`.
pub fn table_json(table: &Table1, simulated_s: f64, wall_s: Option<f64>) -> TableJson {
    TableJson {
        no_comp: table.no_comp,
        comp: table.comp,
        reduction_pct: table.reduction_pct,
        hysteresis_width_deg: finite(table.hysteresis_width_deg),
        simulated_s,
        wall_s,
        hysteresis_width_comp_deg: finite(table.hysteresis_width_comp_deg),
        drive: drive_name::as_str(table.drive),
        dead_zone_deg: finite(table.dead_zone_deg),
        dead_zone_comp_deg: finite(table.dead_zone_comp_deg),
        fitted: table.fitted,
        fitted_reduction_pct: table.fitted_reduction_pct,
        runs: table.runs.iter().map(|r| r.line()).collect(),
    }
}

fn cell(mae: f64, std: f64) -> String {
    format!("{mae:.2} ({std:.2})")
}

/// One line of left-aligned cells padded to `widths` (the last cell is not padded).
fn line(cells: &[&str], widths: &[usize]) -> String {
    let mut s = String::new();
    for (i, c) in cells.iter().enumerate() {
        match widths.get(i) {
            Some(w) if i + 1 < cells.len() => {
                let _ = write!(s, "{c:<w$}");
            }
            _ => s.push_str(c),
        }
    }
    s.push('\n');
    s
}

const TABLE_W: [usize; 4] = [14, 16, 16, 16];
const RUNS_W: [usize; 7] = [6, 7, 10, 9, 16, 16, 18];

/// Table 1 beside the paper's figures, the loop widths, and one line per run.
pub fn format_table(table: &Table1) -> String {
    let mut s = String::from("Table 1: MAE (StD) of tip position and bending angle errors\n");
    s += &line(&["", "measured here", "", "paper"], &TABLE_W);
    s += &line(
        &[
            "",
            "position [mm]",
            "angle [deg]",
            "position [mm]",
            "angle [deg]",
        ],
        &TABLE_W,
    );
    // The paper's rows are zero-slack control; other drives' rows carry their name.
    let prefix = match table.drive {
        DriveMode::ZeroSlack => String::new(),
        other => format!("{} ", drive_name::as_str(other)),
    };
    let rows = [
        ("no comp.", Some(table.no_comp), Some(PAPER_NO_COMP)),
        ("comp.", Some(table.comp), Some(PAPER_COMP)),
        ("fitted comp.", table.fitted, None),
    ];
    for (name, r, p) in rows {
        let Some(r) = r else { continue };
        s += &line(
            &[
                &format!("{prefix}{name}"),
                &cell(r.position_mae_mm, r.position_std_mm),
                &cell(r.angle_mae_deg, r.angle_std_deg),
                &p.map_or_else(
                    || "-".to_owned(),
                    |p| cell(p.position_mae_mm, p.position_std_mm),
                ),
                &p.map_or_else(
                    || "-".to_owned(),
                    |p| cell(p.angle_mae_deg, p.angle_std_deg),
                ),
            ],
            &TABLE_W,
        );
    }
    let red = table.reduction_pct;
    s += &line(
        &[
            "% reduction",
            &format!("{:.1}", red.position),
            &format!("{:.1}", red.angle),
            &format!("{:.1}", PAPER_REDUCTION.position),
            &format!("{:.1}", PAPER_REDUCTION.angle),
        ],
        &TABLE_W,
    );
    if let Some(red) = table.fitted_reduction_pct {
        s += &line(
            &[
                "% red. fitted",
                &format!("{:.1}", red.position),
                &format!("{:.1}", red.angle),
                "-",
                "-",
            ],
            &TABLE_W,
        );
    }
    let width = |v: f64| {
        if v.is_finite() {
            format!("{v:.2} deg")
        } else {
            "not measurable".to_owned()
        }
    };
    let _ = writeln!(
        s,
        "\nHysteresis loop width (mean gap over the middle half of the input range): \
         {} without compensation, {} with (paper: backlash about 20 deg)",
        width(table.hysteresis_width_deg),
        width(table.hysteresis_width_comp_deg)
    );
    let _ = writeln!(
        s,
        "Dead zone after each reversal ({} drive; input travel over which the output stalls \
         below slope {}: friction backlash and any tendon slack): {} without \
         compensation, {} with\n",
        drive_name::as_str(table.drive),
        metrics::dead_zone::STALL_GAIN,
        width(table.dead_zone_deg),
        width(table.dead_zone_comp_deg)
    );
    s += &line(
        &[
            "axis",
            "trial",
            "comp",
            "samples",
            "position [mm]",
            "angle [deg]",
            "loop width [deg]",
            "dead zone [deg]",
        ],
        &RUNS_W,
    );
    for r in &table.runs {
        let l = r.line();
        s += &line(
            &[
                l.axis,
                &l.trial.to_string(),
                if l.compensated { "yes" } else { "no" },
                &l.samples.to_string(),
                &cell(l.row.position_mae_mm, l.row.position_std_mm),
                &cell(l.row.angle_mae_deg, l.row.angle_std_deg),
                &l.hysteresis_width_deg
                    .map_or_else(|| "-".to_owned(), |w| format!("{w:.2}")),
                &l.dead_zone_deg
                    .map_or_else(|| "-".to_owned(), |w| format!("{w:.2}")),
            ],
            &RUNS_W,
        );
    }
    s
}

/// What `zeroslack report` does.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// The log.
    pub log: PathBuf,
    /// Where to write the JSON document, if anywhere.
    pub json: Option<PathBuf>,
    /// Where to draw Fig. 2, if anywhere.
    pub plot: Option<PathBuf>,
    /// Axis of the run Fig. 2 shows.
    pub plot_axis: Axis,
    /// Trial of the run Fig. 2 shows.
    pub plot_trial: u32,
}

/// The result of a report.
#[derive(Debug, Clone)]
pub struct Report {
    /// Table 1 and the per-run results.
    pub table: Table1,
    /// The runs as read from the log.
    pub logged: LoggedRuns,
}

/// Reads the log and computes Table 1.
pub fn compute(log_path: &Path) -> Result<Report, CliError> {
    let log = Log::read_topics(
        log_path,
        &[Topic::ExperimentRun, Topic::Target, Topic::TipMeasured],
    )
    .map_err(CliError::input)?;
    let logged = runs_from_log(&log)?;
    let table = if logged.fitted.is_empty() {
        metrics::table1(&logged.runs)
    } else {
        metrics::table1_with_fitted(&logged.runs, &logged.fitted)
    }
    .map_err(|e| CliError::input(format!("{}: {e}", log_path.display())))?;
    Ok(Report { table, logged })
}

/// Runs `zeroslack report`: prints the table to `out`, warnings to `err`, and writes the
/// JSON and the plot (each whole or not at all) when asked.
pub fn run<'w>(
    options: &ReportOptions,
    out: &'w mut dyn std::io::Write,
    err: &'w mut dyn std::io::Write,
) -> Result<Report, CliError> {
    let report = compute(&options.log)?;
    let logged = &report.logged;
    for w in &logged.warnings {
        let _ = writeln!(err, "warning: {w}");
    }
    let on = logged.runs.iter().filter(|r| r.compensated).count();
    let fitted = match logged.fitted.len() {
        0 => String::new(),
        n => format!(", {n} with the fitted compensator"),
    };
    let header = format!(
        "{}: {} runs ({} without, {} with compensation{fitted}), {:.1} s of board time\n",
        options.log.display(),
        logged.runs.len() + logged.fitted.len(),
        logged.runs.len() - on,
        on,
        logged.simulated_s
    );
    let json = table_json(&report.table, logged.simulated_s, logged.wall_s);
    let json_text = serde_json::to_string_pretty(&json).map_err(CliError::failure)?;
    // Both outputs are prepared before either is moved into place.
    if let Some(plot) = &options.plot {
        crate::plot::fig2(
            plot,
            &report.table,
            options.plot_axis,
            options.plot_trial,
            &options.log.file_name().map_or_else(
                || options.log.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            ),
        )?;
    }
    if let Some(path) = &options.json {
        crate::output::write_bytes_atomic(path, format!("{json_text}\n").as_bytes())
            .map_err(|e| CliError::input(format!("{}: cannot write: {e}", path.display())))?;
    }
    // Standard output carries only the JSON or the PNG when one of them goes there.
    let to_stdout = |p: &Option<PathBuf>| p.as_deref().is_some_and(crate::output::is_stdout);
    let out = if to_stdout(&options.json) || to_stdout(&options.plot) {
        err
    } else {
        out
    };
    let _ = write!(out, "{header}\n{}", format_table(&report.table));
    if let Some(plot) = &options.plot {
        let _ = writeln!(out, "\nFig. 2 written to {}", plot.display());
    }
    if let Some(path) = &options.json {
        let _ = writeln!(out, "JSON written to {}", path.display());
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::LogWriter;
    use crate::log::synthetic::{self, SyntheticRun};

    fn tmp(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("zeroslack-report-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn report_from_a_synthetic_log() {
        let dir = tmp("synthetic");
        let path = dir.join("exp.mcap");
        let mut log = LogWriter::create(&path).unwrap();
        let mut t = 0;
        for (i, comp) in [0.0, 20.0, 0.0, 20.0].into_iter().enumerate() {
            let run = SyntheticRun {
                duration_s: 16.0,
                compensation_deg: comp,
                trial: i as u32 / 2 + 1,
                axis: if i < 2 { Axis::Ap } else { Axis::Rl },
                seed: i as u64 + 3,
                ..SyntheticRun::default()
            };
            t = synthetic::write_run(&mut log, &run, i as u32, t).unwrap().1 + 500_000_000;
        }
        log.finish().unwrap();
        let json = dir.join("t.json");
        let opts = ReportOptions {
            log: path.clone(),
            json: Some(json.clone()),
            plot: None,
            plot_axis: Axis::Ap,
            plot_trial: 1,
        };
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let r = run(&opts, &mut out, &mut err).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(
            text.contains("4 runs (2 without, 2 with compensation), 64.0 s"),
            "{text}"
        );
        assert!(
            text.contains("4.80 (1.97)") && text.contains("46.6"),
            "{text}"
        );
        // The synthetic plant is a 20 degree backlash; the +-10 compensation cancels it.
        assert!((r.table.hysteresis_width_deg - 20.0).abs() < 1.0, "{text}");
        assert!(r.table.hysteresis_width_comp_deg.abs() < 1.0, "{text}");
        assert!(r.table.reduction_pct.angle > 50.0, "{text}");
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        for k in ["no_comp", "comp"] {
            let keys: Vec<&str> = v[k]
                .as_object()
                .unwrap()
                .keys()
                .map(|s| s.as_str())
                .collect();
            assert_eq!(keys.len(), 4, "{keys:?}");
            for key in [
                "position_mae_mm",
                "position_std_mm",
                "angle_mae_deg",
                "angle_std_deg",
            ] {
                assert!(v[k][key].is_number(), "{k}.{key}");
            }
        }
        for k in ["position", "angle"] {
            assert!(v["reduction_pct"][k].is_number());
        }
        assert!(v["hysteresis_width_deg"].is_number());
        assert!((v["simulated_s"].as_f64().unwrap() - 64.0).abs() < 1e-6);
        assert_eq!(v["wall_s"], 0.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_log_without_runs_is_refused_by_name() {
        let dir = tmp("empty");
        let path = dir.join("empty.mcap");
        LogWriter::create(&path).unwrap().finish().unwrap();
        let e = compute(&path).unwrap_err();
        assert_eq!(e.code, 2);
        assert!(
            e.message
                .contains("empty.mcap: no /experiment/run start markers"),
            "{e}"
        );
        let e = compute(&dir.join("missing.mcap")).unwrap_err();
        assert_eq!(e.code, 2);
        assert!(e.message.contains("missing.mcap: cannot read"), "{e}");
        std::fs::write(dir.join("junk.mcap"), b"not an mcap file").unwrap();
        let e = compute(&dir.join("junk.mcap")).unwrap_err();
        assert!(
            e.message.contains("junk.mcap: not a readable MCAP file"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
