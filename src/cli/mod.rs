//! Subcommand implementations (binary only: `anyhow` and progress bars live here).

pub mod config;
pub mod experiment;
pub mod plot;
