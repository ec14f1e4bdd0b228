//! Finding and loading run folders.

use anyhow::{bail, Result};
use brickgrasp::config::Config;
use brickgrasp::policy::Policy;
use std::path::Path;

/// The trained policy of a run folder with the config it was trained under.
pub fn load_trained(run: &Path) -> Result<(Config, Box<dyn Policy>)> {
    if !run.is_dir() {
        bail!("run folder {} does not exist", run.display());
    }
    Ok(brickgrasp::train::load_policy(run)?)
}
