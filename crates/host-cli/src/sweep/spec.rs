//! The sweep file, read into the list of runs it stands for (see the [module docs](super)
//! for its keys). Every error names the file, the line and the key.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

use clap::Parser;
use firmware_sim::plant::PlantConfig;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use toml::{Spanned, Table, Value};

use super::tree;
use crate::cli::{Cli, Command, ExperimentArgs};

/// A bad sweep file: where and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}:{line}: {key}: {message}")]
pub struct SpecError {
    /// The sweep file as given.
    pub file: String,
    /// Line (from 1).
    pub line: usize,
    /// The key the error is about.
    pub key: String,
    /// Why.
    pub message: String,
}

/// Experiment options the sweep sets itself, so a sweep file may not.
const RESERVED: [&str; 11] = [
    "plant",
    "write_calibration",
    "calibration",
    "connect",
    "serial",
    "tracker",
    "out",
    "json",
    "no_progress",
    "live",
    "help",
];

type Options = BTreeMap<String, Spanned<Value>>;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    plant: Option<Spanned<String>>,
    calibration: Option<Spanned<String>>,
    calibration_file: Option<Spanned<String>>,
    seeds: Option<Spanned<Vec<Spanned<i64>>>>,
    logs: Option<bool>,
    #[serde(default)]
    experiment: Options,
    #[serde(default)]
    calibrate: Options,
    #[serde(default)]
    compensator: Vec<Spanned<Options>>,
    #[serde(default)]
    vary: Vec<Spanned<Vary>>,
    sample: Option<Spanned<Sample>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Vary {
    key: Spanned<String>,
    values: Option<Spanned<Vec<Spanned<Value>>>>,
    uniform: Option<Spanned<[f64; 2]>>,
    log_uniform: Option<Spanned<[f64; 2]>>,
    normal: Option<Spanned<[f64; 2]>>,
    integers: Option<Spanned<[i64; 2]>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Sample {
    count: u32,
    seed: u64,
}

/// Where a varied value goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Target {
    Plant,
    Experiment,
}

/// A distribution of a sampled parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Distribution {
    Uniform(f64, f64),
    LogUniform(f64, f64),
    Normal(f64, f64),
    Integers(i64, i64),
}

impl Distribution {
    fn draw(&self, rng: &mut Xoshiro256PlusPlus) -> Value {
        match *self {
            Self::Uniform(lo, hi) => Value::Float(lo + (hi - lo) * rng.random::<f64>()),
            Self::LogUniform(lo, hi) => {
                Value::Float((lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp())
            }
            Self::Normal(mean, std) => {
                let z: f64 = rng.sample(StandardNormal);
                Value::Float(mean + std * z)
            }
            Self::Integers(lo, hi) => Value::Integer(rng.random_range(lo..=hi)),
        }
    }
}

/// One varied parameter.
#[derive(Debug, Clone, PartialEq)]
struct Axis {
    /// As written: `plant.sheath.friction_coefficient`, `experiment.period_s`.
    key: String,
    target: Target,
    /// The key inside its target (`sheath.friction_coefficient`, `period_s`).
    path: String,
    /// Grid values, or a distribution.
    values: Option<Vec<Value>>,
    distribution: Option<Distribution>,
}

/// How each run's controller is calibrated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Calibration {
    /// The paper's nominal parameters, no identification (the default of `--calibration`).
    Paper,
    /// A calibration file's text, read when the sweep file was.
    File {
        /// The file as given.
        name: String,
        /// Its text.
        text: String,
    },
    /// `zeroslack calibrate` on each run's plant first, with these options.
    Identify {
        /// Options of `zeroslack calibrate` (`--iterations=3`).
        args: Vec<String>,
    },
}

impl Calibration {
    /// `paper`, `file NAME`, `identify`.
    pub fn label(&self) -> String {
        match self {
            Self::Paper => "paper".to_owned(),
            Self::File { name, .. } => format!("file {name}"),
            Self::Identify { .. } => "identify".to_owned(),
        }
    }
}

/// Everything one run needs, self-contained (a Dask task carries it as JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Run index in the sweep, from 0.
    pub run: u32,
    /// Variant (grid point and sample) index, from 0.
    pub variant: u32,
    /// The run's seed (one of the sweep's `seeds`).
    pub seed: i64,
    /// Name of the compensator compared.
    pub compensator: String,
    /// The varied parameters' values, by key as written in the sweep file.
    pub params: BTreeMap<String, serde_json::Value>,
    /// The seed given to each of the plant's noise generators, by plant key.
    pub seeds: BTreeMap<String, i64>,
    /// The run's whole plant file.
    pub plant_toml: String,
    /// Options of `zeroslack experiment` (`--period-s=4`), without the board's.
    pub experiment_args: Vec<String>,
    /// The controller's calibration.
    pub calibration: Calibration,
    /// Where to keep the run's MCAP log (relative: in the sweep's output directory); `None`:
    /// not kept.
    pub log: Option<PathBuf>,
}

impl RunSpec {
    /// The experiment's arguments, parsed by the command line's own parser.
    pub fn experiment(&self) -> Result<ExperimentArgs, String> {
        parse_experiment(&self.experiment_args)
    }

    /// The run's plant, checked by the plant file's validator.
    pub fn plant(&self) -> Result<PlantConfig, String> {
        PlantConfig::from_toml_str(&self.plant_toml, &format!("run {} plant", self.run))
            .map_err(|e| e.to_string())
    }
}

/// A sweep file read: its runs and what it varies.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// The file as given.
    pub file: String,
    /// Every run, in order.
    pub runs: Vec<RunSpec>,
    /// The varied keys, in the file's order.
    pub varied: Vec<String>,
    /// Compensator names, in order.
    pub compensators: Vec<String>,
    /// Whether the file asks for each run's log.
    pub logs: bool,
}

fn line_of(text: &str, offset: usize) -> usize {
    text.get(..offset)
        .map_or(1, |t| t.matches('\n').count() + 1)
}

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(
        &self,
        span: std::ops::Range<usize>,
        key: &str,
        message: impl Into<String>,
    ) -> SpecError {
        SpecError {
            file: self.file.to_owned(),
            line: line_of(self.text, span.start),
            key: key.to_owned(),
            message: message.into(),
        }
    }
}

/// `--name=value` for a TOML value (lists joined by commas, `true` a bare flag, `false`
/// nothing).
fn flag(name: &str, value: &Value) -> Result<Option<OsString>, String> {
    let long = name.replace('_', "-");
    let scalar = |v: &Value| match v {
        Value::String(s) => Ok(s.clone()),
        Value::Integer(i) => Ok(i.to_string()),
        Value::Float(f) => Ok(f.to_string()),
        other => Err(format!(
            "expected a string or a number, got {}",
            other.type_str()
        )),
    };
    match value {
        Value::Boolean(true) => Ok(Some(OsString::from(format!("--{long}")))),
        Value::Boolean(false) => Ok(None),
        Value::Array(items) => {
            let parts = items.iter().map(scalar).collect::<Result<Vec<_>, _>>()?;
            Ok(Some(OsString::from(format!(
                "--{long}={}",
                parts.join(",")
            ))))
        }
        v => Ok(Some(OsString::from(format!("--{long}={}", scalar(v)?)))),
    }
}

/// `args` with `flag` in place of any earlier value of the same option: a varied or a
/// compensator's option replaces the `[experiment]` one.
fn with_flag(args: &mut Vec<String>, flag: String) {
    let name = flag.split('=').next().unwrap_or(&flag).to_owned();
    args.retain(|a| a.split('=').next() != Some(name.as_str()));
    args.push(flag);
}

/// The first line of a clap error, without `error: `.
fn clap_line(e: &clap::Error) -> String {
    let text = e.to_string();
    let first = text.split("\n\n").next().unwrap_or(&text).trim();
    first
        .strip_prefix("error: ")
        .unwrap_or(first)
        .lines()
        .map(str::trim)
        .collect::<Vec<_>>()
        .join(" ")
}

/// The options of `zeroslack experiment` a sweep may set, named as in a sweep file
/// (`period_s`).
fn experiment_options() -> Vec<String> {
    use clap::CommandFactory;
    let cli = Cli::command();
    cli.get_subcommands()
        .filter(|c| c.get_name() == "experiment")
        .flat_map(|c| {
            c.get_arguments()
                .filter_map(|a| a.get_long())
                .map(|l| l.replace('-', "_"))
        })
        .filter(|n| !RESERVED.contains(&n.as_str()))
        .collect()
}

fn parse_experiment(args: &[String]) -> Result<ExperimentArgs, String> {
    let argv = ["zeroslack", "experiment"]
        .into_iter()
        .map(String::from)
        .chain(args.iter().cloned());
    match Cli::try_parse_from(argv) {
        Ok(Cli {
            command: Command::Experiment(a),
        }) => Ok(a),
        Ok(_) => Err("not the options of `zeroslack experiment`".to_owned()),
        Err(e) => Err(clap_line(&e)),
    }
}

/// Checks that `args` parse as `zeroslack calibrate` options (with a placeholder output).
fn check_calibrate(args: &[String]) -> Result<(), String> {
    let argv = ["zeroslack", "calibrate", "--write-calibration=x.toml"]
        .into_iter()
        .map(String::from)
        .chain(args.iter().cloned());
    Cli::try_parse_from(argv)
        .map(|_| ())
        .map_err(|e| clap_line(&e))
}

impl Ctx<'_> {
    /// The options of a table as flags, each checked alone by `check`.
    fn flags(
        &self,
        section: &str,
        options: &Options,
        check: &dyn Fn(&[String]) -> Result<(), String>,
    ) -> Result<Vec<String>, SpecError> {
        let mut out = Vec::new();
        for (name, value) in options {
            let key = format!("{section}.{name}");
            if RESERVED.contains(&name.as_str()) {
                return Err(self.err(value.span(), &key, "set by the sweep itself"));
            }
            let f = flag(name, value.get_ref()).map_err(|m| self.err(value.span(), &key, m))?;
            if let Some(f) = f {
                let f = f.to_string_lossy().into_owned();
                check(std::slice::from_ref(&f)).map_err(|m| self.err(value.span(), &key, m))?;
                out.push(f);
            }
        }
        Ok(out)
    }
}

fn experiment_check(args: &[String]) -> Result<(), String> {
    parse_experiment(args).map(|_| ())
}

fn json_of(v: &Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

/// `splitmix64` of the run's seed and the key's FNV-1a hash, kept below 2^53 so JSON
/// readers keep it exact: each noise generator of the plant gets its own seed.
fn derive_seed(seed: i64, key: &str) -> i64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in key.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
    }
    let mut z = (seed as u64) ^ h;
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z & ((1 << 53) - 1)) as i64
}

fn base_tree(plant: &PlantConfig) -> Result<Table, String> {
    let text = plant.to_toml().map_err(|e| e.to_string())?;
    text.parse::<Table>().map_err(|e| e.to_string())
}

impl Sweep {
    /// Reads a sweep file; relative paths in it are relative to its directory.
    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SpecError {
            file: file.clone(),
            line: 1,
            key: "-".to_owned(),
            message: format!("cannot read: {e}"),
        })?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::parse(&text, &file, &dir)
    }

    /// Parses a sweep file's text; `file` names it in errors, `dir` anchors its relative
    /// paths.
    pub fn parse(text: &str, file: &str, dir: &Path) -> Result<Self, SpecError> {
        let cx = Ctx { file, text };
        let f: File = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            let message = e.message().trim().to_owned();
            let key = text
                .get(span.clone())
                .map(|s| s.trim().to_owned())
                .filter(|s| !s.is_empty() && s.len() < 80)
                .unwrap_or_else(|| "-".to_owned());
            cx.err(span, &key, message)
        })?;

        // The base plant, written out whole so every key is in the tree.
        let plant = match &f.plant {
            Some(p) => {
                let full = dir.join(p.get_ref());
                PlantConfig::load(&full).map_err(|e| cx.err(p.span(), "plant", e.to_string()))?
            }
            None => PlantConfig::default(),
        };
        let base = base_tree(&plant).map_err(|m| cx.err(0..0, "plant", m))?;

        let calibration = match (&f.calibration, &f.calibration_file) {
            (Some(c), Some(_)) => {
                return Err(cx.err(
                    c.span(),
                    "calibration",
                    "give calibration or calibration_file, not both",
                ));
            }
            (_, Some(p)) => {
                let full = dir.join(p.get_ref());
                let text = std::fs::read_to_string(&full).map_err(|e| {
                    cx.err(
                        p.span(),
                        "calibration_file",
                        format!("{}: {e}", full.display()),
                    )
                })?;
                let name = full.display().to_string();
                crate::calibration_file::parse(&name, &text)
                    .map_err(|e| cx.err(p.span(), "calibration_file", e.message))?;
                Calibration::File { name, text }
            }
            (Some(c), None) => match c.get_ref().as_str() {
                "paper" | "none" => Calibration::Paper,
                "identify" => Calibration::Identify {
                    args: cx.flags("calibrate", &f.calibrate, &check_calibrate)?,
                },
                other => {
                    return Err(cx.err(
                        c.span(),
                        "calibration",
                        format!("'{other}': expected paper, none or identify (or calibration_file = \"FILE\")"),
                    ));
                }
            },
            (None, None) => Calibration::Paper,
        };
        if !f.calibrate.is_empty() && !matches!(calibration, Calibration::Identify { .. }) {
            let span = f.calibrate.values().next().map_or(0..0, Spanned::span);
            return Err(cx.err(
                span,
                "calibrate",
                "options of `zeroslack calibrate` need calibration = \"identify\"",
            ));
        }

        let base_args = cx.flags("experiment", &f.experiment, &experiment_check)?;
        parse_experiment(&base_args).map_err(|m| cx.err(0..0, "experiment", m))?;

        let mut compensators = Vec::new();
        for c in &f.compensator {
            let mut options = c.get_ref().clone();
            let name = match options.remove("name") {
                Some(n) => match n.get_ref() {
                    Value::String(s) if !s.trim().is_empty() => s.clone(),
                    _ => {
                        return Err(cx.err(
                            n.span(),
                            "compensator.name",
                            "must be a non-empty string",
                        ));
                    }
                },
                None => {
                    return Err(cx.err(
                        c.span(),
                        "compensator",
                        "each [[compensator]] needs a name",
                    ));
                }
            };
            if compensators.iter().any(|(n, _)| *n == name) {
                return Err(cx.err(c.span(), "compensator.name", format!("'{name}' twice")));
            }
            let flags = cx.flags("compensator", &options, &experiment_check)?;
            compensators.push((name, flags));
        }
        if compensators.is_empty() {
            compensators.push(("paper".to_owned(), Vec::new()));
        }

        let seeds: Vec<i64> = match &f.seeds {
            Some(s) if s.get_ref().is_empty() => {
                return Err(cx.err(s.span(), "seeds", "needs at least one seed"));
            }
            Some(s) => s.get_ref().iter().map(|v| *v.get_ref()).collect(),
            None => vec![1],
        };
        if let Some(neg) = f
            .seeds
            .iter()
            .flat_map(|s| s.get_ref())
            .find(|v| *v.get_ref() < 0)
        {
            return Err(cx.err(neg.span(), "seeds", "seeds are 0 or more"));
        }

        let axes = f
            .vary
            .iter()
            .map(|v| cx.axis(v, &base, &base_args))
            .collect::<Result<Vec<_>, _>>()?;
        if let Some(dup) = axes
            .iter()
            .enumerate()
            .find(|(i, a)| axes.iter().take(*i).any(|b| b.key == a.key))
        {
            let span = f.vary.get(dup.0).map_or(0..0, |v| v.get_ref().key.span());
            return Err(cx.err(span, &dup.1.key, "varied twice"));
        }
        let sampled = axes.iter().any(|a| a.distribution.is_some());
        let samples: Vec<Vec<Value>> = match (&f.sample, sampled) {
            (Some(s), true) => {
                let Sample { count, seed } = *s.get_ref();
                if count == 0 {
                    return Err(cx.err(s.span(), "sample.count", "must be at least 1"));
                }
                let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
                (0..count)
                    .map(|_| {
                        axes.iter()
                            .filter_map(|a| a.distribution.map(|d| d.draw(&mut rng)))
                            .collect()
                    })
                    .collect()
            }
            (None, true) => {
                let span = f
                    .vary
                    .iter()
                    .find(|v| v.get_ref().values.is_none())
                    .map_or(0..0, |v| v.span());
                return Err(cx.err(
                    span,
                    "sample",
                    "a sampled parameter needs [sample] count and seed",
                ));
            }
            (Some(s), false) => {
                return Err(cx.err(
                    s.span(),
                    "sample",
                    "no parameter is sampled (give uniform, log_uniform, normal or integers)",
                ));
            }
            (None, false) => vec![Vec::new()],
        };

        // Grid points: the product of the grid axes, the first varying slowest.
        let mut grid: Vec<Vec<Value>> = vec![Vec::new()];
        for a in axes.iter().filter_map(|a| a.values.as_ref()) {
            grid = grid
                .iter()
                .flat_map(|point| {
                    a.iter().map(move |v| {
                        let mut p = point.clone();
                        p.push(v.clone());
                        p
                    })
                })
                .collect();
        }
        let logs = f.logs.unwrap_or(false);
        let seed_keys = tree::seed_keys(&base);
        let mut runs = Vec::new();
        let mut variant = 0u32;
        for point in &grid {
            for drawn in &samples {
                let (mut gi, mut si) = (point.iter(), drawn.iter());
                let values: Vec<(&Axis, Value)> = axes
                    .iter()
                    .filter_map(|a| {
                        let v = if a.values.is_some() {
                            gi.next()
                        } else {
                            si.next()
                        };
                        v.map(|v| (a, v.clone()))
                    })
                    .collect();
                for &seed in &seeds {
                    for (name, comp_flags) in &compensators {
                        let run = u32::try_from(runs.len()).unwrap_or(u32::MAX);
                        runs.push(build_run(
                            run,
                            variant,
                            seed,
                            name,
                            comp_flags,
                            &values,
                            &base,
                            &base_args,
                            &seed_keys,
                            &calibration,
                        ));
                    }
                }
                variant += 1;
            }
        }
        Ok(Self {
            file: file.to_owned(),
            runs,
            varied: axes.iter().map(|a| a.key.clone()).collect(),
            compensators: compensators.into_iter().map(|(n, _)| n).collect(),
            logs,
        })
    }
}

#[allow(clippy::too_many_arguments)]
fn build_run(
    run: u32,
    variant: u32,
    seed: i64,
    compensator: &str,
    comp_flags: &[String],
    values: &[(&Axis, Value)],
    base: &Table,
    base_args: &[String],
    seed_keys: &[String],
    calibration: &Calibration,
) -> RunSpec {
    let mut plant = base.clone();
    let mut seeds = BTreeMap::new();
    for k in seed_keys {
        let s = derive_seed(seed, k);
        if tree::set(&mut plant, k, Value::Integer(s)).is_ok() {
            seeds.insert(k.clone(), s);
        }
    }
    let mut args = base_args.to_vec();
    for f in comp_flags {
        with_flag(&mut args, f.clone());
    }
    let mut params = BTreeMap::new();
    let mut problems = Vec::new();
    for (axis, value) in values {
        params.insert(axis.key.clone(), json_of(value));
        match axis.target {
            Target::Plant => {
                if let Err(e) = tree::set(&mut plant, &axis.path, value.clone()) {
                    problems.push(e);
                }
                if let (Some(s), Value::Integer(i)) = (seeds.get_mut(&axis.path), value) {
                    *s = *i;
                }
            }
            Target::Experiment => match flag(&axis.path, value) {
                Ok(Some(f)) => with_flag(&mut args, f.to_string_lossy().into_owned()),
                Ok(None) => {}
                Err(e) => problems.push(format!("{}: {e}", axis.key)),
            },
        }
    }
    let plant_toml = if problems.is_empty() {
        toml::to_string(&plant).unwrap_or_default()
    } else {
        // Recorded as the run's failure when it runs.
        format!("# invalid: {}\n", problems.join("; "))
    };
    RunSpec {
        run,
        variant,
        seed,
        compensator: compensator.to_owned(),
        params,
        seeds,
        plant_toml,
        experiment_args: args,
        calibration: calibration.clone(),
        log: None,
    }
}

impl Ctx<'_> {
    fn axis(
        &self,
        v: &Spanned<Vary>,
        base: &Table,
        base_args: &[String],
    ) -> Result<Axis, SpecError> {
        let vary = v.get_ref();
        let key = vary.key.get_ref().trim().to_owned();
        let kspan = vary.key.span();
        let (target, path) = if let Some(p) = key.strip_prefix("plant.") {
            (Target::Plant, p.to_owned())
        } else if let Some(p) = key.strip_prefix("experiment.") {
            (Target::Experiment, p.to_owned())
        } else {
            return Err(self.err(
                kspan,
                &key,
                "a varied key starts with plant. or experiment.",
            ));
        };
        // A key that does not exist is the key line's fault; a bad value its own line's.
        match target {
            Target::Experiment if RESERVED.contains(&path.as_str()) => {
                return Err(self.err(kspan, &key, "set by the sweep itself"));
            }
            Target::Experiment => {
                let known = experiment_options();
                if !known.contains(&path) {
                    return Err(self.err(
                        kspan,
                        &key,
                        format!(
                            "not an option of `zeroslack experiment` (options: {})",
                            known.join(", ")
                        ),
                    ));
                }
            }
            Target::Plant => {
                tree::slot(&mut base.clone(), &path)
                    .map_err(|m| self.err(kspan.clone(), &key, m))?;
            }
        }
        let given = [
            vary.values.is_some(),
            vary.uniform.is_some(),
            vary.log_uniform.is_some(),
            vary.normal.is_some(),
            vary.integers.is_some(),
        ]
        .iter()
        .filter(|b| **b)
        .count();
        if given != 1 {
            return Err(self.err(
                v.span(),
                &key,
                "give exactly one of values, uniform, log_uniform, normal, integers",
            ));
        }
        // Each value alone on the base must pass the plant's validator or the command line's
        // parser: a value the file names that cannot run is a bad file, not a failed run.
        let check = |value: &Value, span: std::ops::Range<usize>| -> Result<(), SpecError> {
            match target {
                Target::Plant => {
                    let mut t = base.clone();
                    tree::set(&mut t, &path, value.clone())
                        .map_err(|m| self.err(span.clone(), &key, m))?;
                    let text = toml::to_string(&t)
                        .map_err(|e| self.err(span.clone(), &key, e.to_string()))?;
                    PlantConfig::from_toml_str(&text, "plant")
                        .map(|_| ())
                        .map_err(|e| self.err(span, &key, e.to_string()))
                }
                Target::Experiment => {
                    let f = flag(&path, value).map_err(|m| self.err(span.clone(), &key, m))?;
                    let mut args = base_args.to_vec();
                    if let Some(f) = f {
                        with_flag(&mut args, f.to_string_lossy().into_owned());
                    }
                    parse_experiment(&args)
                        .map(|_| ())
                        .map_err(|m| self.err(span, &key, m))
                }
            }
        };
        let range =
            |r: &Spanned<[f64; 2]>, what: &str, positive: bool| -> Result<(f64, f64), SpecError> {
                let [a, b] = *r.get_ref();
                if !(a.is_finite() && b.is_finite())
                    || (what != "normal" && a > b)
                    || (positive && a <= 0.0)
                {
                    let rule = match what {
                        "normal" => "[mean, std] with finite values",
                        "log_uniform" => "[lo, hi] with 0 < lo <= hi",
                        _ => "[lo, hi] with finite lo <= hi",
                    };
                    return Err(self.err(r.span(), &key, format!("{what} must be {rule}")));
                }
                if what == "normal" && b < 0.0 {
                    return Err(self.err(r.span(), &key, "normal's std must be 0 or more"));
                }
                // Both ends must be valid values.
                if what != "normal" {
                    check(&Value::Float(a), r.span())?;
                    check(&Value::Float(b), r.span())?;
                }
                Ok((a, b))
            };
        let mut values = None;
        let mut distribution = None;
        if let Some(vals) = &vary.values {
            if vals.get_ref().is_empty() {
                return Err(self.err(vals.span(), &key, "values is empty"));
            }
            for val in vals.get_ref() {
                check(val.get_ref(), val.span())?;
            }
            values = Some(vals.get_ref().iter().map(|v| v.get_ref().clone()).collect());
        } else if let Some(r) = &vary.uniform {
            let (a, b) = range(r, "uniform", false)?;
            distribution = Some(Distribution::Uniform(a, b));
        } else if let Some(r) = &vary.log_uniform {
            let (a, b) = range(r, "log_uniform", true)?;
            distribution = Some(Distribution::LogUniform(a, b));
        } else if let Some(r) = &vary.normal {
            let (a, b) = range(r, "normal", false)?;
            check(&Value::Float(a), r.span())?;
            distribution = Some(Distribution::Normal(a, b));
        } else if let Some(r) = &vary.integers {
            let [a, b] = *r.get_ref();
            if a > b {
                return Err(self.err(r.span(), &key, "integers must be [lo, hi] with lo <= hi"));
            }
            check(&Value::Integer(a), r.span())?;
            check(&Value::Integer(b), r.span())?;
            distribution = Some(Distribution::Integers(a, b));
        }
        Ok(Axis {
            key,
            target,
            path,
            values,
            distribution,
        })
    }
}
