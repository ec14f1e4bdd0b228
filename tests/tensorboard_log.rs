//! `train`'s TensorBoard event files: the records read back (framing and CRCs checked)
//! hold the rows of `metrics.csv`, and a resume leaves each step once.

use brickgrasp::config::Config;
use brickgrasp::env::point::PointReach;
use brickgrasp::run_dir::{self as files, Metric, MetricsRow};
use brickgrasp::tensorboard::proto::{Event, EventWhat, SummaryValueKind, FILE_VERSION};
use brickgrasp::tensorboard::record::read_records;
use brickgrasp::tensorboard::{event_files, ScalarLog};
use brickgrasp::train::{self, Checkpoint, Observer, Silent, Start};
use prost::Message as _;
use rand::SeedableRng;
use std::collections::BTreeMap;
use std::path::Path;

fn point(seed: u64) -> brickgrasp::Result<PointReach> {
    Ok(PointReach::new(
        2,
        50,
        brickgrasp::seed::Rng::seed_from_u64(seed),
    ))
}

fn config(episodes: u64) -> Config {
    let mut cfg = Config {
        seed: 4,
        ..Config::default()
    };
    cfg.env.worlds = 2;
    cfg.env.threads = 1;
    cfg.agent.hidden = vec![32, 32];
    cfg.agent.batch_size = 32;
    cfg.train.episodes = episodes;
    cfg.train.minutes = 0.0;
    cfg.train.learning_starts = 200;
    cfg.train.eval_every_episodes = 10;
    cfg.train.eval_episodes = 3;
    cfg.train.final_eval_episodes = 3;
    cfg.train.checkpoint_every_episodes = 30;
    cfg.train.checkpoint_minutes = 0.0;
    cfg.train.update_threads = 1;
    cfg
}

/// Every event of the run's event files, which must read to their end with good CRCs.
fn events(run: &Path) -> Vec<Event> {
    let files = event_files(run).expect("list");
    assert_eq!(files.len(), 1, "one event file: {files:?}");
    let bytes = std::fs::read(&files[0]).expect("read");
    let read = read_records(&bytes);
    assert_eq!(read.stopped, None, "the file reads to its end");
    read.records
        .iter()
        .map(|r| Event::decode(r.as_slice()).expect("an Event"))
        .collect()
}

/// step -> tag -> value of the summaries.
fn scalars(events: &[Event]) -> BTreeMap<i64, BTreeMap<String, f32>> {
    let mut out: BTreeMap<i64, BTreeMap<String, f32>> = BTreeMap::new();
    for e in events {
        if let Some(EventWhat::Summary(s)) = &e.what {
            let step = out.entry(e.step).or_default();
            for v in &s.value {
                let Some(SummaryValueKind::SimpleValue(x)) = v.value else {
                    panic!("{} is not a scalar", v.tag);
                };
                assert!(
                    step.insert(v.tag.clone(), x).is_none(),
                    "{} twice at {}",
                    v.tag,
                    e.step
                );
            }
        }
    }
    out
}

fn metrics_rows(run: &Path) -> Vec<MetricsRow> {
    std::fs::read_to_string(run.join(files::METRICS))
        .expect("metrics")
        .lines()
        .skip(1)
        .map(|l| MetricsRow::from_csv(l).expect("row"))
        .collect()
}

/// The events hold exactly the rows of metrics.csv, one summary per row.
fn assert_mirrors_metrics(run: &Path) {
    let events = events(run);
    assert_eq!(
        events[0].what,
        Some(EventWhat::FileVersion(FILE_VERSION.to_string()))
    );
    let summaries = events
        .iter()
        .filter(|e| matches!(e.what, Some(EventWhat::Summary(_))));
    let rows = metrics_rows(run);
    assert_eq!(summaries.count(), rows.len(), "one event per row");
    let by_step = scalars(&events);
    assert_eq!(by_step.len(), rows.len(), "each step once");
    for row in &rows {
        let tags = &by_step[&(row.env_steps as i64)];
        assert_eq!(tags["episode"], row.episode as f32);
        assert_eq!(tags["wall_time_s"], row.wall_time_s as f32);
        for m in Metric::ALL {
            assert_eq!(
                tags.get(m.column()).copied(),
                row.get(m).map(|v| v as f32),
                "{} at {}",
                m.column(),
                row.env_steps
            );
        }
    }
}

#[test]
fn a_training_s_event_file_holds_its_metrics_rows() {
    let dir = tempfile::tempdir().expect("tmp");
    train::run(&config(40), &point, dir.path(), Start::New, &mut Silent).expect("train");
    let rows = metrics_rows(dir.path());
    assert!(rows.len() >= 3, "{} rows", rows.len());
    assert!(rows.iter().any(|r| r.get(Metric::QfLoss).is_some()));
    assert_mirrors_metrics(dir.path());
}

#[test]
fn no_event_file_with_tensorboard_off() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(20);
    cfg.train.tensorboard = false;
    train::run(&cfg, &point, dir.path(), Start::New, &mut Silent).expect("train");
    assert!(event_files(dir.path()).expect("list").is_empty());
}

/// Panics (the stand-in for a kill) once the row of episode `at` is written.
struct KillAtRow {
    at: u64,
}
impl Observer for KillAtRow {
    fn on_eval(&mut self, row: &MetricsRow) {
        assert!(
            row.episode < self.at,
            "killed after the row of episode {}",
            row.episode
        );
    }
}

#[test]
fn a_resume_rewrites_the_event_file_to_the_rows_it_keeps() {
    let dir = tempfile::tempdir().expect("tmp");
    let mut cfg = config(60);
    // The checkpoint at episode 30 is the one resumed from; rows 40 and 50 are lost.
    cfg.train.background_eval = false;
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train::run(
            &cfg,
            &point,
            dir.path(),
            Start::New,
            &mut KillAtRow { at: 50 },
        )
    }));
    assert!(killed.is_err(), "the stand-in kill");
    let at = Checkpoint::load(dir.path())
        .expect("checkpoint")
        .meta
        .counters
        .episodes;
    let first = events(dir.path());
    let before = scalars(&first);
    let kept: Vec<f64> = first
        .iter()
        .filter(|e| matches!(&e.what, Some(EventWhat::Summary(_))))
        .filter(|e| before[&e.step]["episode"] <= at as f32)
        .map(|e| e.wall_time)
        .collect();
    assert!(
        !kept.is_empty() && kept.len() < before.len(),
        "rows after the checkpoint were lost"
    );
    train::run(&cfg, &point, dir.path(), Start::Resume, &mut Silent).expect("resume");
    assert_mirrors_metrics(dir.path());
    let after = events(dir.path());
    let episodes: Vec<f32> = scalars(&after).values().map(|t| t["episode"]).collect();
    assert!(episodes.windows(2).all(|w| w[0] < w[1]), "{episodes:?}");
    // The rows kept from the first session keep their wall times.
    let wall: Vec<f64> = after
        .iter()
        .filter(|e| matches!(e.what, Some(EventWhat::Summary(_))))
        .take(kept.len())
        .map(|e| e.wall_time)
        .collect();
    assert_eq!(wall, kept);
}

#[test]
fn a_cut_event_file_is_rewritten_from_the_rows() {
    let dir = tempfile::tempdir().expect("tmp");
    let rows: Vec<MetricsRow> = (1..=3)
        .map(|i| {
            MetricsRow::new(i * 10, i * 500, i as f64).with(Metric::Alpha, Some(0.5 / i as f64))
        })
        .collect();
    let mut log = ScalarLog::open(dir.path(), &rows[..2]).expect("open");
    log.push(&rows[2]).expect("push");
    let path = log.path().to_path_buf();
    drop(log);
    // A kill in the middle of a record.
    let bytes = std::fs::read(&path).expect("read");
    std::fs::write(&path, &bytes[..bytes.len() - 5]).expect("cut");
    let log = ScalarLog::open(dir.path(), &rows).expect("reopen");
    assert_ne!(log.path(), path.as_path());
    assert!(!path.exists(), "the old file is gone");
    let by_step = scalars(&events(dir.path()));
    assert_eq!(
        by_step.keys().copied().collect::<Vec<_>>(),
        vec![500, 1000, 1500]
    );
    assert_eq!(by_step[&1500]["losses/alpha"], (0.5f64 / 3.0) as f32);
}
