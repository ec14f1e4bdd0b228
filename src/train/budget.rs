//! A training budget given as flags (`--episodes`, `--steps`, `--minutes`), the same
//! for `train` and for every run of `experiment`, and the one rule of how it replaces
//! the configured budget (`[train]` episodes, steps and minutes).

use crate::config::TrainConfig;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Budget flags; `None` keeps the config's. A flag given alone is the whole budget:
/// `--steps N` trains N steps, with no time limit left from the config to cut it short
/// by however loaded the machine is. Given together, the run ends at whichever comes
/// first.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct Budget {
    /// Training budget in episodes, of each run for `experiment` (the study: 15000).
    /// Without --minutes it replaces the configured budget, the time budget included.
    #[arg(long, conflicts_with = "steps")]
    pub episodes: Option<u64>,
    /// Training budget in environment steps, instead of episodes. Without --minutes it
    /// replaces the configured budget, the time budget included.
    #[arg(long)]
    #[serde(default)]
    pub steps: Option<u64>,
    /// Wall-clock budget in minutes (alone it replaces the configured budget; with
    /// --episodes/--steps, whichever ends first). Stops with a checkpoint and the final
    /// evaluation.
    #[arg(long)]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub minutes: Option<f64>,
}

impl Budget {
    /// Refuse flags that leave no budget or name two: minutes that are not a finite
    /// number of 0 or more; flags whose every value is 0 (0 means "no limit of this
    /// kind", as in the config, so `--episodes 0 --minutes 5` is five minutes, but
    /// `--minutes 0` alone would never end); episodes and steps together.
    pub fn validate(&self) -> Result<()> {
        let refuse = |name, reason: String| Err(Error::InvalidArgument { name, reason });
        if let Some(m) = self.minutes.filter(|m| !m.is_finite() || *m < 0.0) {
            return refuse(
                "--minutes",
                format!("{m} is not a number of minutes (0 or more)"),
            );
        }
        let given = self.episodes.is_some() || self.steps.is_some() || self.minutes.is_some();
        let some_limit = self.episodes.is_some_and(|n| n > 0)
            || self.steps.is_some_and(|n| n > 0)
            || self.minutes.is_some_and(|m| m > 0.0);
        if given && !some_limit {
            return refuse(
                "--episodes/--steps/--minutes",
                "every budget flag given is 0 (no limit), which leaves no budget".into(),
            );
        }
        if self.episodes.is_some() && self.steps.is_some() {
            return refuse(
                "--episodes/--steps",
                "give the budget in episodes or in steps, not both".into(),
            );
        }
        Ok(())
    }

    /// Put the flags given in place of `train`'s budget (the rule in [`Budget`]).
    pub fn apply(&self, train: &mut TrainConfig) {
        if self.episodes.is_none() && self.steps.is_none() && self.minutes.is_none() {
            return;
        }
        train.episodes = self.episodes.unwrap_or(0);
        train.steps = self.steps.unwrap_or(0);
        train.minutes = self.minutes.unwrap_or(0.0);
    }

    /// The episode count given, if it limits anything (0 = no episode limit).
    pub fn episode_limit(&self) -> Option<u64> {
        self.episodes.filter(|&n| n > 0)
    }

    /// The flags that hand this budget on to `train` (none for the config's own).
    pub fn flags(&self) -> Vec<String> {
        let mut a: Vec<String> = Vec::new();
        if let Some(n) = self.episodes {
            a.extend(["--episodes".into(), n.to_string()]);
        }
        if let Some(n) = self.steps {
            a.extend(["--steps".into(), n.to_string()]);
        }
        if let Some(m) = self.minutes {
            a.extend(["--minutes".into(), m.to_string()]);
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn applied(budget: Budget) -> (u64, u64, f64) {
        let mut train = TrainConfig {
            episodes: 500,
            steps: 0,
            minutes: 10.0,
            ..TrainConfig::default()
        };
        budget.apply(&mut train);
        (train.episodes, train.steps, train.minutes)
    }

    #[test]
    fn a_flag_given_alone_is_the_whole_budget() {
        assert_eq!(applied(Budget::default()), (500, 0, 10.0), "the config's");
        let steps = Budget {
            steps: Some(400),
            ..Budget::default()
        };
        assert_eq!(applied(steps.clone()), (0, 400, 0.0), "no time limit left");
        let minutes = Budget {
            minutes: Some(2.5),
            ..Budget::default()
        };
        assert_eq!(applied(minutes), (0, 0, 2.5), "no episode count left");
        let both = Budget {
            minutes: Some(1.0),
            ..steps
        };
        assert_eq!(applied(both.clone()), (0, 400, 1.0), "whichever ends first");
        assert_eq!(both.flags(), ["--steps", "400", "--minutes", "1"]);
    }

    #[test]
    fn budgets_that_never_end_or_name_two_units_are_refused() {
        let cases = [
            (Some(0), None, None, "leaves no budget"),
            (None, None, Some(0.0), "leaves no budget"),
            (None, Some(0), Some(0.0), "leaves no budget"),
            (None, None, Some(-1.0), "0 or more"),
            (None, None, Some(f64::NAN), "0 or more"),
            (None, None, Some(f64::INFINITY), "0 or more"),
            (Some(5), Some(500), None, "not both"),
        ];
        for (episodes, steps, minutes, needle) in cases {
            let b = Budget {
                episodes,
                steps,
                minutes,
            };
            let err = b.validate().expect_err(needle).to_string();
            assert!(err.contains(needle), "{b:?}: {err}");
        }
        let zero_minutes_with_steps = Budget {
            steps: Some(10),
            minutes: Some(0.0),
            ..Budget::default()
        };
        zero_minutes_with_steps
            .validate()
            .expect("0 minutes = no time limit");
        // 0 episodes = no episode limit, as in the config: the minutes are the budget.
        let minutes_only = Budget {
            episodes: Some(0),
            minutes: Some(5.0),
            ..Budget::default()
        };
        minutes_only.validate().expect("five minutes");
        assert_eq!(applied(minutes_only), (0, 0, 5.0));
    }
}
