//! The comparison end to end on synthetic run folders: report tables and PNGs, bad run
//! folders reported by name, the experiment runner with a fake launcher (skip done,
//! resume unfinished), the emitted Slurm / GNU parallel job files, and the two commands.

mod common;

use brickgrasp::eval::{write_outcomes_csv, EpisodeOutcome};
use brickgrasp::experiment::{
    emit_jobs, run_experiment, ExperimentPlan, JobsFormat, Launcher, Manifest, RunBudget, RunSpec,
    RunStatus,
};
use brickgrasp::report::plot::{Size, PALETTE};
use brickgrasp::report::{build_report, ReportOptions};
use brickgrasp::run_dir::{self, metrics_header, Done, Metric, MetricsRow};
use brickgrasp::train::MetricsLog;
use brickgrasp::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Mutex;

/// A finished synthetic run: `periods` evaluation rows, then a final eval of `n_eval`
/// episodes of which the first `successes` succeed.
fn write_run(dir: &Path, seed: u64, periods: u64, successes: usize, n_eval: usize) {
    std::fs::create_dir_all(dir).expect("mkdir");
    let mut log = MetricsLog::create(&dir.join(run_dir::METRICS)).expect("metrics");
    for k in 0..periods {
        let ep = 25 * (k + 1);
        let s = seed as f64;
        let frac = (k as f64 + 1.0) / periods as f64;
        // No update in the first period: the loss columns are empty there.
        let loss = |v: f64| (k > 0).then_some(v);
        let row = MetricsRow::new(ep, ep * 300, 2.0 * (k as f64 + 1.0))
            .with(Metric::TrainReturn, Some(-100.0 + 60.0 * frac + s))
            .with(Metric::TrainLength, Some(384.0 - 100.0 * frac))
            .with(Metric::TrainSuccess, Some(0.6 * frac))
            .with(Metric::EvalReturn, Some(-90.0 + 55.0 * frac + 2.0 * s))
            .with(Metric::EvalSteps, Some(380.0 - 120.0 * frac))
            .with(Metric::EvalSuccess, Some((0.7 * frac + 0.05 * s).min(1.0)))
            .with(Metric::ActorLoss, loss(-2.0 * frac + 0.1 * s))
            .with(Metric::QfLoss, loss(5.0 - 3.0 * frac))
            .with(Metric::Alpha, loss(0.2))
            .with(Metric::Sps, Some(900.0));
        log.push(&row).expect("row");
    }
    let outcomes: Vec<EpisodeOutcome> = (0..n_eval)
        .map(|i| EpisodeOutcome {
            episode: i,
            success: i < successes,
            steps: 100 + i,
            episode_return: 1.0,
            distance_mm: if i < successes {
                2.0 + 0.5 * i as f32 + seed as f32
            } else {
                80.0
            },
            rotation_deg: if i < successes {
                3.0 + 0.3 * i as f32
            } else {
                40.0
            },
            collided: false,
            unstable: false,
            task: Default::default(),
        })
        .collect();
    write_outcomes_csv(&dir.join("final_eval.csv"), &outcomes).expect("final eval");
    std::fs::create_dir_all(dir.join("checkpoint")).expect("mkdir");
    std::fs::write(dir.join("checkpoint/meta.json"), "{}").expect("checkpoint");
    Done {
        episodes: 25 * periods,
        env_steps: 25 * periods * 300,
        wall_time_s: (2 * periods) as f64,
        milestones: Vec::new(),
        code_version: String::new(),
    }
    .write(dir)
    .expect("done");
}

/// An experiment folder `exp` in a new temporary folder (kept while the first value
/// lives). sac: final success 5, 6, 7 of 10; sac-mean: 8, 8, 9 of 10.
fn synthetic_experiment() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let root = tmp.path().join("exp");
    for (seed, k) in [(0, 5), (1, 6), (2, 7)] {
        write_run(&root.join(format!("sac-s{seed}")), seed, 6, k, 10);
    }
    for (seed, k) in [(0, 8), (1, 8), (2, 9)] {
        write_run(&root.join(format!("sac-mean-s{seed}")), seed, 6, k, 10);
    }
    (tmp, root)
}

fn has_color(img: &image::RgbImage, c: plotters::style::RGBColor) -> bool {
    img.pixels().any(|p| p.0 == [c.0, c.1, c.2])
}

fn check_png(path: &Path, size: Size, colors: &[plotters::style::RGBColor]) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    assert_eq!(
        img.dimensions(),
        (size.width, size.height),
        "{}",
        path.display()
    );
    let ink = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    let share = ink as f64 / (size.width * size.height) as f64;
    assert!(
        share > 0.02,
        "{}: only {share:.4} of pixels drawn",
        path.display()
    );
    // Title text sits in the top band: the font must have rendered something dark there.
    let dark_in_title = (0..size.width)
        .flat_map(|x| (0..size.height / 12).map(move |y| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&v| v < 100))
        .count();
    assert!(dark_in_title > 50, "{}: no title text", path.display());
    for &c in colors {
        assert!(has_color(&img, c), "{}: no {c:?}", path.display());
    }
}

fn csv_field(csv: &str, algo: &str, column: &str) -> String {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let k = header.iter().position(|h| *h == column).expect("column");
    let row = lines
        .find(|l| l.split(',').next() == Some(algo))
        .expect("row");
    row.split(',').nth(k).expect("field").to_string()
}

/// Report options with plots of `width` x `height` pixels, the rest default.
fn options(width: u32, height: u32) -> ReportOptions {
    ReportOptions {
        size: Size { width, height },
        ..ReportOptions::default()
    }
}

#[test]
fn a_learning_curve_group_with_a_run_not_yet_evaluated_is_refused_by_name() {
    // Such a run used to empty its whole group: a legend entry over no band.
    let (_tmp, root) = synthetic_experiment();
    let early = root.join("early");
    write_run(&early, 9, 0, 0, 1);
    let group = vec![root.join("sac-s0"), root.join("sac-s1"), early.clone()];
    let out = root.join("curves");
    let err = brickgrasp::report::learning::draw(
        &[("A".into(), group)],
        &out,
        Size {
            width: 400,
            height: 300,
        },
    )
    .expect_err("no evaluation")
    .to_string();
    assert!(
        err.contains(&early.display().to_string()) && err.contains("group `A`"),
        "{err}"
    );
    let fine = vec![root.join("sac-s0"), root.join("sac-s1")];
    let written = brickgrasp::report::learning::draw(
        &[("A".into(), fine)],
        &out,
        Size {
            width: 400,
            height: 300,
        },
    )
    .expect("two evaluated runs");
    let csv = std::fs::read_to_string(written.last().expect("csv")).expect("read");
    assert!(csv.lines().count() > 1, "{csv}");
}

#[test]
fn report_builds_tables_and_readable_pngs() {
    let (_tmp, root) = synthetic_experiment();
    let out = root.join("report");
    let opts = options(640, 400);
    let size = opts.size;
    let rep = build_report(&root, &out, &opts).expect("report");
    assert_eq!(rep.aggregate.algos, vec!["sac", "sac-mean"]);
    assert!(rep.aggregate.skipped.is_empty());

    for name in [
        "eval_return.png",
        "eval_steps.png",
        "eval_success.png",
        "train_return.png",
        "actor_loss.png",
        "critic_loss.png",
    ] {
        check_png(&out.join(name), size, &[PALETTE[0], PALETTE[1]]);
    }
    for name in ["final_distance.png", "final_rotation.png"] {
        check_png(&out.join(name), size, &[]);
    }

    // Final success: sac 0.5, 0.6, 0.7 -> 0.6 ± 4.302653 * 0.1 / sqrt(3) = 0.248414.
    let csv = std::fs::read_to_string(out.join("results.csv")).expect("csv");
    let f = |a: &str, c: &str| csv_field(&csv, a, c).parse::<f64>().expect("number");
    assert!((f("sac", "final_success_mean") - 0.6).abs() < 1e-9);
    assert!((f("sac", "final_success_ci_half") - 0.248_414).abs() < 1e-5);
    // sac-mean 0.8, 0.8, 0.9: s = 0.057735, half = 4.302653 * 0.057735 / sqrt(3) = 0.143422.
    assert!((f("sac-mean", "final_success_mean") - 0.833_333).abs() < 1e-5);
    assert!((f("sac-mean", "final_success_ci_half") - 0.143_422).abs() < 1e-5);
    // Pooled successful distances of sac: 18 values, middle pair 4.0 and 4.5.
    assert!((f("sac", "median_distance_mm") - 4.25).abs() < 1e-9);
    assert_eq!(f("sac", "successful_rollouts"), 18.0);
    assert_eq!(f("sac", "env_steps_mean"), 45_000.0);

    let md = std::fs::read_to_string(out.join("results.md")).expect("md");
    assert!(md.contains("# Results: 150 episodes x 3 seeds"), "{md}");
    assert!(
        md.contains("| sac (baseline) | 3 (3) | 60.0 ± 24.8 |"),
        "{md}"
    );
    assert!(
        md.contains("| sac-mean | 3 (3) | 83.3 ± 14.3 | +23.3 |"),
        "{md}"
    );

    let curves = std::fs::read_to_string(out.join("curves.csv")).expect("curves");
    // Actor loss is missing in the first period of every run: 5 points per algorithm.
    let actor_rows = curves
        .lines()
        .filter(|l| l.starts_with("sac,losses/actor_loss,"))
        .count();
    assert_eq!(actor_rows, 5);
}

#[test]
fn runs_with_a_final_evaluation_but_no_periodic_one_are_in_the_table() {
    // `experiment --episodes 2`: shorter than one evaluation period.
    let tmp = tempfile::tempdir().expect("tempdir");
    let root = tmp.path().join("exp");
    for seed in 0..2 {
        write_run(&root.join(format!("sac-s{seed}")), seed, 0, 3, 10);
    }
    let out = root.join("report");
    let opts = options(320, 200);
    let rep = build_report(&root, &out, &opts).expect("report");
    assert!(
        rep.aggregate.skipped.is_empty(),
        "{:?}",
        rep.aggregate.skipped
    );
    let csv = std::fs::read_to_string(out.join("results.csv")).expect("csv");
    let mean: f64 = csv_field(&csv, "sac", "final_success_mean")
        .parse()
        .expect("number");
    assert!((mean - 0.3).abs() < 1e-9, "{csv}");
}

#[test]
fn runs_in_train_s_default_folders_are_named_by_their_config() {
    // `train` names a run `<algo>-s<seed>-<UTC time>`; the report used to skip those.
    let tmp = tempfile::tempdir().expect("tempdir");
    let root = tmp.path().join("runs");
    let mut cfg = brickgrasp::config::Config::default();
    for (folder, algo, seed, k) in [
        ("sac-s4-20261217-015141", "sac", 4, 6),
        ("my-run", "sac-median", 9, 7),
        ("sac-s4-20261217-020000", "sac", 4, 3),
    ] {
        let dir = root.join(folder);
        write_run(&dir, seed, 3, k, 10);
        cfg.seed = seed;
        cfg.agent.algo = brickgrasp::agent::Algo::parse(algo).expect("algo");
        std::fs::write(dir.join("config.toml"), cfg.to_toml().expect("toml")).expect("config");
    }
    let set = brickgrasp::report::runs::load_runs(&root).expect("runs");
    let runs: Vec<(&str, u64)> = set.runs.iter().map(|r| (r.algo.as_str(), r.seed)).collect();
    assert_eq!(runs, [("sac", 4), ("sac-median", 9)], "{:?}", set.skipped);
    // The earlier run of sac seed 4 is left out by name, not counted as another seed:
    // the later one (it used to be the other way round) is the run a re-run replaces it with.
    assert_eq!(set.skipped.len(), 1, "{:?}", set.skipped);
    let why = &set.skipped[0].reason;
    assert!(
        why.contains("sac-s4-20261217-015141")
            && why.contains("seed 4 again")
            && why.contains("kept the later"),
        "{why}"
    );
    let kept = set.runs.iter().find(|r| r.algo == "sac").expect("sac");
    assert!(
        kept.dir.ends_with("sac-s4-20261217-020000"),
        "{:?}",
        kept.dir
    );
    // Without a config, such a folder says what it lacks.
    std::fs::remove_file(root.join("my-run/config.toml")).expect("rm");
    let set = brickgrasp::report::runs::load_runs(&root).expect("runs");
    assert!(
        set.skipped
            .iter()
            .any(|s| s.reason.contains("my-run") && s.reason.contains("config.toml")),
        "{:?}",
        set.skipped
    );
}

#[test]
fn bad_run_folders_are_reported_by_name_and_the_rest_still_reports() {
    let (_tmp, root) = synthetic_experiment();
    // A metrics file cut off in its second row.
    let cut = root.join("sac-s3");
    write_run(&cut, 3, 4, 1, 2);
    let text = std::fs::read_to_string(cut.join("metrics.csv")).expect("read");
    let keep: String = text.lines().take(2).map(|l| format!("{l}\n")).collect();
    let third = text.lines().nth(2).expect("row");
    std::fs::write(
        cut.join("metrics.csv"),
        format!("{keep}{}", &third[..third.len() / 2]),
    )
    .expect("truncate");
    // A run folder without metrics at all.
    std::fs::create_dir_all(root.join("sac-mean-s7")).expect("mkdir");
    // A garbled final eval: the run stays, with a warning.
    std::fs::write(
        root.join("sac-mean-s2/final_eval.csv"),
        "episode,success\n0,maybe\n",
    )
    .expect("garble");

    let out = root.join("report");
    let opts = options(400, 300);
    let rep = build_report(&root, &out, &opts).expect("report despite bad runs");
    let skipped: Vec<&str> = rep
        .aggregate
        .skipped
        .iter()
        .map(|s| s.reason.as_str())
        .collect();
    assert_eq!(skipped.len(), 2, "{skipped:?}");
    assert!(
        skipped
            .iter()
            .any(|r| r.contains("sac-s3/metrics.csv") && r.contains("line 3")),
        "{skipped:?}"
    );
    assert!(
        skipped
            .iter()
            .any(|r| r.contains("sac-mean-s7/metrics.csv") && r.contains("missing")),
        "{skipped:?}"
    );
    assert!(
        rep.aggregate
            .warnings
            .iter()
            .any(|w| w.contains("sac-mean-s2/final_eval.csv")),
        "{:?}",
        rep.aggregate.warnings
    );
    let sac = &rep.aggregate.results[0];
    assert_eq!(sac.seeds, vec![0, 1, 2]);
    let mean = &rep.aggregate.results[1];
    assert_eq!((mean.seeds.len(), mean.final_runs), (3, 2));
    let md = std::fs::read_to_string(out.join("results.md")).expect("md");
    assert!(md.contains("Runs left out:") && md.contains("sac-s3/metrics.csv: line 3"));
}

/// Writes a finished synthetic run for every launch and records the arguments and how
/// many launches overlapped.
struct FakeLauncher {
    calls: Mutex<Vec<Vec<String>>>,
    fail: Option<&'static str>,
    /// Return success without writing done.json for this run (a training stopped early).
    no_done: Option<&'static str>,
    active: std::sync::atomic::AtomicUsize,
    max_active: std::sync::atomic::AtomicUsize,
}

impl FakeLauncher {
    fn new(fail: Option<&'static str>) -> Self {
        FakeLauncher {
            calls: Mutex::new(Vec::new()),
            fail,
            no_done: None,
            active: Default::default(),
            max_active: Default::default(),
        }
    }

    fn calls(&self) -> Vec<Vec<String>> {
        self.calls.lock().expect("lock").clone()
    }
}

impl Launcher for FakeLauncher {
    fn launch(
        &self,
        spec: &RunSpec,
        args: &[String],
        _log: &Path,
        _stop: &AtomicBool,
    ) -> Result<()> {
        use std::sync::atomic::Ordering::SeqCst;
        self.calls.lock().expect("lock").push(args.to_vec());
        let now = self.active.fetch_add(1, SeqCst) + 1;
        self.max_active.fetch_max(now, SeqCst);
        // Long enough for the other worker to start its own launch meanwhile.
        std::thread::sleep(std::time::Duration::from_millis(30));
        self.active.fetch_sub(1, SeqCst);
        if self.fail == Some(spec.name().as_str()) {
            return Err(Error::Run {
                path: spec.dir.clone(),
                reason: "training exited with exit status: 3".into(),
            });
        }
        let periods = spec.budget.limits.episodes.unwrap_or(50) / 25;
        write_run(&spec.dir, spec.seed, periods, 1 + spec.seed as usize, 4);
        if self.no_done == Some(spec.name().as_str()) {
            std::fs::remove_file(spec.dir.join("done.json")).expect("rm");
        }
        Ok(())
    }

    fn program(&self) -> String {
        "fake".into()
    }
}

fn plan(out: &Path) -> ExperimentPlan {
    ExperimentPlan {
        out: out.to_path_buf(),
        algos: vec!["sac".into(), "sac-mean".into()],
        seeds: vec![0, 1],
        budget: RunBudget {
            limits: brickgrasp::train::Budget {
                episodes: Some(50),
                ..Default::default()
            },
            ..RunBudget::default()
        },
        config: None,
        jobs: 2,
        threads_per_job: 1,
    }
}

fn no_events(_: brickgrasp::experiment::Event<'_>) {}

#[test]
fn a_second_invocation_keeps_the_first_s_baseline_runs_and_config() {
    // Adding seeds for one algorithm used to rewrite the manifest with that algorithm
    // alone, which made it the report's baseline and dropped the other runs' records.
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    let config = tmp.path().join("mine.toml");
    std::fs::write(&config, "[train]\neval_episodes = 7\n").expect("config");
    let first = ExperimentPlan {
        config: Some(config.clone()),
        ..plan(&out)
    };
    let stop = AtomicBool::new(false);
    run_experiment(&first, &FakeLauncher::new(None), &stop, &no_events).expect("first");
    let more = ExperimentPlan {
        algos: vec!["sac-mean".into()],
        seeds: vec![2],
        ..first.clone()
    };
    let launcher = FakeLauncher::new(None);
    let m = run_experiment(&more, &launcher, &stop, &no_events).expect("more seeds");
    assert_eq!(
        m.algorithms,
        vec!["sac", "sac-mean"],
        "the baseline stays first"
    );
    assert_eq!(m.seeds, vec![0, 1, 2]);
    let dirs = |runs: &[brickgrasp::experiment::RunRecord]| {
        let mut d: Vec<String> = runs.iter().map(|r| r.dir.clone()).collect();
        d.sort_unstable();
        d
    };
    assert_eq!(dirs(&m.runs), ["sac-mean-s2"]);
    assert_eq!(m.count(RunStatus::Done), 1);
    assert_eq!(
        dirs(&m.earlier_runs),
        ["sac-mean-s0", "sac-mean-s1", "sac-s0", "sac-s1"]
    );
    assert!(m.earlier_runs.iter().all(|r| r.status == RunStatus::Done));
    let report = build_report(&out, &out.join("report"), &options(400, 300)).expect("report");
    assert_eq!(report.aggregate.algos[0], "sac");
    // Every run is handed the experiment folder's copy of the config, so an edit of the
    // original after the start changes nothing.
    let copy = out.join("config.toml");
    let calls = launcher.calls();
    assert!(calls[0]
        .join(" ")
        .contains(&format!("--config {}", copy.display())));
    std::fs::write(&config, "[train]\neval_episodes = 9\n").expect("edit");
    assert_eq!(
        std::fs::read_to_string(&copy).expect("copy"),
        "[train]\neval_episodes = 7\n"
    );
    // And the edited file is another config: refused, the copy left as it was.
    let err = run_experiment(&more, &FakeLauncher::new(None), &stop, &no_events)
        .expect_err("edited config")
        .to_string();
    assert!(
        err.contains("another config")
            && err.contains("`train.eval_episodes` is 9, the runs had 7"),
        "{err}"
    );
    assert!(std::fs::read_to_string(&copy)
        .expect("copy")
        .ends_with("= 7\n"));
    // An edit that changes no value (a comment) is the same config.
    std::fs::write(&config, "# the first config\n[train]\neval_episodes = 7\n").expect("edit");
    run_experiment(&more, &FakeLauncher::new(None), &stop, &no_events).expect("same config");
}

#[test]
fn a_folder_from_before_budget_flags_stood_alone_goes_on_with_the_budget_it_had() {
    // Its runs had `--episodes 50` and the config's 10 minutes beside them; going on
    // without the minutes would have mixed two budgets under one manifest.
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    let stop = AtomicBool::new(false);
    run_experiment(&plan(&out), &FakeLauncher::new(None), &stop, &no_events).expect("first");
    let path = out.join("manifest.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).expect("read")).expect("json");
    json.as_object_mut().expect("object").remove("format");
    std::fs::write(&path, serde_json::to_string(&json).expect("json")).expect("write");
    let err = run_experiment(&plan(&out), &FakeLauncher::new(None), &stop, &no_events)
        .expect_err("another budget")
        .to_string();
    assert!(
        err.contains("--episodes 50 --minutes 10 (now --episodes 50)"),
        "{err}"
    );
    let mut same = plan(&out);
    same.budget.limits.minutes = Some(10.0);
    let m = run_experiment(&same, &FakeLauncher::new(None), &stop, &no_events).expect("same");
    assert_eq!(m.format, brickgrasp::experiment::MANIFEST_FORMAT);
}

#[test]
fn a_run_folder_a_training_still_writes_to_is_not_moved_aside() {
    // A folder without a checkpoint used to be moved to stale/ and started again even
    // while its training was in its first checkpoint period, writing on in the old place.
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    let run = out.join("sac-s0");
    std::fs::create_dir_all(&run).expect("mkdir");
    let held = brickgrasp::fsutil::lock(&run.join(".lock")).expect("lock");
    assert!(matches!(held, brickgrasp::fsutil::Lock::Held(_)));
    let one = ExperimentPlan {
        algos: vec!["sac".into()],
        seeds: vec![0],
        ..plan(&out)
    };
    let launcher = FakeLauncher::new(None);
    let stop = AtomicBool::new(false);
    let m = run_experiment(&one, &launcher, &stop, &no_events).expect("experiment");
    assert!(launcher.calls().is_empty());
    assert_eq!(m.count(RunStatus::Failed), 1);
    let why = m.runs[0].message.clone().unwrap_or_default();
    assert!(why.contains("a training writes to it"), "{why}");
    assert!(run.is_dir() && !out.join("stale").exists());
}

#[test]
fn a_second_experiment_on_a_folder_in_use_is_refused_before_it_launches() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    std::fs::create_dir_all(&out).expect("mkdir");
    let held = brickgrasp::fsutil::lock(&out.join(".lock")).expect("lock");
    assert!(matches!(held, brickgrasp::fsutil::Lock::Held(_)));
    let launcher = FakeLauncher::new(None);
    let stop = AtomicBool::new(false);
    let err = run_experiment(&plan(&out), &launcher, &stop, &no_events)
        .expect_err("in use")
        .to_string();
    assert!(err.contains("in use by another experiment"), "{err}");
    assert!(launcher.calls().is_empty() && !out.join("manifest.json").exists());
    drop(held);
    run_experiment(&plan(&out), &launcher, &stop, &no_events).expect("free again");
}

#[test]
fn experiment_runs_all_then_skips_done_and_resumes_unfinished() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp-tiny");
    let plan = plan(&out);
    let stop = AtomicBool::new(false);

    let launcher = FakeLauncher::new(None);
    let m = run_experiment(&plan, &launcher, &stop, &no_events).expect("experiment");
    assert_eq!(m.count(RunStatus::Done), 4);
    // --jobs 2: two trainings at a time, never more.
    let overlap = launcher
        .max_active
        .load(std::sync::atomic::Ordering::SeqCst);
    assert_eq!(overlap, 2);
    let calls = launcher.calls();
    assert_eq!(calls.len(), 4);
    for c in &calls {
        assert!(!c.contains(&"--resume".to_string()), "{c:?}");
        assert_eq!(&c[..2], ["train", "--algo"]);
        let tail = c.join(" ");
        assert!(
            tail.contains("--episodes 50") && tail.contains("--threads 1"),
            "{tail}"
        );
    }
    let sac1 = out.join("sac-s1").display().to_string();
    assert!(calls.iter().any(|c| c.join(" ")
        == format!("train --algo sac --seed 1 --out {sac1} --episodes 50 --threads 1")));

    let saved = Manifest::read(&out).expect("manifest");
    assert_eq!(saved.algorithms, vec!["sac", "sac-mean"]);
    assert_eq!(saved.seeds, vec![0, 1]);
    assert_eq!(saved.budget.limits.episodes, Some(50));
    assert!(saved.config_toml.contains("[task]"));
    assert!(!saved.code_version.is_empty() && saved.finished_at.is_some());
    assert!(saved
        .runs
        .iter()
        .all(|r| r.status == RunStatus::Done && !r.resumed));

    // Another budget over the same folder used to skip the finished runs and record the
    // new budget for them; now it is refused, and nothing is launched or rewritten.
    let mut longer = plan.clone();
    longer.budget.limits.episodes = Some(500);
    let none = FakeLauncher::new(None);
    let err = run_experiment(&longer, &none, &stop, &no_events)
        .expect_err("another budget")
        .to_string();
    assert!(
        err.contains("--episodes 50")
            && err.contains("--episodes 500")
            && err.contains("another --out"),
        "{err}"
    );
    assert!(none.calls().is_empty());
    assert_eq!(Manifest::read(&out).expect("manifest"), saved);
    // More seeds under the same budget are fine (checked by the run below).

    let rep_dir = out.join("report");
    let opts = options(400, 300);
    let rep = build_report(&out, &rep_dir, &opts).expect("report");
    assert_eq!(rep.aggregate.results.len(), 2);
    for f in [
        "results.md",
        "results.csv",
        "eval_success.png",
        "final_distance.png",
    ] {
        assert!(rep_dir.join(f).is_file(), "{f}");
    }

    // sac-mean-s1 interrupted after a checkpoint (no done.json), sac-s1 never started,
    // sac-mean-s0 died before its first checkpoint.
    std::fs::remove_file(out.join("sac-mean-s1/done.json")).expect("rm");
    std::fs::remove_dir_all(out.join("sac-s1")).expect("rm");
    std::fs::remove_file(out.join("sac-mean-s0/done.json")).expect("rm");
    std::fs::remove_dir_all(out.join("sac-mean-s0/checkpoint")).expect("rm");
    let again = FakeLauncher::new(None);
    let m = run_experiment(&plan, &again, &stop, &no_events).expect("again");
    let calls = again.calls();
    assert_eq!(calls.len(), 3, "{calls:?}");
    // The folder without checkpoint was kept aside and the run started afresh.
    let stale: Vec<_> = std::fs::read_dir(out.join("stale"))
        .expect("stale folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        stale.len() == 1 && stale[0].starts_with("sac-mean-s0-"),
        "{stale:?}"
    );
    assert!(calls
        .iter()
        .any(|c| c.join(" ").starts_with("train --algo sac-mean --seed 0 ")));
    assert!(out.join("sac-mean-s0/done.json").is_file());
    let mean1 = out.join("sac-mean-s1").display().to_string();
    assert!(calls
        .iter()
        .any(|c| c.join(" ") == format!("train --resume {mean1} --episodes 50 --threads 1")));
    assert!(calls
        .iter()
        .any(|c| c.join(" ").starts_with("train --algo sac --seed 1 ")));
    assert!(!calls.iter().flatten().any(|a| a.ends_with("/sac-s0")));
    assert_eq!(m.count(RunStatus::AlreadyDone), 1);
    assert_eq!(m.count(RunStatus::Done), 3);
    let resumed: Vec<&str> = m
        .runs
        .iter()
        .filter(|r| r.resumed)
        .map(|r| r.dir.as_str())
        .collect();
    assert_eq!(resumed, vec!["sac-mean-s1"]);
}

#[test]
fn a_failed_training_is_recorded_and_the_others_finish() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    let launcher = FakeLauncher::new(Some("sac-mean-s0"));
    let stop = AtomicBool::new(false);
    let m = run_experiment(&plan(&out), &launcher, &stop, &no_events).expect("experiment");
    assert_eq!(
        (m.count(RunStatus::Done), m.count(RunStatus::Failed)),
        (3, 1)
    );
    let failed = m
        .runs
        .iter()
        .find(|r| r.status == RunStatus::Failed)
        .expect("failed");
    assert_eq!(failed.dir, "sac-mean-s0");
    assert!(failed
        .message
        .as_deref()
        .is_some_and(|s| s.contains("exit status: 3")));

    // A training that exits cleanly without done.json is not counted as done.
    let out3 = tmp.path().join("exp3");
    let mut early = FakeLauncher::new(None);
    early.no_done = Some("sac-s1");
    let m = run_experiment(&plan(&out3), &early, &stop, &no_events).expect("experiment");
    assert_eq!(
        (m.count(RunStatus::Done), m.count(RunStatus::Failed)),
        (3, 1)
    );
    let r = m.runs.iter().find(|r| r.dir == "sac-s1").expect("run");
    assert!(r
        .message
        .as_deref()
        .is_some_and(|s| s.contains("without writing done.json")));

    // Stopped before anything starts: nothing launched, everything pending.
    let out2 = tmp.path().join("exp2");
    let stopped = AtomicBool::new(true);
    let idle = FakeLauncher::new(None);
    let m = run_experiment(&plan(&out2), &idle, &stopped, &no_events).expect("experiment");
    assert!(idle.calls().is_empty());
    assert_eq!(m.count(RunStatus::Pending), 4);
}

#[cfg(unix)]
fn script(path: &Path, body: &str) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::write(path, body).expect("script");
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).expect("chmod");
}

#[cfg(unix)]
#[test]
fn stopping_an_experiment_hands_its_trainings_one_sigterm() {
    // The experiment used to wait out the trainings' whole budget after a SIGTERM of
    // its own; a Ctrl-C at the terminal reached them besides, and a second signal makes
    // `train` exit without a checkpoint.
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    let fake = tmp.path().join("fake-train");
    // Counts the SIGTERMs it gets into <run>/terms, ends after the first.
    script(
        &fake,
        r#"#!/bin/sh
dir=""
while [ $# -gt 0 ]; do
  case "$1" in --out|--resume) dir="$2"; shift ;; esac
  shift
done
mkdir -p "$dir"
trap 'echo term >> "$dir/terms"; exit 0' TERM
touch "$dir/started"
i=0
while [ $i -lt 300 ]; do sleep 0.1; i=$((i+1)); done
"#,
    );
    let plan = ExperimentPlan {
        seeds: vec![0],
        algos: vec!["sac".into()],
        jobs: 1,
        ..plan(&out)
    };
    let launcher = brickgrasp::experiment::ProcessLauncher { program: fake };
    let stop = AtomicBool::new(false);
    let run = out.join("sac-s0");
    let t0 = std::time::Instant::now();
    let m = std::thread::scope(|scope| {
        let experiment = scope.spawn(|| run_experiment(&plan, &launcher, &stop, &no_events));
        while !run.join("started").exists() {
            assert!(t0.elapsed().as_secs() < 20, "the training never started");
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        experiment.join().expect("thread")
    })
    .expect("experiment");
    assert!(
        t0.elapsed().as_secs() < 20,
        "waited for the training's budget"
    );
    let terms = std::fs::read_to_string(run.join("terms")).expect("the training got a SIGTERM");
    assert_eq!(terms.lines().count(), 1, "{terms}");
    assert_eq!(m.count(RunStatus::Interrupted), 1);
}

#[cfg(unix)]
#[test]
fn job_files_leave_a_folder_a_training_still_writes_to() {
    // The job files moved a folder without a checkpoint aside in shell, lock or not.
    let has_flock = std::process::Command::new("flock")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_flock || !have("bash") {
        eprintln!("skipped: no flock(1) or bash here");
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    let run = out.join("sac-s0");
    std::fs::create_dir_all(&run).expect("mkdir");
    let fake = tmp.path().join("fake-train");
    script(
        &fake,
        "#!/bin/sh\necho started >> \"$(dirname \"$0\")/started\"\n",
    );
    let one = ExperimentPlan {
        algos: vec!["sac".into()],
        seeds: vec![0],
        ..plan(&out)
    };
    let held = brickgrasp::fsutil::lock(&run.join(".lock")).expect("lock");
    assert!(matches!(held, brickgrasp::fsutil::Lock::Held(_)));
    let parallel = emit_jobs(&one, JobsFormat::Parallel, &fake).expect("parallel");
    let line = std::fs::read_to_string(&parallel.path).expect("jobs");
    let o = std::process::Command::new("sh")
        .args(["-c", line.trim()])
        .output()
        .expect("sh");
    assert!(!o.status.success(), "{o:?}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("a training is writing to it"));
    let slurm = emit_jobs(&one, JobsFormat::Slurm, &fake).expect("slurm");
    let o = std::process::Command::new("bash")
        .arg(&slurm.path)
        .env("SLURM_ARRAY_TASK_ID", "0")
        .output()
        .expect("bash");
    assert!(!o.status.success(), "{o:?}");
    assert!(run.is_dir() && !out.join("stale").exists());
    assert!(!tmp.path().join("started").exists(), "nothing was started");
    // Once the lock is free the folder is moved aside and the run started, as before.
    drop(held);
    let o = std::process::Command::new("sh")
        .args(["-c", line.trim()])
        .output()
        .expect("sh");
    assert!(o.status.success(), "{o:?}");
    assert!(out.join("stale").is_dir() && tmp.path().join("started").is_file());
}

#[cfg(unix)]
fn have(program: &str) -> bool {
    std::process::Command::new(program)
        .arg("-c")
        .arg("true")
        .status()
        .is_ok_and(|s| s.success())
}

#[cfg(unix)]
#[test]
fn emitted_job_files_skip_done_runs_and_resume_unfinished_ones() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp shared");
    let calls = tmp.path().join("calls.txt");
    let fake = tmp.path().join("fake-train");
    script(
        &fake,
        &format!("#!/bin/sh\necho \"$@\" >> '{}'\n", calls.display()),
    );
    write_run(&out.join("sac-s0"), 0, 2, 1, 2); // done
    std::fs::create_dir_all(out.join("sac-s1/checkpoint")).expect("mkdir"); // unfinished
    std::fs::write(out.join("sac-s1/checkpoint/meta.json"), "{}").expect("ck");
    let plan = plan(&out);
    // sac-mean-s1 died before its first checkpoint: moved aside, then started afresh.
    let no_ck = out.join("sac-mean-s1");

    let check = |what: &str| {
        let text = std::fs::read_to_string(&calls).expect("calls");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{what}: {lines:?}");
        let s1 = out.join("sac-s1").display().to_string();
        assert!(lines
            .iter()
            .any(|l| l.starts_with(&format!("train --resume {s1} "))));
        assert_eq!(
            lines
                .iter()
                .filter(|l| l.starts_with("train --algo sac-mean --seed "))
                .count(),
            2,
            "{what}: {lines:?}"
        );
        assert!(!lines.iter().any(|l| l.contains("sac-s0")), "{what}");
        assert!(
            !no_ck.exists(),
            "{what}: the folder without checkpoint is still there"
        );
        let stale = std::fs::read_dir(out.join("stale")).expect("stale").count();
        assert!(stale >= 1, "{what}");
        std::fs::remove_file(&calls).expect("rm");
        lines.iter().map(|l| l.to_string()).collect::<Vec<_>>()
    };

    std::fs::create_dir_all(&no_ck).expect("mkdir");
    let emitted = emit_jobs(&plan, JobsFormat::Parallel, &fake).expect("parallel");
    assert_eq!(emitted.runs, 4);
    assert!(emitted.instructions.contains("parallel --jobs 2"));
    let jobs = std::fs::read_to_string(&emitted.path).expect("jobs");
    assert_eq!(jobs.lines().count(), 4);
    for line in jobs.lines() {
        let st = std::process::Command::new("sh")
            .args(["-c", line])
            .output()
            .expect("sh");
        assert!(st.status.success(), "{line}");
    }
    check("parallel");
    let m = Manifest::read(&out).expect("manifest");
    assert_eq!(m.launcher, "parallel");
    assert_eq!(m.count(RunStatus::AlreadyDone), 1);
    assert_eq!(m.count(RunStatus::Emitted), 3);

    if have("bash") {
        std::fs::create_dir_all(&no_ck).expect("mkdir");
        let emitted = emit_jobs(&plan, JobsFormat::Slurm, &fake).expect("slurm");
        let text = std::fs::read_to_string(&emitted.path).expect("script");
        assert!(text.contains("#SBATCH --array=0-3"), "{text}");
        assert!(emitted.instructions.contains("sbatch"));
        for i in 0..4 {
            let st = std::process::Command::new("bash")
                .arg(&emitted.path)
                .env("SLURM_ARRAY_TASK_ID", i.to_string())
                .env("SLURM_CPUS_PER_TASK", "3")
                .output()
                .expect("bash");
            assert!(st.status.success(), "task {i}: {st:?}");
        }
        let lines = check("slurm");
        assert!(
            lines.iter().all(|l| l.ends_with("--threads 3")),
            "{lines:?}"
        );
    }
}

/// A stand-in for `brickgrasp train`: parses --out / --resume and writes a finished run
/// folder (or fails for algorithm "fail").
#[cfg(unix)]
fn fake_train(path: &Path) {
    let header = metrics_header().join(",");
    script(
        path,
        &format!(
            r#"#!/bin/sh
echo "fake train $*"
dir=""
while [ $# -gt 0 ]; do
  case "$1" in --out|--resume) dir="$2"; shift ;; esac
  shift
done
case "$dir" in *fail-s*) echo "boom" >&2; exit 3 ;; esac
mkdir -p "$dir"
printf '%s\n' '{header}' '25,7500,1.5,-50,300,0.1,-40,280,0.2,,,,900' '50,14000,3,-30,260,0.3,-20,240,0.5,-1.5,2,0.1,950' > "$dir/metrics.csv"
printf '%s\n' episode,success,steps,return,distance_mm,rotation_deg,collided,unstable 0,1,120,5,4.5,6,0,0 1,0,384,-20,80,30,0,0 > "$dir/final_eval.csv"
mkdir -p "$dir/checkpoint" && echo '{{}}' > "$dir/checkpoint/meta.json"
echo '{{"episodes":50,"env_steps":14000,"wall_time_s":3.0}}' > "$dir/done.json"
"#
        ),
    );
}

#[cfg(unix)]
#[test]
fn experiment_and_plot_commands_work_with_a_stand_in_trainer() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let fake = tmp.path().join("fake-train");
    fake_train(&fake);
    let out = tmp.path().join("exp");
    let bin = env!("CARGO_BIN_EXE_brickgrasp");
    let run = |args: &[&str]| {
        std::process::Command::new(bin)
            .args(args)
            .output()
            .expect("run brickgrasp")
    };
    let out_s = out.display().to_string();
    let fake_s = fake.display().to_string();
    let shared_args = [
        "experiment",
        "--seeds",
        "2",
        "--episodes",
        "50",
        "--out",
        &out_s,
        "--jobs",
        "2",
        "--train-bin",
        &fake_s,
    ];
    let mut args = shared_args.to_vec();
    args.extend(["--algos", "sac,sac-mean"]);
    let o = run(&args);
    let stdout = common::success_stdout(&o);
    assert!(
        stdout.contains("| sac (baseline) | 2 (2) | 50.0 ± 0.0 |"),
        "{stdout}"
    );
    let log = std::fs::read_to_string(out.join("logs/sac-s0.log")).expect("log");
    assert!(
        log.contains("fake train train --algo sac --seed 0 --out "),
        "{log}"
    );
    for f in [
        "manifest.json",
        "report/results.md",
        "report/eval_success.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }

    let plots = tmp.path().join("plots");
    let o = run(&[
        "plot",
        "--runs",
        &out_s,
        "--out",
        &plots.display().to_string(),
        "--smooth",
        "2",
        "--width",
        "500",
        "--height",
        "300",
    ]);
    common::success_stdout(&o);
    let img = image::open(plots.join("eval_return.png")).expect("png");
    assert_eq!((img.width(), img.height()), (500, 300));
    let md = std::fs::read_to_string(plots.join("results.md")).expect("md");
    assert!(md.contains("trailing mean over 2 evaluation points"));

    // A failing trainer: the others still finish, the command says so and exits 1.
    let mut args = shared_args.to_vec();
    args.extend(["--algos", "sac,fail"]);
    let o = run(&args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("2 of 4 trainings failed"), "{stderr}");
    let m = Manifest::read(&out).expect("manifest");
    assert_eq!(m.count(RunStatus::AlreadyDone), 2);

    // Aggregate-only on a folder that is not there: one clear line, exit 1.
    let o = run(&[
        "experiment",
        "--aggregate-only",
        "--out",
        "/nonexistent/exp",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr.starts_with("error: --out /nonexistent/exp"),
        "{stderr}"
    );
    let _ = PathBuf::new();
}

/// The real trainer on the toy point task, tiny budget: every run folder, the manifest and
/// the report come out, curves of the seeds line up, and a second call trains nothing.
/// Needs the `train` subcommand; says so and returns when the binary has none.
#[test]
fn experiment_with_the_real_trainer_on_the_point_task() {
    let bin = env!("CARGO_BIN_EXE_brickgrasp");
    let has_train = std::process::Command::new(bin)
        .args(["train", "--help"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_train {
        eprintln!("skipped: this build has no `train` subcommand");
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    let out_s = out.display().to_string();
    let args = [
        "experiment",
        "--algos",
        "sac,sac-mean",
        "--seeds",
        "2",
        "--episodes",
        "50",
        "--task",
        "point",
        "--jobs",
        "1",
        "--threads",
        "1",
        "--out",
        &out_s,
    ];
    let t0 = std::time::Instant::now();
    let o = std::process::Command::new(bin)
        .args(args)
        .output()
        .expect("run");
    let stdout = common::success_stdout(&o);
    eprintln!(
        "4 point-task trainings of 50 episodes + report: {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    let m = Manifest::read(&out).expect("manifest");
    assert_eq!(m.count(RunStatus::Done), 4);
    // The manifest names the build that trained, as `--version` does, not whatever the
    // checkout held when the experiment ran.
    let version = std::process::Command::new(bin)
        .arg("--version")
        .output()
        .expect("--version");
    let version = String::from_utf8_lossy(&version.stdout).trim().to_string();
    let built_from = match version.split_once(" (") {
        Some((_, described)) => described.trim_end_matches(')').to_string(),
        None => version.clone(),
    };
    assert_eq!(m.code_version, built_from, "{version}");
    for run in ["sac-s0", "sac-s1", "sac-mean-s0", "sac-mean-s1"] {
        for f in ["config.toml", "metrics.csv", "final_eval.csv", "done.json"] {
            assert!(out.join(run).join(f).is_file(), "{run}/{f}");
        }
    }
    assert!(stdout.contains("| sac (baseline) | 2 (2) |"), "{stdout}");
    assert!(stdout.contains("| sac-mean | 2 (2) |"), "{stdout}");
    // Both seeds land on the same evaluation grid, whatever their episode overshoot.
    let curves = std::fs::read_to_string(out.join("report/curves.csv")).expect("curves");
    for ep in [25, 50] {
        let row = curves
            .lines()
            .find(|l| l.starts_with(&format!("sac,eval/success_rate,{ep},")))
            .unwrap_or_else(|| panic!("no point at {ep}:\n{curves}"));
        assert_eq!(row.split(',').nth(4), Some("2"), "{row}");
    }
    assert!(out.join("report/eval_success.png").is_file());

    let log_len = std::fs::metadata(out.join("logs/sac-s0.log"))
        .expect("log")
        .len();
    let o = std::process::Command::new(bin)
        .args(args)
        .output()
        .expect("run again");
    assert!(o.status.success());
    let m = Manifest::read(&out).expect("manifest");
    assert_eq!(m.count(RunStatus::AlreadyDone), 4);
    let again = std::fs::metadata(out.join("logs/sac-s0.log"))
        .expect("log")
        .len();
    assert_eq!(log_len, again, "a finished run was launched again");
}

/// A Slurm array task without Slurm, stopped by SIGTERM: the emitted `jobs.slurm` under
/// bash with the array variables set, a stand-in `scontrol` that records its calls, and a
/// stand-in `squeue` that says the task is `state`. The SIGTERM that
/// `--signal=B:TERM@120` sends to the batch shell reaches the real training, which
/// checkpoints and exits 143. Returns the temporary folder, the experiment folder, the
/// emitted array script, the scontrol calls file and a command for the task's next attempt.
#[cfg(unix)]
fn slurm_task_stopped_by_sigterm(
    state: &str,
) -> (
    tempfile::TempDir,
    PathBuf,
    PathBuf,
    PathBuf,
    Box<dyn Fn() -> std::process::Command>,
) {
    let bin = Path::new(env!("CARGO_BIN_EXE_brickgrasp"));
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    let stubs = tmp.path().join("bin");
    std::fs::create_dir_all(&stubs).expect("mkdir");
    let requeued = tmp.path().join("scontrol.txt");
    script(
        &stubs.join("scontrol"),
        &format!("#!/bin/sh\necho \"$@\" >> '{}'\n", requeued.display()),
    );
    script(&stubs.join("squeue"), &format!("#!/bin/sh\necho {state}\n"));
    let one = ExperimentPlan {
        algos: vec!["sac".into()],
        seeds: vec![0],
        budget: RunBudget {
            limits: brickgrasp::train::Budget {
                minutes: Some(0.15),
                ..Default::default()
            },
            worlds: Some(2),
            task: Some("point".into()),
        },
        jobs: 1,
        ..plan(&out)
    };
    let opts = brickgrasp::experiment::SlurmOptions {
        time: Some("10".into()),
        max_running: Some(1),
        ..Default::default()
    };
    let emitted =
        brickgrasp::experiment::emit_jobs_with(&one, JobsFormat::Slurm, bin, &opts).expect("slurm");
    let text = std::fs::read_to_string(&emitted.path).expect("script");
    for line in [
        "#SBATCH --array=0-0%1",
        "#SBATCH --time=10",
        "#SBATCH --signal=B:TERM@120",
        "#SBATCH --requeue",
        "#SBATCH --open-mode=append",
    ] {
        assert!(text.contains(line), "{line}:\n{text}");
    }
    let path = format!(
        "{}:{}",
        stubs.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let array = emitted.path.clone();
    let task = move || {
        let mut c = std::process::Command::new("bash");
        c.arg(&array)
            .env("PATH", &path)
            .env("SLURM_JOB_ID", "77")
            .env("SLURM_ARRAY_JOB_ID", "76")
            .env("SLURM_ARRAY_TASK_ID", "0")
            .env("SLURM_CPUS_PER_TASK", "1")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
        c
    };
    let run = out.join("sac-s0");
    let child = task().spawn().expect("bash");
    let t0 = std::time::Instant::now();
    while !run.join(run_dir::METRICS).is_file() {
        assert!(t0.elapsed().as_secs() < 60, "training never started");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(500));
    let pid = i32::try_from(child.id()).expect("pid");
    // SAFETY: signals the batch shell this test started, as Slurm's B: signal does.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGTERM) }, 0);
    let o = child.wait_with_output().expect("wait");
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(o.status.code(), Some(143), "{log}");
    assert!(run_dir::checkpoint_meta(&run).is_file(), "{log}");
    assert!(!run.join(run_dir::DONE).exists(), "{log}");
    let array = emitted.path;
    (tmp, out, array, requeued, Box::new(task))
}

/// The time limit's SIGTERM finds the task running: it requeues itself, its second
/// attempt resumes and finishes, and the report job closes the manifest.
#[cfg(unix)]
#[test]
fn a_slurm_task_hands_sigterm_to_its_training_requeues_and_resumes() {
    if !have("bash") {
        eprintln!("skipped: no bash here");
        return;
    }
    let (_tmp, out, _array, requeued, task) = slurm_task_stopped_by_sigterm("RUNNING");
    let run = out.join("sac-s0");
    let calls = std::fs::read_to_string(&requeued).expect("scontrol was called");
    assert_eq!(calls.trim(), "requeue 76_0");

    // The requeued attempt resumes the checkpoint and finishes.
    let o = task().output().expect("second attempt");
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{log}");
    assert!(
        !out.join("stale").exists(),
        "resumed, not started over: {log}"
    );
    assert!(run.join(run_dir::DONE).is_file(), "{log}");
    assert_eq!(
        std::fs::read_to_string(&requeued)
            .expect("calls")
            .lines()
            .count(),
        1
    );
    let m = Manifest::read(&out).expect("manifest");
    assert_eq!(
        m.status,
        Some(brickgrasp::experiment::ExperimentStatus::Submitted)
    );
    assert!(m.finished_at.is_none());

    // The report job: the report, and the manifest closed.
    let report = out.join("report.slurm");
    let o = std::process::Command::new("bash")
        .arg(&report)
        .output()
        .expect("report job");
    assert!(o.status.success(), "{o:?}");
    assert!(out.join("report/results.md").is_file());
    let m = Manifest::read(&out).expect("manifest");
    assert_eq!(m.count(RunStatus::Done), 1, "{:?}", m.runs);
    assert!(m.runs[0].finished_at.is_some() && m.finished_at.is_some());
    assert_eq!(
        m.status,
        Some(brickgrasp::experiment::ExperimentStatus::Done)
    );
}

/// Regression (the end-to-end run on a real Slurm, tests/slurm/e2e.sh): a `scancel` also
/// sends SIGTERM, and the task used to requeue itself, so a cancelled training ran on. A
/// task that is no longer running (cancelled, or requeued already) is not requeued.
#[cfg(unix)]
#[test]
fn a_cancelled_slurm_task_does_not_requeue_itself() {
    if !have("bash") {
        eprintln!("skipped: no bash here");
        return;
    }
    for state in ["CANCELLED", "COMPLETING"] {
        let (_tmp, _out, _array, requeued, _task) = slurm_task_stopped_by_sigterm(state);
        assert!(
            !requeued.exists(),
            "{state:?}: scontrol was called: {:?}",
            std::fs::read_to_string(&requeued)
        );
    }
}

/// `submit.sh` submits the array, then the report job depending on the whole array.
#[cfg(unix)]
#[test]
fn submit_sh_makes_the_report_job_wait_for_the_whole_array() {
    if !have("bash") {
        eprintln!("skipped: no bash here");
        return;
    }
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    let stubs = tmp.path().join("bin");
    std::fs::create_dir_all(&stubs).expect("mkdir");
    let calls = tmp.path().join("sbatch.txt");
    // The array gets id 4242 (with a cluster name, as --parsable prints on a federation).
    script(
        &stubs.join("sbatch"),
        &format!(
            "#!/bin/sh\necho \"$@\" >> '{}'\ncase \"$*\" in *jobs.slurm*) echo '4242;main' ;; *) echo 4243 ;; esac\n",
            calls.display()
        ),
    );
    let emitted = brickgrasp::experiment::emit_jobs_with(
        &plan(&out),
        JobsFormat::Slurm,
        Path::new("/bin/true"),
        &Default::default(),
    )
    .expect("slurm");
    assert_eq!(
        emitted.also,
        [out.join("report.slurm"), out.join("submit.sh")]
    );
    assert!(emitted.instructions.contains("submit.sh"));
    let o = std::process::Command::new("bash")
        .arg(out.join("submit.sh"))
        .arg("--qos=long")
        .env(
            "PATH",
            format!(
                "{}:{}",
                stubs.display(),
                std::env::var("PATH").unwrap_or_default()
            ),
        )
        .output()
        .expect("submit.sh");
    assert!(o.status.success(), "{o:?}");
    let text = std::fs::read_to_string(&calls).expect("calls");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2, "{lines:?}");
    assert!(lines[0].starts_with("--parsable --qos=long ") && lines[0].ends_with("jobs.slurm"));
    assert!(
        lines[1].contains("--dependency=afterany:4242 ") && lines[1].ends_with("report.slurm"),
        "{lines:?}"
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("4243"));
    let report = std::fs::read_to_string(out.join("report.slurm")).expect("report.slurm");
    assert!(
        report.contains("experiment --aggregate-only --out"),
        "{report}"
    );
}

/// The report job's manifest update: each run's end as its folder shows it.
#[test]
fn closing_the_manifest_records_how_each_run_ended() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("exp");
    emit_jobs(&plan(&out), JobsFormat::Parallel, Path::new("/bin/true")).expect("emit");
    write_run(&out.join("sac-s0"), 0, 2, 1, 2); // done
    std::fs::create_dir_all(out.join("sac-s1/checkpoint")).expect("mkdir"); // interrupted
    std::fs::write(out.join("sac-s1/checkpoint/meta.json"), "{}").expect("ck");
    std::fs::create_dir_all(out.join("sac-mean-s0")).expect("mkdir"); // died early
    let m = brickgrasp::experiment::close_manifest(&out)
        .expect("close")
        .expect("a manifest");
    let status = |dir: &str| {
        m.runs
            .iter()
            .find(|r| r.dir == dir)
            .map(|r| r.status)
            .expect(dir)
    };
    assert_eq!(status("sac-s0"), RunStatus::Done);
    assert_eq!(status("sac-s1"), RunStatus::Interrupted);
    assert_eq!(status("sac-mean-s0"), RunStatus::Failed);
    assert_eq!(status("sac-mean-s1"), RunStatus::Failed, "never started");
    assert!(m.finished_at.is_some());
    assert_eq!(
        m.status,
        Some(brickgrasp::experiment::ExperimentStatus::Incomplete)
    );
    assert_eq!(Manifest::read(&out).expect("read"), m);
    // No manifest: nothing to close.
    assert!(brickgrasp::experiment::close_manifest(tmp.path())
        .expect("none")
        .is_none());
}

/// When nothing succeeded the median cells hold the medians of all rollouts, marked.
#[test]
fn without_successes_the_medians_are_of_all_rollouts_and_say_so() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let root = tmp.path().join("exp");
    for seed in 0..2 {
        write_run(&root.join(format!("sac-s{seed}")), seed, 2, 0, 4);
    }
    let out = root.join("report");
    build_report(&root, &out, &options(320, 200)).expect("report");
    let md = std::fs::read_to_string(out.join("results.md")).expect("md");
    assert!(
        md.contains("| 80.00 (all rollouts) | 40.00 (all rollouts) | 0 / 8 |"),
        "{md}"
    );
    assert!(
        md.contains("where none succeeded, over all of them"),
        "{md}"
    );
    let csv = std::fs::read_to_string(out.join("results.csv")).expect("csv");
    assert_eq!(csv_field(&csv, "sac", "median_distance_mm"), "");
    assert_eq!(csv_field(&csv, "sac", "median_distance_all_mm"), "80.0000");
}
