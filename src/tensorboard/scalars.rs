//! A run's `metrics.csv` mirrored as a TensorBoard event file in the run folder: one
//! event per row, at step = the row's environment steps, one scalar per field under the
//! column's name (`losses/qf_loss`, ...), plus `episode` and `wall_time_s`. Each row is
//! written and flushed as it is logged, so `tensorboard --logdir runs` follows a
//! training live.
//!
//! A resumed run's `metrics.csv` drops the rows written after its checkpoint; an event
//! file cannot drop records, so [`ScalarLog::open`] writes a new file holding exactly
//! the rows kept (their wall times taken from the old files where they are there) and
//! then removes the old ones: every step appears once, as in `metrics.csv`.

use super::proto::{Event, EventWhat, Summary, SummaryValue, SummaryValueKind, FILE_VERSION};
use super::record::{frame, read_records};
use crate::error::{Error, Result};
use crate::run_dir::{Metric, MetricsRow};
use prost::Message as _;
use std::collections::HashMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The start of an event file's name (TensorBoard finds files by `tfevents` in it).
pub const FILE_PREFIX: &str = "events.out.tfevents.";
/// The scalar tags a row adds beside its metric columns.
pub const EPISODE_TAG: &str = "episode";
pub const WALL_TIME_TAG: &str = "wall_time_s";

/// The open event file of a training.
pub struct ScalarLog {
    path: PathBuf,
    file: std::fs::File,
}

impl ScalarLog {
    /// Start the event log of the run in `dir`, holding `history` (the rows already in
    /// its `metrics.csv`, oldest first); the event files of earlier sessions are replaced.
    pub fn open(dir: &Path, history: &[MetricsRow]) -> Result<Self> {
        let old = event_files(dir)?;
        let mut wall_times: HashMap<i64, f64> = HashMap::new();
        for path in &old {
            // A file cut by a kill reads up to its last whole record.
            let (events, _) = read_events(path)?;
            for e in events {
                if matches!(e.what, Some(EventWhat::Summary(_))) {
                    wall_times.entry(e.step).or_insert(e.wall_time);
                }
            }
        }
        let path = new_file_name(dir, &old);
        let now = unix_now();
        let mut bytes = frame(
            &Event {
                wall_time: now,
                step: 0,
                what: Some(EventWhat::FileVersion(FILE_VERSION.into())),
            }
            .encode_to_vec(),
        );
        for row in history {
            let step = step_of(row);
            let wall = wall_times.get(&step).copied().unwrap_or(now);
            bytes.extend(frame(&row_event(row, wall).encode_to_vec()));
        }
        let mut file = std::fs::OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&path)
            .map_err(|e| Error::io("create", &path, e))?;
        file.write_all(&bytes)
            .and_then(|()| file.flush())
            .map_err(|e| Error::io("write", &path, e))?;
        for p in &old {
            std::fs::remove_file(p).map_err(|e| Error::io("remove", p, e))?;
        }
        Ok(ScalarLog { path, file })
    }

    /// Append `row` and flush it to the file.
    pub fn push(&mut self, row: &MetricsRow) -> Result<()> {
        let bytes = frame(&row_event(row, unix_now()).encode_to_vec());
        self.file
            .write_all(&bytes)
            .and_then(|()| self.file.flush())
            .map_err(|e| Error::io("write", &self.path, e))
    }

    /// The event file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The step of a row's event: its environment steps.
fn step_of(row: &MetricsRow) -> i64 {
    i64::try_from(row.env_steps).unwrap_or(i64::MAX)
}

/// The event of one `metrics.csv` row: every field it has, as a scalar, with the value
/// the CSV file holds (its wall time to the millisecond, its steps per second to 0.1).
pub fn row_event(row: &MetricsRow, wall_time: f64) -> Event {
    let written = MetricsRow::from_csv(&row.to_csv());
    let row = written.as_ref().unwrap_or(row);
    let scalar = |tag: &str, v: f64| SummaryValue {
        tag: tag.to_string(),
        value: Some(SummaryValueKind::SimpleValue(v as f32)),
    };
    let mut value = vec![
        scalar(EPISODE_TAG, row.episode as f64),
        scalar(WALL_TIME_TAG, row.wall_time_s),
    ];
    value.extend(
        Metric::ALL
            .iter()
            .filter_map(|&m| row.get(m).map(|v| scalar(m.column(), v))),
    );
    Event {
        wall_time,
        step: step_of(row),
        what: Some(EventWhat::Summary(Summary { value })),
    }
}

/// The event files in `dir`, by name (the order TensorBoard reads them in).
pub fn event_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io("read folder", dir, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| Error::io("read folder", dir, e))?;
        let name = entry.file_name();
        if name.to_string_lossy().starts_with(FILE_PREFIX) && entry.path().is_file() {
            out.push(entry.path());
        }
    }
    out.sort();
    Ok(out)
}

/// The events of the file at `path` and, where reading stopped early, why (a record cut
/// short or a CRC that fails). A record whose data is not an `Event` is an error.
pub fn read_events(path: &Path) -> Result<(Vec<Event>, Option<String>)> {
    let bytes = std::fs::read(path).map_err(|e| Error::io("read", path, e))?;
    let read = read_records(&bytes);
    let events = read
        .records
        .iter()
        .enumerate()
        .map(|(i, data)| {
            Event::decode(data.as_slice()).map_err(|e| Error::Run {
                path: path.to_path_buf(),
                reason: format!("event file record {i} is not an event: {e}"),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((events, read.stopped))
}

/// A name for a new event file in `dir` that sorts after every one in `old`, so that a
/// TensorBoard watching the folder goes on to it.
fn new_file_name(dir: &Path, old: &[PathBuf]) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut name = format!(
        "{FILE_PREFIX}{secs:010}.brickgrasp.{:07}",
        std::process::id()
    );
    if let Some(last) = old.last().and_then(|p| p.file_name()) {
        let last = last.to_string_lossy();
        if name.as_str() <= last.as_ref() {
            name = format!("{last}.1");
        }
    }
    dir.join(name)
}

fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}
