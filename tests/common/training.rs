//! What a training computes, as the tests that compare two trainings read it.

use brickgrasp::agent::UpdateStats;
use brickgrasp::run_dir as files;
use brickgrasp::train::Observer;

/// Records the losses of every update, as bits.
#[derive(Default)]
pub struct Losses(pub Vec<[u32; 3]>);
impl Observer for Losses {
    fn on_update(&mut self, s: &UpdateStats) {
        self.0.push([
            s.actor_loss.to_bits(),
            s.qf_loss.to_bits(),
            s.alpha.to_bits(),
        ]);
    }
}

/// metrics.csv without the wall-time and SPS columns.
pub fn metrics_without_timing(dir: &std::path::Path) -> Vec<String> {
    std::fs::read_to_string(dir.join(files::METRICS))
        .expect("metrics")
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let mut keep: Vec<&str> = vec![f[0], f[1]];
            keep.extend(&f[3..f.len() - 1]);
            keep.join(",")
        })
        .collect()
}
