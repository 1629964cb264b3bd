//! Trajectory files for `zeroslack stream TRAJ.csv`.
//!
//! # Format
//!
//! ```text
//! # a comment: lines whose first non-blank character is `#`, and blank lines, are skipped
//! t_s,ap_deg,rl_deg
//! 0.0, 0.0, 0.0
//! 0.5, 10.0, -5.0
//! ```
//!
//! - The first line that is not a comment or blank is the header. It names the columns
//!   `t_s` (time from the start of the stream, s), `ap_deg` and `rl_deg` (bending angles,
//!   degrees), each exactly once, in any order; no other column.
//! - Every other line has one comma-separated value per column; spaces around values are
//!   ignored. Values are decimal numbers (`1`, `-2.5`, `3e-2`) and must be finite.
//! - Times start at 0 or later, strictly increase and end by [`MAX_T_S`] (one hour).
//! - Between consecutive rows the bend is no faster, in either plane, than the board's rate
//!   limit [`MAX_BEND_RATE_RAD_PER_S`] (720 deg/s): the board refuses a faster batch.
//! - Each target may be checked against the catheter's bending envelope ([`bending_envelope`]
//!   or any check passed to [`parse_with`]).
//!
//! Every error names the file, the line (1-based, counting every line) and the column:
//! `traj.csv:17: ap_deg: not a number: 'x'`.

use std::fmt;
use std::path::Path;

use zeroslack_core::protocol::MAX_BEND_RATE_RAD_PER_S;

/// One target of the trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// Time from the start of the stream (s).
    pub t_s: f64,
    /// Bending angles `[ap, rl]` (rad).
    pub angles: [f64; 2],
}

/// A trajectory file that could not be used: file, line and column, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CsvError {
    /// The file as the user named it.
    pub file: String,
    /// 1-based line, if the problem is on one line.
    pub line: Option<usize>,
    /// Column name, if the problem is in one column.
    pub column: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for CsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        write!(f, ": ")?;
        if let Some(c) = &self.column {
            write!(f, "{c}: ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for CsvError {}

/// The latest time a trajectory file may give (s): one hour, 3.6 million board ticks at
/// 1 kHz. A longer procedure is streamed as several files.
pub const MAX_T_S: f64 = 3600.0;

/// The bend rate (rad/s) from `prev` to angles `to` at `t_s`: the larger of the two planes'.
fn bend_rate(prev: &TrajectoryPoint, t_s: f64, to: [f64; 2]) -> f64 {
    let d = (to[0] - prev.angles[0])
        .abs()
        .max((to[1] - prev.angles[1]).abs());
    d / (t_s - prev.t_s)
}

/// The columns, in the order of [`TrajectoryPoint`]'s values.
pub const COLUMNS: [&str; 3] = ["t_s", "ap_deg", "rl_deg"];

/// A check of one target: `Err(why)` refuses it. Takes the time (s) and the angles
/// `[ap, rl]` (rad).
pub type Envelope<'a> = &'a dyn Fn(f64, [f64; 2]) -> Result<(), String>;

/// The bending envelope of a catheter that bends at most `max_bending_angle` (rad) in any
/// plane: the total bend `sqrt(ap^2 + rl^2)` (the tip's angle from straight, see
/// [`zeroslack_core::geometry::tip_pose`]) must not exceed it.
pub fn bending_envelope(max_bending_angle: f64) -> impl Fn(f64, [f64; 2]) -> Result<(), String> {
    move |_t, [ap, rl]| {
        let total = ap.hypot(rl);
        if total <= max_bending_angle {
            Ok(())
        } else {
            Err(format!(
                "target ({:.3}, {:.3}) deg bends {:.3} deg, past the envelope of {:.3} deg",
                ap.to_degrees(),
                rl.to_degrees(),
                total.to_degrees(),
                max_bending_angle.to_degrees()
            ))
        }
    }
}

/// Reads and checks the file at `path` with no envelope check.
pub fn read(path: impl AsRef<Path>) -> Result<Vec<TrajectoryPoint>, CsvError> {
    read_with(path, &|_, _| Ok(()))
}

/// Reads and checks the file at `path`, each target also against `envelope`.
pub fn read_with(
    path: impl AsRef<Path>,
    envelope: Envelope<'_>,
) -> Result<Vec<TrajectoryPoint>, CsvError> {
    let path = path.as_ref();
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| CsvError {
        file: name.clone(),
        line: None,
        column: None,
        message: format!("cannot read: {e}"),
    })?;
    parse_with(&name, &text, envelope)
}

/// Parses `text` (named `file` in errors) with no envelope check.
pub fn parse(file: &str, text: &str) -> Result<Vec<TrajectoryPoint>, CsvError> {
    parse_with(file, text, &|_, _| Ok(()))
}

/// Parses `text` (named `file` in errors), each target also checked by `envelope`.
pub fn parse_with(
    file: &str,
    text: &str,
    envelope: Envelope<'_>,
) -> Result<Vec<TrajectoryPoint>, CsvError> {
    let err = |line: usize, column: Option<&str>, message: String| CsvError {
        file: file.to_owned(),
        line: Some(line),
        column: column.map(str::to_owned),
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));

    let Some((hline, header)) = lines.next() else {
        return Err(CsvError {
            file: file.to_owned(),
            line: None,
            column: None,
            message: format!("empty: expected a header `{}`", COLUMNS.join(",")),
        });
    };
    // order[k] = which value (index into COLUMNS) field k holds.
    let mut order = Vec::new();
    for name in header.split(',').map(str::trim) {
        let Some(k) = COLUMNS.iter().position(|c| *c == name) else {
            return Err(err(
                hline,
                None,
                format!(
                    "unknown column '{name}' in the header (expected {})",
                    COLUMNS.join(", ")
                ),
            ));
        };
        if order.contains(&k) {
            return Err(err(hline, Some(name), "column named twice".into()));
        }
        order.push(k);
    }
    if let Some(missing) = (0..COLUMNS.len()).find(|k| !order.contains(k)) {
        let name = COLUMNS.get(missing).copied().unwrap_or("?");
        return Err(err(
            hline,
            None,
            format!("missing column {name} in the header"),
        ));
    }

    let mut points: Vec<TrajectoryPoint> = Vec::new();
    let mut last_line = hline;
    for (n, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != order.len() {
            return Err(err(
                n,
                None,
                format!(
                    "expected {} values ({}), found {}",
                    order.len(),
                    header,
                    fields.len()
                ),
            ));
        }
        let mut values = [0.0; 3];
        for (field, &k) in fields.iter().zip(order.iter()) {
            let column = COLUMNS.get(k).copied();
            let v: f64 = field
                .parse()
                .map_err(|_| err(n, column, format!("not a number: '{field}'")))?;
            if !v.is_finite() {
                return Err(err(n, column, format!("not finite: '{field}'")));
            }
            if let Some(slot) = values.get_mut(k) {
                *slot = v;
            }
        }
        let [t_s, ap_deg, rl_deg] = values;
        if t_s < 0.0 {
            return Err(err(n, Some("t_s"), format!("{t_s} is before 0")));
        }
        if t_s > MAX_T_S {
            return Err(err(
                n,
                Some("t_s"),
                format!("{t_s} is past the horizon of {MAX_T_S} s"),
            ));
        }
        if let Some(prev) = points.last()
            && t_s <= prev.t_s
        {
            return Err(err(
                n,
                Some("t_s"),
                format!(
                    "{t_s} is not after {} (line {last_line}): times must strictly increase",
                    prev.t_s
                ),
            ));
        }
        let angles = [ap_deg.to_radians(), rl_deg.to_radians()];
        envelope(t_s, angles).map_err(|why| err(n, None, why))?;
        if let Some(prev) = points.last() {
            let rate = bend_rate(prev, t_s, angles);
            if rate > MAX_BEND_RATE_RAD_PER_S {
                return Err(err(
                    n,
                    None,
                    format!(
                        "bends at {:.1} deg/s from line {last_line}, faster than the board's rate limit of {:.1} deg/s",
                        rate.to_degrees(),
                        MAX_BEND_RATE_RAD_PER_S.to_degrees()
                    ),
                ));
            }
        }
        points.push(TrajectoryPoint { t_s, angles });
        last_line = n;
    }
    if points.is_empty() {
        return Err(CsvError {
            file: file.to_owned(),
            line: None,
            column: None,
            message: "no data rows after the header".into(),
        });
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(text: &str) -> String {
        parse("traj.csv", text).unwrap_err().to_string()
    }

    #[test]
    fn reads_columns_in_any_order_with_comments() {
        let text = "# made by hand\n\nrl_deg, t_s ,ap_deg\n  # start\n0,0,0\n-5, 0.5, 10\n";
        let p = parse("traj.csv", text).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!(p[1].t_s, 0.5);
        assert!((p[1].angles[0] - 10f64.to_radians()).abs() < 1e-15);
        assert!((p[1].angles[1] + 5f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn a_bend_faster_than_the_boards_limit_names_its_line() {
        let head = "t_s,ap_deg,rl_deg\n";
        // 0 -> 60 deg in 1 ms: 60000 deg/s.
        assert_eq!(
            e(&format!("{head}0,0,0\n# c\n0.001,60,0\n")),
            "traj.csv:4: bends at 60000.0 deg/s from line 2, faster than the board's rate limit of 720.0 deg/s"
        );
        // At the limit in either plane is accepted, just past it is not.
        assert!(parse("t", &format!("{head}0,0,0\n1,719.9,-719.9\n")).is_ok());
        assert!(parse("t", &format!("{head}0,0,0\n1,0,-720.1\n")).is_err());
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let head = "t_s,ap_deg,rl_deg\n";
        assert_eq!(
            e(&format!("{head}0,0,0\n1,x,0\n")),
            "traj.csv:3: ap_deg: not a number: 'x'"
        );
        assert_eq!(
            e(&format!("{head}0,0,0\n1,0,inf\n")),
            "traj.csv:3: rl_deg: not finite: 'inf'"
        );
        assert_eq!(
            e(&format!("{head}0,0,0\n# c\n0,1,0\n")),
            "traj.csv:4: t_s: 0 is not after 0 (line 2): times must strictly increase"
        );
        assert_eq!(
            e(&format!("{head}0,0\n")),
            "traj.csv:2: expected 3 values (t_s,ap_deg,rl_deg), found 2"
        );
        assert_eq!(
            e(&format!("{head}-1,0,0\n")),
            "traj.csv:2: t_s: -1 is before 0"
        );
        assert_eq!(
            e("t_s,ap_deg\n0,0\n"),
            "traj.csv:1: missing column rl_deg in the header"
        );
        assert_eq!(
            e("t_s,ap_deg,rl_deg,x\n"),
            "traj.csv:1: unknown column 'x' in the header (expected t_s, ap_deg, rl_deg)"
        );
        assert_eq!(e("t_s,t_s,rl_deg\n"), "traj.csv:1: t_s: column named twice");
        assert_eq!(
            e("0,0,0\n"),
            "traj.csv:1: unknown column '0' in the header (expected t_s, ap_deg, rl_deg)"
        );
        assert_eq!(
            e("# only\n"),
            "traj.csv: empty: expected a header `t_s,ap_deg,rl_deg`"
        );
        assert_eq!(e(head), "traj.csv: no data rows after the header");
        for t in ["1e6", "1e9", "1.8e16", "3600.001"] {
            assert_eq!(
                e(&format!("{head}0,0,0\n{t},0,0\n")),
                format!(
                    "traj.csv:3: t_s: {} is past the horizon of 3600 s",
                    t.parse::<f64>().unwrap()
                )
            );
        }
        assert!(parse("traj.csv", &format!("{head}0,0,0\n3600,0,0\n")).is_ok());
    }

    #[test]
    fn envelope_hook_refuses_targets() {
        let env = bending_envelope(160f64.to_radians());
        let ok = "t_s,ap_deg,rl_deg\n0,0,0\n1,150,0\n2,100,100\n";
        assert!(parse_with("t.csv", ok, &env).is_ok());
        let bad = "t_s,ap_deg,rl_deg\n0,0,0\n1,120,120\n";
        let m = parse_with("t.csv", bad, &env).unwrap_err().to_string();
        assert!(
            m.starts_with("t.csv:3: target (120.000, 120.000) deg bends 169.706 deg"),
            "{m}"
        );
    }

    #[test]
    fn missing_file_is_named() {
        let m = read("/no/such/traj.csv").unwrap_err().to_string();
        assert!(m.starts_with("/no/such/traj.csv: cannot read:"), "{m}");
    }
}
