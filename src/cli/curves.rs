//! `brickgrasp curves`: held-out success against wall minutes and env steps, mean and
//! 95 % band over the seeds of each group of run folders.

use anyhow::{bail, Context, Result};
use brickgrasp::report::{learning, plot::Size};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct CurvesArgs {
    /// A group of run folders drawn as one band: `LABEL=DIR,DIR,...` (repeatable).
    #[arg(long = "group", required = true)]
    pub groups: Vec<String>,
    /// Folder for the figures and `learning_curves.csv`.
    #[arg(long)]
    pub out: PathBuf,
    /// Figure width, pixels.
    #[arg(long, default_value_t = 1200)]
    pub width: u32,
    /// Figure height, pixels.
    #[arg(long, default_value_t = 750)]
    pub height: u32,
}

fn parse_group(spec: &str) -> Result<(String, Vec<PathBuf>)> {
    let Some((label, dirs)) = spec.split_once('=') else {
        bail!("--group {spec}: expected LABEL=DIR,DIR,...");
    };
    let dirs: Vec<PathBuf> = dirs
        .split(',')
        .filter(|d| !d.is_empty())
        .map(PathBuf::from)
        .collect();
    if label.is_empty() || dirs.is_empty() {
        bail!("--group {spec}: expected LABEL=DIR,DIR,...");
    }
    for d in &dirs {
        if !d.is_dir() {
            bail!("--group {spec}: {} is not a folder", d.display());
        }
    }
    Ok((label.to_string(), dirs))
}

pub fn run(args: &CurvesArgs) -> Result<()> {
    for (name, v) in [("width", args.width), ("height", args.height)] {
        if !(200..=8000).contains(&v) {
            bail!("--{name} {v}: must be between 200 and 8000 pixels");
        }
    }
    let groups = args
        .groups
        .iter()
        .map(|g| parse_group(g))
        .collect::<Result<Vec<_>>>()?;
    let size = Size {
        width: args.width,
        height: args.height,
    };
    let written = learning::draw(&groups, &args.out, size)
        .with_context(|| format!("drawing learning curves into {}", args.out.display()))?;
    for p in written {
        println!("{}", p.display());
    }
    Ok(())
}
