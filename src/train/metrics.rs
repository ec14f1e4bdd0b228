//! `metrics.csv`: one row per evaluation period, in the run-folder contract's columns.

use crate::error::{Error, Result};
use crate::fsutil::write_atomic;
use crate::run_dir::{metrics_header_line, MetricsRow};
use crate::tensorboard::ScalarLog;
use std::path::{Path, PathBuf};

/// The rows of a run's `metrics.csv`, rewritten atomically after each new row, and
/// their TensorBoard mirror where it is on.
pub struct MetricsLog {
    path: PathBuf,
    lines: Vec<String>,
    /// The rows as values (those of a resumed file parsed back).
    rows: Vec<MetricsRow>,
    tensorboard: Option<ScalarLog>,
}

impl MetricsLog {
    /// A new, empty log at `path` (written at once, header only).
    pub fn create(path: &Path) -> Result<Self> {
        let log = MetricsLog {
            path: path.to_path_buf(),
            lines: Vec::new(),
            rows: Vec::new(),
            tensorboard: None,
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
                if h.trim() != metrics_header_line() {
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
            tensorboard: None,
        };
        log.write()?;
        Ok(log)
    }

    /// Also write every row as TensorBoard scalars into `dir`: the rows so far at once
    /// (replacing an earlier session's event files), then each new one.
    pub fn with_tensorboard(mut self, dir: &Path) -> Result<Self> {
        self.tensorboard = Some(ScalarLog::open(dir, &self.rows)?);
        Ok(self)
    }

    pub fn push(&mut self, row: &MetricsRow) -> Result<()> {
        self.lines.push(row.to_csv());
        self.rows.push(*row);
        self.write()?;
        match &mut self.tensorboard {
            Some(tb) => tb.push(row),
            None => Ok(()),
        }
    }

    pub fn rows(&self) -> usize {
        self.lines.len()
    }

    /// Every row so far, oldest first.
    pub fn history(&self) -> &[MetricsRow] {
        &self.rows
    }

    fn write(&self) -> Result<()> {
        let header = metrics_header_line();
        let mut text = String::with_capacity(header.len() + 1 + self.lines.len() * 96);
        text.push_str(&header);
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
    use crate::run_dir::Metric;

    #[test]
    fn resume_drops_rows_after_the_checkpoint() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("metrics.csv");
        let mut log = MetricsLog::create(&p).expect("create");
        for ep in [25, 50, 75] {
            let row = MetricsRow::new(ep, 0, 0.0)
                .with(Metric::QfLoss, Some(1.5))
                .with(Metric::Sps, Some(0.0));
            log.push(&row).expect("push");
        }
        let log = MetricsLog::resume(&p, 50).expect("resume");
        assert_eq!(log.rows(), 2);
        let text = std::fs::read_to_string(&p).expect("read");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], metrics_header_line());
        assert_eq!(lines.len(), 3);
        assert!(
            lines[2].starts_with("50,0,0.000,,,,,,,,1.5,,0.0"),
            "{}",
            lines[2]
        );
        assert_eq!(lines[2].split(',').count(), lines[0].split(',').count());
        assert_eq!(log.history().len(), 2);
        assert_eq!(log.history()[1].get(Metric::QfLoss), Some(1.5));
        assert_eq!(log.history()[1].get(Metric::EvalSuccess), None);
    }
}
