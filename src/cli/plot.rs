//! `brickgrasp plot`: redraw the report (tables and figures) from existing run folders.

use anyhow::{bail, Context, Result};
use brickgrasp::experiment::parse_algos;
use brickgrasp::report::{self, plot::Size, ReportOptions};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct PlotArgs {
    /// Experiment folder holding `<algo>-s<seed>/` run folders.
    #[arg(long)]
    pub runs: PathBuf,
    /// Where the report goes (default: RUNS/report).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Trailing smoothing window of the curves, in evaluation points (1 = none).
    #[arg(long, default_value_t = 1)]
    pub smooth: usize,
    /// Algorithm order, comma-separated; the first is the baseline (default: the
    /// manifest's, else sac, sac-mean, sac-median).
    #[arg(long)]
    pub algos: Option<String>,
    /// Figure width, pixels.
    #[arg(long, default_value_t = 1200)]
    pub width: u32,
    /// Figure height, pixels.
    #[arg(long, default_value_t = 750)]
    pub height: u32,
}

/// Build the report and print where it went, the runs left out and the results table.
pub fn report(runs: &Path, out: &Path, opts: &ReportOptions) -> Result<report::ReportOutput> {
    let rep = report::build_report(runs, out, opts)
        .with_context(|| format!("building the report of {}", runs.display()))?;
    for s in &rep.aggregate.skipped {
        eprintln!("warning: left out: {}", s.reason);
    }
    for w in &rep.aggregate.warnings {
        eprintln!("warning: {w}");
    }
    if !rep.empty_metrics.is_empty() {
        let names: Vec<&str> = rep.empty_metrics.iter().map(|m| m.column()).collect();
        println!("no data yet (no figure): {}", names.join(", "));
    }
    if rep.aggregate.results.is_empty() {
        eprintln!("warning: no usable run folder under {}", runs.display());
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap_or_default();
    for line in md.lines().filter(|l| l.starts_with('|')) {
        println!("{line}");
    }
    println!(
        "report: {} files in {} (results.md, results.csv, curves.csv, figures)",
        rep.files.len(),
        rep.dir.display()
    );
    Ok(rep)
}

pub fn run(args: &PlotArgs) -> Result<()> {
    if !args.runs.is_dir() {
        bail!("--runs {}: not a folder", args.runs.display());
    }
    for (name, v) in [("width", args.width), ("height", args.height)] {
        if !(200..=8000).contains(&v) {
            bail!("--{name} {v}: must be between 200 and 8000 pixels");
        }
    }
    let opts = ReportOptions {
        smooth: args.smooth.max(1),
        size: Size {
            width: args.width,
            height: args.height,
        },
        algos: match &args.algos {
            Some(a) => parse_algos(a)?,
            None => Vec::new(),
        },
        ..ReportOptions::default()
    };
    let out = args.out.clone().unwrap_or_else(|| args.runs.join("report"));
    report(&args.runs, &out, &opts)?;
    Ok(())
}
