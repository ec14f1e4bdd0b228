//! The comparison as a set of ordinary `train` runs: one run folder per (algorithm, seed)
//! under the experiment folder, each trained by a child process of the same binary, so a
//! run can be resumed, inspected or re-evaluated like any other. A run with `done.json`
//! is skipped, one with a checkpoint is resumed, a missing one is started, and a folder
//! with neither (killed before its first checkpoint) is moved to `stale/` and restarted.
//!
//! Beyond one machine the same commands are written out as a Slurm array script or a
//! GNU parallel job list ([`emit_jobs`]); scheduling is left to those tools. For Slurm
//! the report is a job of its own that waits for the whole array and then closes the
//! manifest ([`close_manifest`]).

mod jobs;
mod launch;
mod manifest;
mod plan;
mod slurm;

pub use jobs::*;
pub use launch::*;
pub use manifest::*;
pub use plan::*;
pub use slurm::{check_mem, parse_time, SlurmOptions, EXIT_SIGTERM, SIGNAL_LEAD_S};

#[cfg(test)]
mod tests {
    use super::jobs::sq;
    use super::*;
    use std::time::UNIX_EPOCH;

    #[test]
    fn seeds_parse_as_count_range_or_list() {
        assert_eq!(parse_seeds("3").expect("count"), vec![0, 1, 2]);
        assert_eq!(parse_seeds("2..5").expect("range"), vec![2, 3, 4]);
        assert_eq!(parse_seeds("7,1").expect("list"), vec![7, 1]);
        // The last two used to abort on allocating every seed.
        for bad in [
            "0",
            "5..5",
            "1,1",
            "x",
            "-1",
            "18446744073709551615",
            "0..100000000000",
        ] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn algos_are_folder_safe_and_unique() {
        assert_eq!(
            parse_algos(DEFAULT_ALGOS).expect("default"),
            vec!["sac", "sac-mean", "sac-median"]
        );
        for bad in ["", "sac,sac", "SAC", "sac/../x"] {
            assert!(parse_algos(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn rfc3339_of_known_instants() {
        let t =
            |s: u64| crate::civil_time::utc_rfc3339(UNIX_EPOCH + std::time::Duration::from_secs(s));
        assert_eq!(t(0), "1970-01-01T00:00:00Z");
        assert_eq!(t(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(t(1_717_243_199), "2024-06-01T11:59:59Z");
    }

    #[test]
    fn a_run_budget_is_handed_to_train_and_checked() {
        let budget = RunBudget {
            limits: crate::train::Budget {
                steps: Some(1000),
                minutes: Some(2.5),
                ..Default::default()
            },
            worlds: Some(8),
            task: None,
        };
        assert_eq!(
            budget.train_flags(),
            ["--steps", "1000", "--minutes", "2.5", "--worlds", "8"].map(String::from)
        );
        let plan = |budget: RunBudget| ExperimentPlan {
            out: "exp".into(),
            algos: vec!["sac".into()],
            seeds: vec![0],
            budget,
            config: None,
            jobs: 1,
            threads_per_job: 1,
        };
        assert!(plan(budget.clone()).validate().is_ok());
        // The budget's own checks (train::budget's tests) run before anything launches.
        let mut no_budget = RunBudget::default();
        no_budget.limits.minutes = Some(0.0);
        let err = plan(no_budget)
            .validate()
            .expect_err("no budget")
            .to_string();
        assert!(err.contains("no budget"), "{err}");
        let no_worlds = RunBudget {
            worlds: Some(0),
            ..budget
        };
        let err = plan(no_worlds)
            .validate()
            .expect_err("0 worlds")
            .to_string();
        assert!(err.contains("worlds"), "{err}");
    }

    #[test]
    fn threads_split_the_cores() {
        assert_eq!(threads_per_job(3, 16), 5);
        assert_eq!(threads_per_job(4, 2), 1);
        assert_eq!(threads_per_job(0, 8), 8);
    }

    #[test]
    fn quoting_is_shell_safe() {
        assert_eq!(sq("runs/exp-a"), "runs/exp-a");
        assert_eq!(sq("my dir"), "'my dir'");
        assert_eq!(sq("it's"), r"'it'\''s'");
    }
}
