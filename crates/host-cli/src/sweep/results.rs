//! The results of a sweep: `results.jsonl` (one [`RunRecord`] per line, Table 1 whole) and
//! `results.csv` (one row per run: its settings, the varied parameters and Table 1's
//! figures), both written a run at a time, so a stopped sweep keeps what it did.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use super::run::{RunRecord, Status};

/// The figures of Table 1 in a CSV row, as `(column, JSON pointer into the table)`.
pub const TABLE_COLUMNS: [(&str, &str); 14] = [
    ("no_comp_position_mae_mm", "/no_comp/position_mae_mm"),
    ("no_comp_position_std_mm", "/no_comp/position_std_mm"),
    ("no_comp_angle_mae_deg", "/no_comp/angle_mae_deg"),
    ("no_comp_angle_std_deg", "/no_comp/angle_std_deg"),
    ("comp_position_mae_mm", "/comp/position_mae_mm"),
    ("comp_position_std_mm", "/comp/position_std_mm"),
    ("comp_angle_mae_deg", "/comp/angle_mae_deg"),
    ("comp_angle_std_deg", "/comp/angle_std_deg"),
    ("reduction_position_pct", "/reduction_pct/position"),
    ("reduction_angle_pct", "/reduction_pct/angle"),
    ("hysteresis_width_deg", "/hysteresis_width_deg"),
    ("hysteresis_width_comp_deg", "/hysteresis_width_comp_deg"),
    ("dead_zone_deg", "/dead_zone_deg"),
    ("dead_zone_comp_deg", "/dead_zone_comp_deg"),
];

/// A CSV field, quoted when it must be (RFC 4180).
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

fn json_cell(v: Option<&serde_json::Value>) -> String {
    match v {
        None | Some(serde_json::Value::Null) => String::new(),
        Some(serde_json::Value::String(s)) => s.clone(),
        Some(v) => v.to_string(),
    }
}

/// The CSV header for a sweep varying `varied`.
pub fn csv_header(varied: &[String]) -> Vec<String> {
    let mut h: Vec<String> = ["run", "variant", "seed", "compensator"]
        .into_iter()
        .map(String::from)
        .collect();
    h.extend(varied.iter().cloned());
    h.extend(["status", "error"].map(String::from));
    h.extend(TABLE_COLUMNS.iter().map(|(c, _)| (*c).to_owned()));
    h.extend(["simulated_s", "wall_s"].map(String::from));
    h
}

/// The CSV cells of `r` under [`csv_header`] of `varied`.
pub fn csv_row(r: &RunRecord, varied: &[String]) -> Vec<String> {
    let mut row = vec![
        r.run.to_string(),
        r.variant.to_string(),
        r.seed.to_string(),
        r.compensator.clone(),
    ];
    row.extend(varied.iter().map(|k| json_cell(r.params.get(k))));
    row.push(status_name(r.status).to_owned());
    row.push(r.error.clone().unwrap_or_default());
    for (_, pointer) in TABLE_COLUMNS {
        row.push(json_cell(r.table.as_ref().and_then(|t| t.pointer(pointer))));
    }
    row.push(json_cell(
        r.table.as_ref().and_then(|t| t.get("simulated_s")),
    ));
    row.push(r.wall_s.to_string());
    row
}

/// `ok`, `failed`, `interrupted`.
pub fn status_name(s: Status) -> &'static str {
    match s {
        Status::Ok => "ok",
        Status::Failed => "failed",
        Status::Interrupted => "interrupted",
    }
}

/// Writes `results.csv` and `results.jsonl` into a directory, a record at a time.
pub struct ResultsWriter {
    csv: BufWriter<File>,
    jsonl: BufWriter<File>,
    varied: Vec<String>,
    /// The two files.
    pub paths: (PathBuf, PathBuf),
}

impl ResultsWriter {
    /// Creates (or truncates) `dir/results.csv` and `dir/results.jsonl`; writes the CSV
    /// header.
    pub fn create(dir: &Path, varied: &[String]) -> std::io::Result<Self> {
        let (c, j) = (dir.join("results.csv"), dir.join("results.jsonl"));
        let mut csv = BufWriter::new(File::create(&c)?);
        let jsonl = BufWriter::new(File::create(&j)?);
        let header: Vec<String> = csv_header(varied).iter().map(|h| field(h)).collect();
        writeln!(csv, "{}", header.join(","))?;
        csv.flush()?;
        Ok(Self {
            csv,
            jsonl,
            varied: varied.to_vec(),
            paths: (c, j),
        })
    }

    /// Appends one record to both files and flushes them.
    pub fn write(&mut self, r: &RunRecord) -> std::io::Result<()> {
        let cells: Vec<String> = csv_row(r, &self.varied).iter().map(|c| field(c)).collect();
        writeln!(self.csv, "{}", cells.join(","))?;
        serde_json::to_writer(&mut self.jsonl, r)?;
        writeln!(self.jsonl)?;
        self.csv.flush()?;
        self.jsonl.flush()
    }
}

/// Reads `results.jsonl` (or the directory holding it). Errors name the file and line.
pub fn read(path: &Path) -> Result<Vec<RunRecord>, String> {
    let file = if path.is_dir() {
        path.join("results.jsonl")
    } else {
        path.to_path_buf()
    };
    let f = File::open(&file).map_err(|e| format!("{}: cannot read: {e}", file.display()))?;
    let mut out = Vec::new();
    for (i, line) in BufReader::new(f).lines().enumerate() {
        let line = line.map_err(|e| format!("{}:{}: {e}", file.display(), i + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        let r: RunRecord = serde_json::from_str(&line)
            .map_err(|e| format!("{}:{}: not a sweep record: {e}", file.display(), i + 1))?;
        out.push(r);
    }
    if out.is_empty() {
        return Err(format!("{}: no sweep records", file.display()));
    }
    Ok(out)
}

/// Whether `path` names sweep results (a `.jsonl` file, or a directory holding
/// `results.jsonl`) rather than an MCAP log.
pub fn is_results(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("jsonl"))
        || (path.is_dir() && path.join("results.jsonl").is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_are_quoted_when_they_must_be() {
        assert_eq!(field("plain"), "plain");
        assert_eq!(field("a,b"), "\"a,b\"");
        assert_eq!(field("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(field("two\nlines"), "\"two\nlines\"");
    }
}
