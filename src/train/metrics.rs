//! `metrics.csv`: one row per evaluation period, in the run-folder contract's columns.

use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use std::path::{Path, PathBuf};

/// The header of `metrics.csv`.
pub const HEADER: &str = "episode,env_steps,wall_time_s,train/episodic_return,train/episodic_length,train/success_rate,eval/mean_return,eval/mean_steps,eval/success_rate,losses/actor_loss,losses/qf_loss,losses/alpha,charts/SPS";

/// One evaluation period. `None` = not available (written as an empty field).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MetricsRow {
    /// Training episodes finished so far.
    pub episode: u64,
    pub env_steps: u64,
    pub wall_time_s: f64,
    /// Means over the training episodes that finished in the period.
    pub train_return: Option<f64>,
    pub train_length: Option<f64>,
    pub train_success: Option<f64>,
    /// The period's deterministic evaluation.
    pub eval_return: Option<f64>,
    pub eval_steps: Option<f64>,
    pub eval_success: Option<f64>,
    /// Means over the period's updates.
    pub actor_loss: Option<f64>,
    pub qf_loss: Option<f64>,
    pub alpha: Option<f64>,
    /// Environment steps per second over the period.
    pub sps: f64,
}

fn field(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

impl MetricsRow {
    pub fn to_csv(&self) -> String {
        format!(
            "{},{},{:.3},{},{},{},{},{},{},{},{},{},{:.1}",
            self.episode,
            self.env_steps,
            self.wall_time_s,
            field(self.train_return),
            field(self.train_length),
            field(self.train_success),
            field(self.eval_return),
            field(self.eval_steps),
            field(self.eval_success),
            field(self.actor_loss),
            field(self.qf_loss),
            field(self.alpha),
            self.sps
        )
    }
}

/// The rows of a run's `metrics.csv`, rewritten atomically after each new row.
pub struct MetricsLog {
    path: PathBuf,
    lines: Vec<String>,
    /// The rows as values (those of a resumed file parsed back).
    rows: Vec<MetricsRow>,
}

impl MetricsRow {
    /// Parse one line written by [`MetricsRow::to_csv`].
    pub fn from_csv(line: &str) -> Option<Self> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != HEADER.split(',').count() {
            return None;
        }
        let opt = |i: usize| -> Option<Option<f64>> {
            let v = f[i].trim();
            if v.is_empty() {
                Some(None)
            } else {
                v.parse().ok().map(Some)
            }
        };
        Some(MetricsRow {
            episode: f[0].trim().parse().ok()?,
            env_steps: f[1].trim().parse().ok()?,
            wall_time_s: f[2].trim().parse().ok()?,
            train_return: opt(3)?,
            train_length: opt(4)?,
            train_success: opt(5)?,
            eval_return: opt(6)?,
            eval_steps: opt(7)?,
            eval_success: opt(8)?,
            actor_loss: opt(9)?,
            qf_loss: opt(10)?,
            alpha: opt(11)?,
            sps: f[12].trim().parse().ok()?,
        })
    }
}

impl MetricsLog {
    /// A new, empty log at `path` (written at once, header only).
    pub fn create(path: &Path) -> Result<Self> {
        let log = MetricsLog {
            path: path.to_path_buf(),
            lines: Vec::new(),
            rows: Vec::new(),
        };
        log.write()?;
        Ok(log)
    }

    /// Continue the log at `path`, dropping rows past `episodes` (written after the
    /// checkpoint being resumed from). A missing file starts empty.
    pub fn resume(path: &Path, episodes: u64) -> Result<Self> {
        let mut lines = Vec::new();
        if path.is_file() {
            let text = std::fs::read_to_string(path).map_err(|e| Error::io("read", path, e))?;
            let mut it = text.lines();
            if let Some(h) = it.next() {
                if h.trim() != HEADER {
                    return Err(Error::Run {
                        path: path.to_path_buf(),
                        reason: "metrics.csv has an unexpected header".into(),
                    });
                }
            }
            for line in it.filter(|l| !l.trim().is_empty()) {
                let ep: u64 = line
                    .split(',')
                    .next()
                    .and_then(|s| s.parse().ok())
                    .ok_or_else(|| Error::Run {
                        path: path.to_path_buf(),
                        reason: format!("metrics.csv row `{line}` does not start with an episode"),
                    })?;
                if ep <= episodes {
                    lines.push(line.to_string());
                }
            }
        }
        let rows = lines
            .iter()
            .map(|l| {
                MetricsRow::from_csv(l).ok_or_else(|| Error::Run {
                    path: path.to_path_buf(),
                    reason: format!("metrics.csv row `{l}` is malformed"),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let log = MetricsLog {
            path: path.to_path_buf(),
            lines,
            rows,
        };
        log.write()?;
        Ok(log)
    }

    pub fn push(&mut self, row: &MetricsRow) -> Result<()> {
        self.lines.push(row.to_csv());
        self.rows.push(*row);
        self.write()
    }

    pub fn rows(&self) -> usize {
        self.lines.len()
    }

    /// Every row so far, oldest first.
    pub fn history(&self) -> &[MetricsRow] {
        &self.rows
    }

    fn write(&self) -> Result<()> {
        let mut text = String::with_capacity(HEADER.len() + 1 + self.lines.len() * 96);
        text.push_str(HEADER);
        text.push('\n');
        for l in &self.lines {
            text.push_str(l);
            text.push('\n');
        }
        write_atomic(&self.path, text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resume_drops_rows_after_the_checkpoint() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("metrics.csv");
        let mut log = MetricsLog::create(&p).expect("create");
        for ep in [25, 50, 75] {
            log.push(&MetricsRow {
                episode: ep,
                qf_loss: Some(1.5),
                ..MetricsRow::default()
            })
            .expect("push");
        }
        let log = MetricsLog::resume(&p, 50).expect("resume");
        assert_eq!(log.rows(), 2);
        let text = std::fs::read_to_string(&p).expect("read");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], HEADER);
        assert_eq!(lines.len(), 3);
        assert!(
            lines[2].starts_with("50,0,0.000,,,,,,,,1.5,,0.0"),
            "{}",
            lines[2]
        );
        assert_eq!(lines[2].split(',').count(), HEADER.split(',').count());
        assert_eq!(log.history().len(), 2);
        assert_eq!(log.history()[1].qf_loss, Some(1.5));
        assert_eq!(log.history()[1].eval_success, None);
    }
}
