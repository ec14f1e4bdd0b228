//! The Rust side of the ONNX export's check: a run's policy, loaded as `eval` loads it,
//! acting deterministically on observations read from a file.
//! `tests/python/test_onnx_export.py` compares onnxruntime's actions with these.
//!
//! ```sh
//! cargo run --release --example policy_actions -- --run runs/r --obs obs.f32 --out actions.f32
//! ```
//!
//! `--obs`: little-endian f32, `n x obs_dim`; `--out`: little-endian f32, `n x act_dim`.

use brickgrasp::agent::ActorPolicy;
use brickgrasp::policy::Policy;
use clap::Parser;
use std::path::PathBuf;

#[derive(Parser)]
struct Args {
    /// Run folder with a trained agent.
    #[arg(long)]
    run: PathBuf,
    /// Observations, little-endian f32, n x obs_dim.
    #[arg(long)]
    obs: PathBuf,
    /// Actions written here, little-endian f32, n x act_dim.
    #[arg(long)]
    out: PathBuf,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let (_, mut policy) = ActorPolicy::from_run(&args.run)?;
    let bytes = std::fs::read(&args.obs)?;
    let d = policy.obs_dim();
    if bytes.len() % (4 * d) != 0 {
        anyhow::bail!(
            "{} is not a whole number of {d}-value observations",
            args.obs.display()
        );
    }
    let obs: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    let actions = policy.act(&obs, obs.len() / d, true)?;
    let out: Vec<u8> = actions.iter().flat_map(|a| a.to_le_bytes()).collect();
    std::fs::write(&args.out, out)?;
    Ok(())
}
