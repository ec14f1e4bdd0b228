//! `config_version`: the layout of a config file. Every saved config carries this build's
//! version, so that a build reading it knows which keys the file's build had: a key an
//! older layout may lack takes the value that build behaved with, not today's default.
//!
//! The versions:
//! * 0 (no `config_version` key): every layout from before the key. Files of the earliest
//!   of them may lack `agent.actor_average_rate`, which then is 0 (no averaged actor
//!   before the key existed); files saved later have it written out.
//! * 1: the version key itself; a saved config writes every key out.
//!
//! A config written by hand reads with today's defaults for the keys it leaves out
//! ([`Config::from_toml_str`]); the migration is for configs a run saved
//! ([`Config::from_saved_toml`], [`Config::as_saved`]).

use super::Config;
use crate::error::{Error, Result};
use serde::de::IgnoredAny;
use serde::Deserialize;

/// The layout version this build writes and reads up to.
pub const CONFIG_VERSION: u32 = 1;

/// What a config document says about its own layout, read from the same document before
/// the config itself (any format serde reads: the TOML of a `config.toml`, the `config`
/// object of a checkpoint's JSON). It reads only the keys it names.
#[derive(Clone, Debug, Default, Deserialize)]
pub struct Layout {
    /// `config_version`; absent = 0.
    #[serde(default)]
    config_version: u64,
    #[serde(default)]
    agent: AgentKeys,
}

/// The `[agent]` keys of version 0 that a file may lack.
#[derive(Clone, Debug, Default, Deserialize)]
struct AgentKeys {
    actor_average_rate: Option<IgnoredAny>,
}

impl Layout {
    /// The document's `config_version` (0 when absent).
    pub fn version(&self) -> u64 {
        self.config_version
    }

    /// Refuse a version newer than this build's (`origin` names the document).
    pub fn check(&self, origin: &str) -> Result<()> {
        if self.config_version > u64::from(CONFIG_VERSION) {
            return Err(Error::ConfigParse {
                path: origin.to_string(),
                message: format!(
                    "config_version = {} is newer than this build reads ({CONFIG_VERSION}): it was written by a later build",
                    self.config_version
                ),
            });
        }
        Ok(())
    }
}

/// Give `cfg`, read from a document of `layout`, the values the build that saved it
/// behaved with for the keys its layout may lack.
pub(super) fn migrate(cfg: &mut Config, layout: &Layout) {
    if layout.config_version == 0 && layout.agent.actor_average_rate.is_none() {
        cfg.agent.actor_average_rate = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_old_config_without_the_version_loads_as_before() {
        // Written by hand: the keys it leaves out take today's defaults.
        let text = "seed = 3\n[agent]\nbatch_size = 128\n";
        let cfg = Config::from_toml_str(text, "old.toml").expect("loads");
        assert_eq!(cfg.config_version, CONFIG_VERSION);
        assert_eq!(cfg.seed, 3);
        assert_eq!(
            cfg.agent.actor_average_rate,
            Config::default().agent.actor_average_rate
        );
        // Saved by a run before the averaged actor existed: it ran without one.
        let saved = Config::from_saved_toml(text, "old/config.toml").expect("loads");
        assert_eq!(saved.agent.actor_average_rate, 0.0);
        assert_eq!(saved.config_version, CONFIG_VERSION);
        // Saved by a later unversioned build, with the key written out: kept as it ran.
        let written = "[agent]\nactor_average_rate = 0.001\n";
        let kept = Config::from_saved_toml(written, "later/config.toml").expect("loads");
        assert_eq!(kept.agent.actor_average_rate, 0.001);
        // The same from a checkpoint's JSON.
        let json: serde_json::Value = serde_json::json!({"seed": 3, "agent": {"batch_size": 128}});
        let layout = Layout::deserialize(&json).expect("layout");
        assert_eq!(layout.version(), 0);
        let from_json: Config = serde_json::from_value(json).expect("config");
        let from_json = from_json.as_saved(&layout, "meta.json").expect("as saved");
        assert_eq!(from_json, saved);
    }

    #[test]
    fn a_saved_config_carries_the_current_version_and_round_trips() {
        let mut cfg = Config::default();
        cfg.agent.actor_average_rate = 0.01;
        cfg.seed = 7;
        let text = cfg.to_toml().expect("toml");
        let declared: toml::Table = toml::from_str(&text).expect("table");
        assert_eq!(
            declared.get("config_version"),
            Some(&toml::Value::Integer(i64::from(CONFIG_VERSION)))
        );
        let back = Config::from_saved_toml(&text, "config.toml").expect("reads");
        assert_eq!(back, cfg.resolved());
        assert_eq!(back.to_toml().expect("toml"), text);
        let json = serde_json::to_value(cfg.resolved()).expect("json");
        assert_eq!(json["config_version"], CONFIG_VERSION);
        let layout = Layout::deserialize(&json).expect("layout");
        assert_eq!(layout.version(), u64::from(CONFIG_VERSION));
    }

    #[test]
    fn a_version_newer_than_this_build_is_refused_naming_the_key() {
        let newer = CONFIG_VERSION + 1;
        // Before the keys it may hold that this build does not know.
        let text = format!("config_version = {newer}\n[agent]\nsome_later_key = 1\n");
        for result in [
            Config::from_toml_str(&text, "new.toml"),
            Config::from_saved_toml(&text, "new.toml"),
        ] {
            let msg = result.expect_err("too new").to_string();
            assert!(
                msg.contains("config_version") && msg.contains(&newer.to_string()),
                "{msg}"
            );
            assert_eq!(msg.lines().count(), 1, "{msg}");
        }
        let json = serde_json::json!({ "config_version": newer });
        let layout = Layout::deserialize(&json).expect("layout");
        let err = Config::default()
            .as_saved(&layout, "meta.json")
            .expect_err("too new");
        assert!(err.to_string().contains("config_version"), "{err}");
    }
}
