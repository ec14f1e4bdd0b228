//! Renderer figures for the `bench` command: render + read-back rate at two sizes,
//! encode rate, the size of a 10 s clip, and the time to turn an episode into a clip.

use super::{Camera, Mp4Encoder, Renderer};
use crate::error::Result;
use crate::trajectory::Trajectory;
use std::time::Instant;

/// Measured renderer figures (medians of per-frame times).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RenderBench {
    /// The adapter the renderer used, one line.
    pub adapter: String,
    /// Frames per second rendered and read back at 640x480 and 1280x720.
    pub render_fps_640x480: f64,
    pub render_fps_1280x720: f64,
    /// Frames per second through RGBA -> YUV -> H.264 -> MP4 at 640x480.
    pub encode_fps_640x480: f64,
    /// Size of a 10 s 640x480 clip at the trajectory's rate, bytes.
    pub clip_10s_bytes: u64,
    /// Frames in that clip.
    pub clip_10s_frames: usize,
    /// Wall time to render and encode an episode of `episode_frames` frames at 640x480
    /// (renderer set-up included), seconds.
    pub episode_s: f64,
    pub episode_frames: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Seconds per frame (median) rendering `samples` frames of `traj` at `w` x `h`.
fn render_rate(traj: &Trajectory, w: u32, h: u32, samples: usize) -> Result<(f64, String)> {
    let mut r = Renderer::new(w, h)?;
    let cam = Camera::default();
    let n = traj.frames.len();
    // Warm-up: pipelines, first allocations.
    for i in 0..3 {
        r.render_frame(traj, i % n, &cam)?;
    }
    let mut times = Vec::with_capacity(samples);
    for k in 0..samples {
        let t = Instant::now();
        r.render_frame(traj, (k * 7) % n, &cam)?;
        times.push(t.elapsed().as_secs_f64());
    }
    Ok((median(times), r.adapter_summary()))
}

/// Measure the renderer on `traj` (any recorded episode; its frames are reused as
/// needed). `samples` frames per measurement (30 is plenty); the episode is
/// `episode_frames` long (the study's is 384). Temporary clips go to the system's
/// temporary folder and are removed.
pub fn bench(traj: &Trajectory, samples: usize, episode_frames: usize) -> Result<RenderBench> {
    super::check_trajectory(traj)?;
    let samples = samples.max(1);
    let (t640, adapter) = render_rate(traj, 640, 480, samples)?;
    let (t720, _) = render_rate(traj, 1280, 720, samples)?;

    // Encode: a 10 s clip from pre-rendered frames, timing only the encoder.
    let fps = 1.0 / f64::from(traj.frame_dt);
    let clip_frames = (10.0 * fps).round().max(1.0) as usize;
    let mut r = Renderer::new(640, 480)?;
    let cam = Camera::default();
    let n = traj.frames.len();
    let images = (0..n.min(clip_frames))
        .map(|i| r.render_frame(traj, i, &cam))
        .collect::<Result<Vec<_>>>()?;
    let tmp = std::env::temp_dir().join(format!("brickgrasp-bench-{}", std::process::id()));
    let clip = tmp.with_extension("10s.mp4");
    let mut enc = Mp4Encoder::new(&clip, 640, 480, fps)?;
    let mut enc_times = Vec::with_capacity(clip_frames);
    for k in 0..clip_frames {
        // Play the episode forward, holding the last frame (what a clip of it shows).
        let img = &images[k.min(images.len() - 1)];
        let t = Instant::now();
        enc.push(img)?;
        enc_times.push(t.elapsed().as_secs_f64());
    }
    let summary = enc.finish()?;
    let _ = std::fs::remove_file(&clip);

    // A whole episode through render_to_file.
    let episode = Trajectory {
        frame_dt: traj.frame_dt,
        bodies: traj.bodies.clone(),
        frames: (0..episode_frames.max(1))
            .map(|k| traj.frames[k.min(n - 1)].clone())
            .collect(),
    };
    let ep_path = tmp.with_extension("episode.mp4");
    let t = Instant::now();
    let report = super::render_to_file(
        &episode,
        &super::RenderOptions::default(),
        &ep_path,
        None,
        &mut |_, _| {},
    )?;
    let episode_s = t.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&ep_path);

    Ok(RenderBench {
        adapter,
        render_fps_640x480: 1.0 / t640,
        render_fps_1280x720: 1.0 / t720,
        encode_fps_640x480: 1.0 / median(enc_times),
        clip_10s_bytes: summary.bytes,
        clip_10s_frames: summary.frames,
        episode_s,
        episode_frames: report.frames,
    })
}

impl std::fmt::Display for RenderBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "render adapter           {}", self.adapter)?;
        writeln!(
            f,
            "render+read-back 640x480 {:8.1} fps",
            self.render_fps_640x480
        )?;
        writeln!(
            f,
            "render+read-back 1280x720 {:7.1} fps",
            self.render_fps_1280x720
        )?;
        writeln!(
            f,
            "H.264 encode 640x480     {:8.1} fps",
            self.encode_fps_640x480
        )?;
        writeln!(
            f,
            "10 s clip 640x480        {:8.1} kB ({} frames)",
            self.clip_10s_bytes as f64 / 1e3,
            self.clip_10s_frames
        )?;
        write!(
            f,
            "episode to MP4 640x480   {:8.2} s ({} frames)",
            self.episode_s, self.episode_frames
        )
    }
}
