//! `brickgrasp config`: print the resolved configuration.

use anyhow::Result;
use brickgrasp::config::Config;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct ConfigArgs {
    /// TOML file to load instead of the defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// Load `--config` (validated) or the defaults.
pub fn load(path: Option<&std::path::Path>) -> Result<Config> {
    Ok(match path {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    })
}

pub fn run(args: &ConfigArgs) -> Result<()> {
    let cfg = load(args.config.as_deref())?;
    print!("{}", cfg.to_toml()?);
    Ok(())
}
