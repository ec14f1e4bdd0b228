//! Subcommand implementations (binary only: `anyhow` and progress bars live here).

pub mod config;
pub mod bench;
pub mod eval;
pub mod runs;
