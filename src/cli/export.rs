//! `brickgrasp export`: a run's deterministic actor as an ONNX model (docs/export.md).

use anyhow::{bail, Context, Result};
use brickgrasp::onnx;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct ExportArgs {
    /// Run folder with a trained agent (its latest checkpoint, as `eval` loads it).
    #[arg(long)]
    pub run: PathBuf,
    /// The ONNX file to write.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: &ExportArgs) -> Result<()> {
    if !args.run.is_dir() {
        bail!("run folder {} does not exist", args.run.display());
    }
    let done = onnx::export_run(&args.run, &args.out)
        .with_context(|| format!("export {}", args.run.display()))?;
    println!(
        "wrote {} ({} bytes, ONNX opset {}, IR version {}): inputs {}; outputs {}; observation {} values, action {}",
        args.out.display(),
        done.bytes,
        onnx::OPSET,
        onnx::IR_VERSION,
        done.inputs.join(", "),
        done.outputs.join(", "),
        done.obs_dim,
        done.act_dim,
    );
    Ok(())
}
