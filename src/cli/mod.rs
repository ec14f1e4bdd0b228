//! Subcommand implementations (binary only: `anyhow` and progress bars live here).

pub mod bench;
pub mod config;
pub mod curves;
pub mod eval;
pub mod experiment;
pub mod export;
pub mod perception;
pub mod plot;
pub mod render;
pub mod runs;
pub mod train;
