//! `[env]`: how many worlds step side by side, on how many threads.

use super::{check_at_least, check_at_most, limits};
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// Vectorised environment settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Number of parallel worlds. Default 8 (16 measured: docs/learning.md, recipe W).
    pub worlds: usize,
    /// Threads stepping the worlds (0 = all cores). Default 0.
    pub threads: usize,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            worlds: 8,
            threads: 0,
        }
    }
}

impl EnvConfig {
    /// Reject values out of range, naming the key.
    pub fn validate(&self) -> Result<()> {
        check_at_least("env.worlds", self.worlds, 1)?;
        check_at_most("env.worlds", self.worlds, limits::WORLDS)?;
        check_at_most("env.threads", self.threads, limits::THREADS)
    }
}
