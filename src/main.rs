//! The `brickgrasp` command line. Parses flags, loads the config, calls the library.

mod cli;

use clap::{Parser, Subcommand};

/// A KUKA KR 50 R2500 learns to reach the grasp pose of a brick at a complex pose.
#[derive(Parser)]
#[command(
    name = "brickgrasp",
    version = env!("BRICKGRASP_VERSION_LINE"),
    about,
    propagate_version = true
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print a configuration as TOML (the defaults, or a file with flags applied).
    Config(cli::config::ConfigArgs),
    /// Train an agent (SAC family) and evaluate it on held-out targets.
    Train(cli::train::TrainArgs),
    /// Evaluate a policy on the held-out target poses: success, mm, degrees.
    Eval(cli::eval::EvalArgs),
    /// Measure physics, environment (and, with flags, training) speed on this machine.
    Bench(cli::bench::BenchArgs),
    /// The study's comparison: train algorithms x seeds, then tables and figures.
    Experiment(cli::experiment::ExperimentArgs),
    /// Redraw the tables and figures of an experiment from its run folders.
    Plot(cli::plot::PlotArgs),
    /// Held-out success against wall minutes and env steps, 95 % band over seeds.
    Curves(cli::curves::CurvesArgs),
    /// Write a run's deterministic actor as an ONNX model for a robot controller.
    Export(cli::export::ExportArgs),
    /// Render a held-out episode as an MP4 clip or a PNG still (no window needed).
    Render(cli::render::RenderArgs),
}

/// A command-line parse error as one line: the message and its hint, without the usage
/// block, so bad flags read like every other error.
fn one_line(rendered: &str) -> String {
    rendered
        .lines()
        .map(str::trim)
        .filter(|l| {
            !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information")
        })
        .collect::<Vec<_>>()
        .join("; ")
}

fn main() {
    use clap::error::ErrorKind;
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => match e.kind() {
            ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => e.exit(),
            _ => {
                eprintln!("{}", one_line(&e.render().to_string()));
                std::process::exit(2);
            }
        },
    };
    let result = match cli.command {
        Command::Config(args) => cli::config::run(&args),
        Command::Train(args) => cli::train::run(&args),
        Command::Eval(args) => cli::eval::run(&args),
        Command::Bench(args) => cli::bench::run(&args),
        Command::Experiment(args) => cli::experiment::run(&args),
        Command::Plot(args) => cli::plot::run(&args),
        Command::Curves(args) => cli::curves::run(&args),
        Command::Render(args) => cli::render::run(&args),
        Command::Export(args) => cli::export::run(&args),
    };
    if let Err(err) = result {
        // One line, the whole cause chain: scripts can grep it, people can read it.
        let chain: Vec<String> = err.chain().map(|e| e.to_string()).collect();
        eprintln!("error: {}", chain.join(": "));
        std::process::exit(1);
    }
}
