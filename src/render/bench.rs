//! Renderer figures for the `bench` command: where a frame's time goes, the render +
//! read-back rate at two sizes (pipelined, as clips are drawn, and one frame at a time),
//! PNG and H.264 encode rates, the size of a 10 s clip, and the time to turn an episode
//! into a clip.

use super::{Camera, Mp4Encoder, Renderer, StageTimes};
use crate::error::Result;
use crate::trajectory::Trajectory;
use std::time::Instant;

/// Measured renderer figures: medians over interleaved repeats.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RenderBench {
    /// The adapter the renderer used, one line.
    pub adapter: String,
    /// Frames per second rendered and read back at 640x480 and 1280x720, as clips are
    /// drawn ([`Renderer::render_frames`]: the next frame drawn while one is read back).
    pub render_fps_640x480: f64,
    pub render_fps_1280x720: f64,
    /// The same one frame at a time ([`Renderer::render_frame`]: draw, wait, read).
    pub single_fps_640x480: f64,
    pub single_fps_1280x720: f64,
    /// Pipelined at 640x480 with the close-up inset (what `render` draws by default).
    pub inset_fps_640x480: f64,
    /// The renderer as it was before the casters' shadow window and the pipelined
    /// read-back: one frame at a time, the whole shadow map drawn (the baseline that
    /// the other rates are measured against, interleaved with them).
    pub before_fps_640x480: f64,
    pub before_fps_1280x720: f64,
    /// Where the time of one 640x480 frame goes, each stage submitted and waited for
    /// on its own.
    pub stages_640x480: StageTimes,
    /// Frames per second through RGBA -> YUV -> H.264 -> MP4 at 640x480.
    pub encode_fps_640x480: f64,
    /// Milliseconds to encode a 640x480 frame as PNG (a still).
    pub png_ms_640x480: f64,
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
    crate::distribution::median(&mut v)
}

/// How [`render_rate`] draws.
#[derive(Clone, Copy, PartialEq)]
enum Way {
    /// [`Renderer::render_frames`].
    Pipelined,
    /// The same with the close-up inset.
    Inset,
    /// One [`Renderer::render_frame`] after another.
    Single,
    /// The same with the whole shadow map drawn: the renderer before.
    Before,
}

/// Frames per second drawing `samples` frames of `traj` the `way` given.
fn render_rate(r: &mut Renderer, traj: &Trajectory, samples: usize, way: Way) -> Result<f64> {
    let cam = Camera::default();
    let n = traj.frames.len();
    let picks: Vec<usize> = (0..samples).map(|k| (k * 7) % n).collect();
    let inset = way == Way::Inset;
    let shot = |i| super::shot(traj, i, &cam, super::CameraMode::Fixed, inset);
    r.set_whole_shadow_map(way == Way::Before);
    let t = Instant::now();
    if matches!(way, Way::Pipelined | Way::Inset) {
        r.render_frames(traj, &picks, &shot, &mut |_, img| {
            std::hint::black_box(img);
            Ok(())
        })?;
    } else {
        for &i in &picks {
            std::hint::black_box(r.render_frame(traj, i, &cam)?);
        }
    }
    let rate = samples as f64 / t.elapsed().as_secs_f64();
    r.set_whole_shadow_map(false);
    Ok(rate)
}

/// Measure the renderer on `traj` (any recorded episode; its frames are reused as
/// needed): `samples` frames per measurement (30 is plenty), `repeats` interleaved
/// repeats of every rate; the episode is `episode_frames` long (the study's is 384).
/// Temporary clips go to the system's temporary folder and are removed.
pub fn bench(
    traj: &Trajectory,
    samples: usize,
    episode_frames: usize,
    repeats: usize,
) -> Result<RenderBench> {
    super::check_trajectory(traj)?;
    let samples = samples.max(1);
    let mut r640 = Renderer::new(640, 480)?;
    let mut r720 = Renderer::with_context(r640.context().clone(), 1280, 720, super::Quality::Auto)?;
    let adapter = r640.adapter_summary();
    // Warm-up: pipelines, first allocations.
    for r in [&mut r640, &mut r720] {
        render_rate(r, traj, 3, Way::Inset)?;
    }
    let mut rates: [Vec<f64>; 7] = Default::default();
    for _ in 0..repeats.max(1) {
        rates[5].push(render_rate(&mut r640, traj, samples, Way::Before)?);
        rates[6].push(render_rate(&mut r720, traj, samples, Way::Before)?);
        rates[0].push(render_rate(&mut r640, traj, samples, Way::Pipelined)?);
        rates[1].push(render_rate(&mut r640, traj, samples, Way::Single)?);
        rates[2].push(render_rate(&mut r720, traj, samples, Way::Pipelined)?);
        rates[3].push(render_rate(&mut r720, traj, samples, Way::Single)?);
        rates[4].push(render_rate(&mut r640, traj, samples, Way::Inset)?);
    }
    let [pipe640, single640, pipe720, single720, inset640, before640, before720] =
        rates.map(median);
    let stages = r640.stage_times(traj, traj.frames.len() / 2, &Camera::default(), samples)?;
    drop(r720);

    // Encode: a 10 s clip from pre-rendered frames, timing only the encoder.
    let fps = 1.0 / f64::from(traj.frame_dt);
    let clip_frames = (10.0 * fps).round().max(1.0) as usize;
    let cam = Camera::default();
    let n = traj.frames.len();
    let images = (0..n.min(clip_frames))
        .map(|i| r640.render_frame(traj, i, &cam))
        .collect::<Result<Vec<_>>>()?;
    drop(r640);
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
    let still = tmp.with_extension("still.png");
    let mut png_times = Vec::new();
    for img in images.iter().take(repeats.max(3)) {
        let t = Instant::now();
        super::write_png(&still, img)?;
        png_times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let _ = std::fs::remove_file(&still);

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
    let job = super::RenderJob {
        traj: &episode,
        opts: &super::RenderOptions::default(),
        out: &ep_path,
        frame: None,
    };
    let report = super::render_to_file(job, &mut |_, _| {})?;
    let episode_s = t.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&ep_path);

    Ok(RenderBench {
        adapter,
        render_fps_640x480: pipe640,
        render_fps_1280x720: pipe720,
        single_fps_640x480: single640,
        single_fps_1280x720: single720,
        inset_fps_640x480: inset640,
        before_fps_640x480: before640,
        before_fps_1280x720: before720,
        stages_640x480: stages,
        encode_fps_640x480: 1.0 / median(enc_times),
        png_ms_640x480: median(png_times),
        clip_10s_bytes: summary.bytes,
        clip_10s_frames: summary.frames,
        episode_s,
        episode_frames: report.frames,
    })
}

impl std::fmt::Display for RenderBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = &self.stages_640x480;
        writeln!(f, "render: adapter {}", self.adapter)?;
        writeln!(
            f,
            "render + read-back, 640x480: {:.1} fps ({:.1} fps one frame at a time, {:.1} fps with the inset); 1280x720: {:.1} fps ({:.1})",
            self.render_fps_640x480,
            self.single_fps_640x480,
            self.inset_fps_640x480,
            self.render_fps_1280x720,
            self.single_fps_1280x720
        )?;
        writeln!(
            f,
            "render, the renderer before (one frame at a time, whole shadow map), same run: 640x480 {:.1} fps, 1280x720 {:.1} fps: now {:.2}x and {:.2}x",
            self.before_fps_640x480,
            self.before_fps_1280x720,
            self.render_fps_640x480 / self.before_fps_640x480,
            self.render_fps_1280x720 / self.before_fps_1280x720
        )?;
        writeln!(
            f,
            "render, one 640x480 frame by stage: build {:.2} ms, shadow {:.2} ms, scene {:.2} ms, copy {:.2} ms, map {:.2} ms; whole frame {:.2} ms",
            s.build_ms, s.shadow_ms, s.scene_ms, s.copy_ms, s.map_ms, s.frame_ms
        )?;
        writeln!(
            f,
            "encode, 640x480: H.264 {:.1} fps, a 10 s clip {:.1} kB ({} frames); PNG {:.1} ms",
            self.encode_fps_640x480,
            self.clip_10s_bytes as f64 / 1e3,
            self.clip_10s_frames,
            self.png_ms_640x480
        )?;
        write!(
            f,
            "render, an episode to MP4 at 640x480, start to file: {:.2} s ({} frames)",
            self.episode_s, self.episode_frames
        )
    }
}
