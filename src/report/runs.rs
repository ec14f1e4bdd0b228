//! Reading run folders (see the run-folder contract in the README): `metrics.csv`,
//! `final_eval.csv`, `done.json`. Every parse error names the file and the line, and a
//! bad run is set aside (with that message) instead of stopping the report.

use crate::error::{Error, Result};
use crate::eval::EpisodeOutcome;
use crate::run_dir;
use std::path::{Path, PathBuf};

use crate::run_dir::{metrics_header, parse_run_name, Done, Metric, MetricsRow};

impl Metric {
    /// Axis label with the unit.
    pub fn label(self) -> &'static str {
        match self {
            Metric::TrainReturn => "mean training episode return (reward units)",
            Metric::TrainLength => "mean training episode length (control steps)",
            Metric::TrainSuccess => "training success rate (%)",
            Metric::EvalReturn => "mean evaluation return (reward units)",
            Metric::EvalSteps => "mean evaluation episode length (control steps)",
            Metric::EvalSuccess => "evaluation success rate (%)",
            Metric::ActorLoss => "actor loss",
            Metric::QfLoss => "critic (Q) loss",
            Metric::Alpha => "entropy coefficient alpha",
            Metric::Sps => "env steps per second",
        }
    }

    /// Short title used in plot captions.
    pub fn title(self) -> &'static str {
        match self {
            Metric::TrainReturn => "Training episode return",
            Metric::TrainLength => "Training episode length",
            Metric::TrainSuccess => "Training success rate",
            Metric::EvalReturn => "Evaluation return",
            Metric::EvalSteps => "Evaluation episode length",
            Metric::EvalSuccess => "Evaluation success rate",
            Metric::ActorLoss => "Actor loss",
            Metric::QfLoss => "Critic loss",
            Metric::Alpha => "Entropy coefficient",
            Metric::Sps => "Throughput",
        }
    }

    /// Rates are stored as fractions and shown as percentages.
    pub fn is_rate(self) -> bool {
        matches!(self, Metric::TrainSuccess | Metric::EvalSuccess)
    }
}

/// One run folder, read.
#[derive(Clone, Debug)]
pub struct RunData {
    /// Folder name, `<algo>-s<seed>`.
    pub name: String,
    pub algo: String,
    pub seed: u64,
    pub dir: PathBuf,
    pub metrics: Vec<MetricsRow>,
    /// Training episodes per evaluation period (`train.eval_every_episodes` of the run's
    /// config.toml; [`DEFAULT_EVAL_EVERY`] when the file does not say).
    pub eval_every: u64,
    /// Outcomes of the final deterministic evaluation, when the run got that far.
    pub final_eval: Option<Vec<EpisodeOutcome>>,
    pub done: Option<Done>,
}

/// The study's evaluation period, episodes.
pub const DEFAULT_EVAL_EVERY: u64 = 25;

impl RunData {
    /// The evaluation period a row belongs to, as its nominal episode: evaluations run
    /// once the episode count reaches a multiple of `eval_every`, and several worlds can
    /// finish episodes in one step, so row episodes overshoot (32, 56, ...) differently per
    /// seed; flooring maps them back onto the shared grid (25, 50, ...).
    pub fn period_episode(&self, row: &MetricsRow) -> u64 {
        let p = self.eval_every.max(1);
        row.episode / p * p
    }

    /// (episodes, environment steps, wall time s) at the end of the run: from
    /// done.json, else the last metrics row, else zeros.
    fn totals(&self) -> (u64, u64, f64) {
        match (&self.done, self.metrics.last()) {
            (Some(d), _) => (d.episodes, d.env_steps, d.wall_time_s),
            (None, Some(r)) => (r.episode, r.env_steps, r.wall_time_s),
            (None, None) => (0, 0, 0.0),
        }
    }

    /// Episodes trained.
    pub fn episodes(&self) -> u64 {
        self.totals().0
    }

    /// Environment steps taken.
    pub fn env_steps(&self) -> u64 {
        self.totals().1
    }

    /// Wall time of the run, s.
    pub fn wall_time_s(&self) -> f64 {
        self.totals().2
    }
}

/// A run folder left out of the report, and why (a one-line message with the path).
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    /// The run folder.
    pub path: PathBuf,
    /// Why it was left out.
    pub reason: String,
}

/// All runs found under an experiment folder.
#[derive(Clone, Debug, Default)]
pub struct RunSet {
    /// Readable runs, sorted by algorithm then seed.
    pub runs: Vec<RunData>,
    /// Run folders that could not be used.
    pub skipped: Vec<Skipped>,
    /// Problems that did not exclude a run (e.g. an unreadable final_eval.csv).
    pub warnings: Vec<String>,
}

fn bad(path: &Path, line: usize, reason: impl std::fmt::Display) -> Error {
    Error::Run {
        path: path.to_path_buf(),
        reason: format!("line {line}: {reason}"),
    }
}

/// Split CSV text into (line number, fields). The files here never quote fields.
fn csv_lines(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r').split(',').collect()))
}

/// The positions of the `required` columns of CSV `text` and its rows, each checked to
/// have as many fields as the header (line numbers for errors).
type Table<'t> = (Vec<usize>, Vec<(usize, Vec<&'t str>)>);

fn csv_table<'t>(path: &Path, text: &'t str, required: &[&str]) -> Result<Table<'t>> {
    let mut lines = csv_lines(text);
    let Some((_, header)) = lines.next() else {
        return Err(bad(path, 1, "file is empty (no header)"));
    };
    let pos = column_positions(path, &header, required)?;
    let rows = lines
        .map(|(line, fields)| {
            if fields.len() == header.len() {
                Ok((line, fields))
            } else {
                Err(bad(
                    path,
                    line,
                    format!(
                        "expected {} fields, got {} (truncated or malformed row)",
                        header.len(),
                        fields.len()
                    ),
                ))
            }
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((pos, rows))
}

/// Map required column names to their positions in `header`.
fn column_positions(path: &Path, header: &[&str], required: &[&str]) -> Result<Vec<usize>> {
    required
        .iter()
        .map(|name| {
            header
                .iter()
                .position(|h| h.trim() == *name)
                .ok_or_else(|| bad(path, 1, format!("header lacks column `{name}`")))
        })
        .collect()
}

fn parse_opt_f64(path: &Path, line: usize, col: &str, s: &str) -> Result<Option<f64>> {
    let s = s.trim();
    if s.is_empty() {
        return Ok(None);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(Some(v)),
        Ok(v) => Err(bad(
            path,
            line,
            format!("`{col}` is {v}, not a finite number"),
        )),
        Err(_) => Err(bad(path, line, format!("`{col}` = {s:?} is not a number"))),
    }
}

fn parse_u64(path: &Path, line: usize, col: &str, s: &str) -> Result<u64> {
    s.trim().parse().map_err(|_| {
        bad(
            path,
            line,
            format!("`{col}` = {:?} is not a count", s.trim()),
        )
    })
}

/// Parse the text of a `metrics.csv` (`path` names it in errors). Columns are found by
/// name, so extra columns are allowed; every row must have as many fields as the header
/// and episodes must increase.
pub fn parse_metrics_csv(path: &Path, text: &str) -> Result<Vec<MetricsRow>> {
    let (pos, lines) = csv_table(path, text, &metrics_header())?;
    let mut rows: Vec<MetricsRow> = Vec::new();
    for (line, fields) in lines {
        let episode = parse_u64(path, line, "episode", fields[pos[0]])?;
        let env_steps = parse_u64(path, line, "env_steps", fields[pos[1]])?;
        let wall_time_s = parse_opt_f64(path, line, "wall_time_s", fields[pos[2]])?
            .ok_or_else(|| bad(path, line, "`wall_time_s` is empty"))?;
        let mut row = MetricsRow::new(episode, env_steps, wall_time_s);
        for (k, m) in Metric::ALL.into_iter().enumerate() {
            row.set(
                m,
                parse_opt_f64(path, line, m.column(), fields[pos[3 + k]])?,
            );
        }
        if let Some(prev) = rows.last() {
            if episode <= prev.episode {
                return Err(bad(
                    path,
                    line,
                    format!("episode {episode} does not follow episode {}", prev.episode),
                ));
            }
        }
        rows.push(row);
    }
    Ok(rows)
}

/// Read a run's `metrics.csv`.
pub fn read_metrics_csv(path: &Path) -> Result<Vec<MetricsRow>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io("read", path, e))?;
    parse_metrics_csv(path, &text)
}

fn parse_flag(path: &Path, line: usize, col: &str, s: &str) -> Result<bool> {
    match s.trim() {
        "1" | "true" => Ok(true),
        "0" | "false" => Ok(false),
        other => Err(bad(
            path,
            line,
            format!("`{col}` = {other:?} is not 0 or 1"),
        )),
    }
}

/// Parse the text of a `final_eval.csv` (columns found by name, as in
/// `parse_metrics_csv`; the format of `eval::write_outcomes_csv`).
pub fn parse_outcomes_csv(path: &Path, text: &str) -> Result<Vec<EpisodeOutcome>> {
    const COLS: [&str; 8] = crate::run_dir::FINAL_EVAL_COLUMNS;
    let (pos, lines) = csv_table(path, text, &COLS)?;
    let mut out = Vec::new();
    for (line, fields) in lines {
        let num = |k: usize| -> Result<f32> {
            parse_opt_f64(path, line, COLS[k], fields[pos[k]])?
                .map(|v| v as f32)
                .ok_or_else(|| bad(path, line, format!("`{}` is empty", COLS[k])))
        };
        out.push(EpisodeOutcome {
            episode: parse_u64(path, line, COLS[0], fields[pos[0]])? as usize,
            success: parse_flag(path, line, COLS[1], fields[pos[1]])?,
            steps: parse_u64(path, line, COLS[2], fields[pos[2]])? as usize,
            episode_return: num(3)?,
            distance_mm: num(4)?,
            rotation_deg: num(5)?,
            collided: parse_flag(path, line, COLS[6], fields[pos[6]])?,
            unstable: parse_flag(path, line, COLS[7], fields[pos[7]])?,
            // The report reads the common columns; a task's own are for `eval`'s reader.
            task: Default::default(),
        });
    }
    Ok(out)
}

/// Read a `final_eval.csv`.
pub fn read_outcomes_csv(path: &Path) -> Result<Vec<EpisodeOutcome>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io("read", path, e))?;
    parse_outcomes_csv(path, &text)
}

/// Read `done.json`, `None` when absent.
pub fn read_done(dir: &Path) -> Result<Option<Done>> {
    Done::read(dir)
}

/// The keys the report reads of a run's `config.toml`, read loosely (only these) so the
/// report does not depend on the config's other sections.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunConfigKeys {
    /// `train.eval_every_episodes`.
    pub eval_every: Option<u64>,
    /// `agent.algo`.
    pub algo: Option<String>,
    /// `seed`, the run's root seed.
    pub seed: Option<u64>,
}

/// [`RunConfigKeys`] of the run in `dir`; all `None` without a `config.toml`.
pub fn read_run_config_keys(dir: &Path) -> Result<RunConfigKeys> {
    let path = dir.join(run_dir::CONFIG);
    if !path.is_file() {
        return Ok(RunConfigKeys::default());
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io("read", &path, e))?;
    let table: toml::Table = toml::from_str(&text).map_err(|e| Error::ConfigParse {
        path: path.display().to_string(),
        message: e.message().to_string(),
    })?;
    let eval_every = match table
        .get("train")
        .and_then(|t| t.get("eval_every_episodes"))
    {
        None => None,
        Some(toml::Value::Integer(n)) if *n > 0 => Some(*n as u64),
        Some(v) => {
            return Err(Error::Run {
                path,
                reason: format!("train.eval_every_episodes = {v} is not a positive integer"),
            })
        }
    };
    let algo = table
        .get("agent")
        .and_then(|t| t.get("algo"))
        .and_then(toml::Value::as_str)
        .map(str::to_string);
    let seed = match table.get("seed") {
        Some(toml::Value::Integer(n)) => u64::try_from(*n).ok(),
        _ => None,
    };
    Ok(RunConfigKeys {
        eval_every,
        algo,
        seed,
    })
}

/// Read one run folder. Returns the run and warnings about optional parts (final eval,
/// config) that could not be read; fails when `metrics.csv` is missing or malformed.
pub fn load_run(dir: &Path) -> Result<(RunData, Vec<String>)> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let metrics_path = dir.join(run_dir::METRICS);
    if !metrics_path.is_file() {
        return Err(Error::Run {
            path: metrics_path,
            reason: "missing".into(),
        });
    }
    let metrics = read_metrics_csv(&metrics_path)?;
    let mut warnings = Vec::new();
    let keys = read_run_config_keys(dir).unwrap_or_else(|e| {
        warnings.push(format!("{e} (assuming {DEFAULT_EVAL_EVERY} episodes)"));
        RunConfigKeys::default()
    });
    let eval_every = keys.eval_every.unwrap_or(DEFAULT_EVAL_EVERY);
    // An experiment names its folders `<algo>-s<seed>`; any other folder (train's
    // default `<algo>-s<seed>-<UTC time>`, or an `--out` of the user's) is named by the
    // config it saved.
    let (algo, seed) = parse_run_name(&name)
        .or_else(|| keys.algo.zip(keys.seed))
        .ok_or_else(|| Error::Run {
            path: dir.to_path_buf(),
            reason: "folder name is not <algorithm>-s<seed> and it has no config.toml naming them"
                .into(),
        })?;
    let done = match read_done(dir) {
        Ok(d) => d,
        Err(e) => {
            warnings.push(e.to_string());
            None
        }
    };
    let eval_path = dir.join(run_dir::FINAL_EVAL_CSV);
    let final_eval = if eval_path.is_file() {
        match read_outcomes_csv(&eval_path) {
            Ok(o) => Some(o),
            Err(e) => {
                warnings.push(e.to_string());
                None
            }
        }
    } else {
        None
    };
    // A run shorter than one evaluation period has no metrics rows but may still have
    // its final evaluation, which the table shows.
    if metrics.is_empty() && final_eval.is_none() {
        return Err(Error::Run {
            path: metrics_path,
            reason: "no evaluation rows yet".into(),
        });
    }
    Ok((
        RunData {
            name,
            algo,
            seed,
            dir: dir.to_path_buf(),
            metrics,
            eval_every,
            final_eval,
            done,
        },
        warnings,
    ))
}

/// Every run folder directly under `dir`: sub-folders named `<algo>-s<seed>`, or holding a
/// `metrics.csv`. Other folders (`report`, `logs`) are ignored.
pub fn load_runs(dir: &Path) -> Result<RunSet> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io("list", dir, e))?;
    let mut paths: Vec<PathBuf> = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io("list", dir, e))?;
        let path = entry.path();
        if !path.is_dir() {
            continue;
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        if parse_run_name(&name).is_some() || path.join(run_dir::METRICS).is_file() {
            paths.push(path);
        }
    }
    // The latest written first (its metrics.csv, else the folder): of two runs of one
    // algorithm and seed, the later is the one a re-run meant to replace the other with.
    // Ties (and equal clocks) fall back to the name, the last first.
    let written = |p: &PathBuf| {
        std::fs::metadata(p.join(run_dir::METRICS))
            .or_else(|_| std::fs::metadata(p))
            .and_then(|m| m.modified())
            .ok()
    };
    paths.sort_by_cached_key(|p| std::cmp::Reverse((written(p), p.clone())));
    let mut set = RunSet::default();
    for path in paths {
        match load_run(&path) {
            Ok((run, warnings)) => {
                let same = |r: &&RunData| (&r.algo, r.seed) == (&run.algo, run.seed);
                match set.runs.iter().find(same) {
                    Some(first) => set.skipped.push(Skipped {
                        reason: format!(
                            "run {}: {} seed {} again (the report counts one run per seed; kept the later {})",
                            path.display(),
                            run.algo,
                            run.seed,
                            first.dir.display()
                        ),
                        path: path.clone(),
                    }),
                    None => {
                        set.runs.push(run);
                        set.warnings.extend(warnings);
                    }
                }
            }
            Err(e) => set.skipped.push(Skipped {
                path: path.clone(),
                reason: e.to_string(),
            }),
        }
    }
    set.runs
        .sort_by(|a, b| (&a.algo, a.seed).cmp(&(&b.algo, b.seed)));
    Ok(set)
}

/// The last episode recorded in `dir/metrics.csv`, cheaply (for progress display); `None`
/// when there is no readable row yet.
pub fn last_episode(dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(dir.join(run_dir::METRICS)).ok()?;
    let last = text.lines().rev().find(|l| !l.trim().is_empty())?;
    last.split(',').next()?.trim().parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_dir::run_name;

    #[test]
    fn run_names_round_trip() {
        assert_eq!(
            parse_run_name("sac-median-s12"),
            Some(("sac-median".into(), 12))
        );
        assert_eq!(parse_run_name(&run_name("sac", 0)), Some(("sac".into(), 0)));
        assert_eq!(parse_run_name("report"), None);
        assert_eq!(parse_run_name("sac-s"), None);
        assert_eq!(parse_run_name("-s3"), None);
        // Two spellings of one seed would be two runs of it.
        assert_eq!(parse_run_name("sac-s03"), None);
        // `train`'s default folder: named by its config instead (`load_run`).
        assert_eq!(parse_run_name("sac-s0-20261217-015141"), None);
    }

    #[test]
    fn metrics_rows_parse_with_empty_fields() {
        let text = format!(
            "{}\n25,9600,12.5,-3.0,384,0,-2.5,300,0.2,,,,800\n",
            metrics_header().join(",")
        );
        let rows = parse_metrics_csv(Path::new("m.csv"), &text).expect("parse");
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].episode, 25);
        assert_eq!(rows[0].get(Metric::EvalSuccess), Some(0.2));
        assert_eq!(rows[0].get(Metric::ActorLoss), None);
        assert_eq!(rows[0].get(Metric::Sps), Some(800.0));
    }

    #[test]
    fn bad_metrics_name_file_and_line() {
        let h = metrics_header().join(",");
        let cases = [
            (format!("{h}\n25,1,1,,,,,,,,,,\n50,2,2,,,\n"), "line 3"),
            (format!("{h}\n25,1,1,,,,,,x,,,,\n"), "line 2"),
            (
                format!("{h}\n50,1,1,,,,,,,,,,\n25,2,2,,,,,,,,,,\n"),
                "line 3",
            ),
            (
                "episode,env_steps\n".to_string(),
                "header lacks column `wall_time_s`",
            ),
        ];
        for (text, want) in cases {
            let err = parse_metrics_csv(Path::new("runs/x/metrics.csv"), &text).unwrap_err();
            let msg = err.to_string();
            assert!(
                msg.contains("runs/x/metrics.csv") && msg.contains(want),
                "{msg}"
            );
        }
    }
}
