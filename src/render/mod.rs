//! Headless rendering of a recorded [`Trajectory`]: PNG stills and H.264 MP4 clips.
//!
//! The renderer sees only the trajectory (body geometry, one pose per body per frame,
//! target and TCP poses, the caption data), never a physics world. It draws off-screen
//! with wgpu: on a GPU when there is one, otherwise through Mesa's software rasterisers
//! (lavapipe Vulkan or llvmpipe GL). Each image shows
//! - the ground with a 0.25 m / 1 m grid and the world x (red) and y (green) axes,
//! - the bodies, lit by a key light with soft (filtered shadow-map) shadows and ambient,
//! - the target (long triad with a yellow ball) and the TCP (short triad) as axis triads,
//!   RGB = xyz, drawn faintly where a body hides them,
//! - [`Frame::caption`](crate::trajectory::Frame::caption) in the top-left corner, with
//!   `CONTACT` in red on collision,
//! - by default a close-up inset in the bottom-right corner: the TCP, the target frame
//!   and the brick, [`INSET_SPAN_M`] of the scene high, with a 50 mm scale bar, so that a
//!   miss of a few millimetres shows ([`RenderOptions::inset`]); the main camera can
//!   follow the TCP ([`CameraMode::Follow`]).
//!
//! On a GPU the scene pass is 4x multisampled with a 2048-texel shadow map; on a
//! software rasteriser it is single-sampled with a 1024-texel map, about three times
//! faster there ([`Quality`]). Golden-image tests use [`Quality::Fast`] everywhere.
//!
//! ```no_run
//! # fn main() -> brickgrasp::Result<()> {
//! # let traj: brickgrasp::trajectory::Trajectory = unimplemented!();
//! use brickgrasp::render::{render_to_file, RenderJob, RenderOptions};
//! let opts = RenderOptions::default();
//! let job = RenderJob { traj: &traj, opts: &opts, out: "clip.mp4".as_ref(), frame: None };
//! let report = render_to_file(job, &mut |_, _| {})?;
//! println!("{} frames on {}", report.frames, report.adapter);
//! # Ok(()) }
//! ```

mod bench;
mod camera;
mod context;
mod encode;
mod font;
mod gpu;
mod mesh;
mod view;

pub use bench::{bench, RenderBench};
pub use camera::Camera;
pub use context::{AdapterSummary, GpuContext};
pub use encode::{write_png, EncodeSummary, Mp4Encoder};
pub use gpu::{camera_basis, DepthImage, DepthRenderer, Overlays, Quality, Renderer, StageTimes};
pub use view::{inset_rect, shot, CameraMode, Shot, FOLLOW_DISTANCE, INSET_SPAN_M};

use crate::error::{Error, Result};
use crate::trajectory::Trajectory;
use std::path::{Path, PathBuf};

/// How to render a trajectory.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Image width, pixels (even for MP4). Default 640.
    pub width: u32,
    /// Image height, pixels (even for MP4). Default 480.
    pub height: u32,
    /// Clip frame rate, frames per second. `None` (default) = the trajectory's own rate,
    /// one video frame per recorded frame (20 fps at the study's 0.05 s control period);
    /// another rate resamples in time (nearest recorded frame), so the clip plays in
    /// real time either way.
    pub fps: Option<f64>,
    /// Viewpoint. Default [`Camera::default`].
    pub camera: Camera,
    /// Whether the camera stays put or follows the TCP. Default [`CameraMode::Fixed`].
    pub camera_mode: CameraMode,
    /// The close-up inset of the TCP, the target frame and the brick in the
    /// bottom-right corner ([`inset_rect`]). Default on.
    pub inset: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 640,
            height: 480,
            fps: None,
            camera: Camera::default(),
            camera_mode: CameraMode::Fixed,
            inset: true,
        }
    }
}

/// The kind of file [`render_to_file`] writes, from the output's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputKind {
    /// `.png`: one still.
    Png,
    /// `.mp4`: H.264 clip.
    Mp4,
}

impl OutputKind {
    /// From the path's extension (case-insensitive); other extensions are an error.
    pub fn from_path(path: &Path) -> Result<OutputKind> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "png" => Ok(OutputKind::Png),
            "mp4" => Ok(OutputKind::Mp4),
            _ => Err(Error::InvalidArgument {
                name: "out",
                reason: format!(
                    "{}: the output must end in .png (still) or .mp4 (clip)",
                    path.display()
                ),
            }),
        }
    }
}

/// What [`render_to_file`] wrote.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RenderReport {
    pub path: PathBuf,
    pub kind: OutputKind,
    /// Images written (1 for a still).
    pub frames: usize,
    pub width: u32,
    pub height: u32,
    /// Frame rate of a clip; 0 for a still.
    pub fps: f64,
    /// Clip length, seconds; 0 for a still.
    pub duration_s: f64,
    /// File size, bytes.
    pub bytes: u64,
    /// Wall time spent rendering (including read-back) and encoding, seconds.
    pub render_s: f64,
    pub encode_s: f64,
    pub adapter: AdapterSummary,
}

/// Check a trajectory can be drawn: frames present, a positive frame period.
pub fn check_trajectory(traj: &Trajectory) -> Result<()> {
    if traj.frames.is_empty() {
        return Err(Error::InvalidArgument {
            name: "trajectory",
            reason: "it has no frames".into(),
        });
    }
    if !(traj.frame_dt.is_finite() && traj.frame_dt > 0.0) {
        return Err(Error::InvalidArgument {
            name: "trajectory",
            reason: format!(
                "frame_dt {} must be a positive number of seconds",
                traj.frame_dt
            ),
        });
    }
    Ok(())
}

/// Clip frame rate for `opts` (the trajectory's own rate unless set) and the
/// trajectory frame shown by each clip frame.
pub fn clip_frames(traj: &Trajectory, fps: Option<f64>) -> Result<(f64, Vec<usize>)> {
    check_trajectory(traj)?;
    let n = traj.frames.len();
    let dt = f64::from(traj.frame_dt);
    let Some(fps) = fps else {
        return Ok((1.0 / dt, (0..n).collect()));
    };
    if !(fps.is_finite() && fps > 0.0 && fps <= 240.0) {
        return Err(Error::InvalidArgument {
            name: "fps",
            reason: format!("{fps} is not in (0, 240] frames per second"),
        });
    }
    // Clip frame k shows time k / fps; the small slack keeps the last recorded frame
    // when the duration is a whole number of clip frames.
    let duration = (n - 1) as f64 * dt;
    let count = (duration * fps + 1e-6).floor() as usize + 1;
    let map = (0..count)
        .map(|k| (((k as f64 / fps) / dt).round() as usize).min(n - 1))
        .collect();
    Ok((fps, map))
}

/// Create the output's folder and prove a file can be written there, before spending
/// time on rendering.
fn check_writable(out: &Path) -> Result<()> {
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io("create folder", dir, e))?;
    if out.is_dir() {
        return Err(Error::InvalidArgument {
            name: "out",
            reason: format!("{} is a folder, not a file name", out.display()),
        });
    }
    let probe = dir.join(format!(".brickgrasp-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| Error::io("write into", dir, e))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// The clip's frame rate (0 for a still) and the trajectory frame shown by each image:
/// frame `frame` (or the last one) for a `.png`, every frame for an `.mp4`.
fn frames_to_draw(
    traj: &Trajectory,
    opts: &RenderOptions,
    kind: OutputKind,
    frame: Option<usize>,
) -> Result<(f64, Vec<usize>)> {
    match kind {
        OutputKind::Png => {
            let n = traj.frames.len();
            let f = frame.unwrap_or(n - 1);
            if f >= n {
                return Err(Error::InvalidArgument {
                    name: "frame",
                    reason: format!(
                        "frame {f} does not exist (the trajectory has {n} frames, 0..{})",
                        n - 1
                    ),
                });
            }
            Ok((0.0, vec![f]))
        }
        OutputKind::Mp4 => {
            if frame.is_some() {
                return Err(Error::InvalidArgument {
                    name: "frame",
                    reason: "a single frame can only be written as a .png still".into(),
                });
            }
            if !opts.width.is_multiple_of(2) || !opts.height.is_multiple_of(2) {
                return Err(Error::InvalidArgument {
                    name: "size",
                    reason: format!(
                        "{}x{}: H.264 needs an even width and height",
                        opts.width, opts.height
                    ),
                });
            }
            clip_frames(traj, opts.fps)
        }
    }
}

/// What to render: a recorded trajectory, how, and where to.
#[derive(Clone, Copy)]
pub struct RenderJob<'a> {
    pub traj: &'a Trajectory,
    pub opts: &'a RenderOptions,
    /// A `.png` still or an `.mp4` clip of every frame.
    pub out: &'a Path,
    /// The frame a still shows (default: the last); a clip takes none.
    pub frame: Option<usize>,
}

/// Render a job to its file on a renderer of its own. `progress(done, total)` is called
/// after each image.
pub fn render_to_file(
    job: RenderJob,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RenderReport> {
    // Every request error is found before a device is opened.
    let request = check_request(job)?;
    let mut renderer = Renderer::new(job.opts.width, job.opts.height)?;
    draw_request(&mut renderer, job, request, progress)
}

/// A render request that passed [`check_request`]: what to write and which frames.
struct CheckedRequest {
    kind: OutputKind,
    /// The clip's frame rate (0 for a still).
    fps: f64,
    /// The trajectory frame shown by each image.
    picks: Vec<usize>,
}

/// The output kind, the frames to draw and a writable `out`, or the one error that names
/// what is wrong with the request.
fn check_request(job: RenderJob) -> Result<CheckedRequest> {
    let kind = OutputKind::from_path(job.out)?;
    check_trajectory(job.traj)?;
    job.opts.camera.validate()?;
    let (fps, picks) = frames_to_draw(job.traj, job.opts, kind, job.frame)?;
    check_writable(job.out)?;
    Ok(CheckedRequest { kind, fps, picks })
}

/// [`render_to_file`] on an open `renderer` of the options' size (many clips on one
/// device: `render --episodes`).
pub fn render_to_file_with(
    renderer: &mut Renderer,
    job: RenderJob,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RenderReport> {
    let (width, height) = (job.opts.width, job.opts.height);
    if renderer.size() != (width, height) {
        let (have_w, have_h) = renderer.size();
        return Err(Error::InvalidArgument {
            name: "size",
            reason: format!("{width}x{height} asked of a {have_w}x{have_h} renderer"),
        });
    }
    let request = check_request(job)?;
    draw_request(renderer, job, request, progress)
}

/// Draw a checked request on `renderer` and write it to `out`.
fn draw_request(
    renderer: &mut Renderer,
    job: RenderJob,
    request: CheckedRequest,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<RenderReport> {
    let RenderJob {
        traj, opts, out, ..
    } = job;
    let CheckedRequest { kind, fps, picks } = request;
    let total = picks.len();
    let (mut render_s, mut encode_s) = (0.0, 0.0);
    let summary = match kind {
        OutputKind::Png => {
            let t = std::time::Instant::now();
            let shot = view::shot(traj, picks[0], &opts.camera, opts.camera_mode, opts.inset)?;
            let img = renderer.render_shot(traj, picks[0], &shot)?;
            render_s += t.elapsed().as_secs_f64();
            progress(1, 1);
            let t = std::time::Instant::now();
            write_png(out, &img)?;
            encode_s += t.elapsed().as_secs_f64();
            let bytes = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
            EncodeSummary {
                path: out.to_path_buf(),
                frames: 1,
                bytes,
                duration_s: 0.0,
            }
        }
        OutputKind::Mp4 => {
            let mut enc = Mp4Encoder::new(out, opts.width, opts.height, fps)?;
            // The next frame is drawn while the encoder takes this one.
            let start = std::time::Instant::now();
            let shot = |i| view::shot(traj, i, &opts.camera, opts.camera_mode, opts.inset);
            renderer.render_frames(traj, &picks, &shot, &mut |k, img| {
                let t = std::time::Instant::now();
                enc.push(&img)?;
                encode_s += t.elapsed().as_secs_f64();
                progress(k + 1, total);
                Ok(())
            })?;
            render_s = start.elapsed().as_secs_f64() - encode_s;
            let t = std::time::Instant::now();
            let s = enc.finish()?;
            encode_s += t.elapsed().as_secs_f64();
            s
        }
    };
    Ok(RenderReport {
        path: summary.path,
        kind,
        frames: summary.frames,
        width: opts.width,
        height: opts.height,
        fps,
        duration_s: summary.duration_s,
        bytes: summary.bytes,
        render_s,
        encode_s,
        adapter: renderer.adapter().clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::Frame;

    fn traj(n: usize, dt: f32) -> Trajectory {
        Trajectory {
            frame_dt: dt,
            bodies: vec![],
            frames: (0..n).map(Frame::empty).collect(),
        }
    }

    #[test]
    fn clip_frames_follow_time() {
        let t = traj(21, 0.05);
        let (fps, map) = clip_frames(&t, None).expect("own rate");
        assert!((fps - 20.0).abs() < 1e-4);
        assert_eq!(map, (0..21).collect::<Vec<_>>());
        // 1 s at 10 fps: 11 frames, every other recorded frame, ending on the last.
        let (_, map) = clip_frames(&t, Some(10.0)).expect("10 fps");
        assert_eq!(map, vec![0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20]);
        let (_, map) = clip_frames(&t, Some(40.0)).expect("40 fps");
        assert_eq!(map.len(), 41);
        assert_eq!(*map.last().expect("last"), 20);
        assert!(clip_frames(&t, Some(0.0)).is_err());
        assert!(clip_frames(&traj(0, 0.05), None).is_err());
        assert!(clip_frames(&traj(3, 0.0), None).is_err());
    }

    #[test]
    fn output_kind_from_extension() {
        assert_eq!(
            OutputKind::from_path(Path::new("a/b.PNG")).expect("png"),
            OutputKind::Png
        );
        assert_eq!(
            OutputKind::from_path(Path::new("c.mp4")).expect("mp4"),
            OutputKind::Mp4
        );
        let err = OutputKind::from_path(Path::new("c.gif"))
            .expect_err("gif")
            .to_string();
        assert!(err.contains(".png") && err.contains("c.gif"), "{err}");
        assert!(OutputKind::from_path(Path::new("noext")).is_err());
    }

    #[test]
    fn bad_requests_fail_before_any_rendering() {
        let t = traj(5, 0.05);
        let opts = RenderOptions::default();
        let dir = tempfile::tempdir().expect("tmp");
        // The request's error, which must come before anything is drawn.
        let refusal = |opts: &RenderOptions, out: &Path, frame: Option<usize>| {
            let job = RenderJob {
                traj: &t,
                opts,
                out,
                frame,
            };
            render_to_file(job, &mut |_, _| panic!("nothing should render"))
                .expect_err("a bad request")
                .to_string()
        };
        let e = refusal(&opts, &dir.path().join("x.png"), Some(5));
        assert!(e.contains("frame 5"), "frame 5 of 5: {e}");
        let odd = RenderOptions { width: 641, ..opts };
        let e = refusal(&odd, &dir.path().join("x.mp4"), None);
        assert!(
            e.contains("641x480") && e.contains("even"),
            "odd width: {e}"
        );
        let e = refusal(&opts, &dir.path().join("x.mp4"), Some(1));
        assert!(e.contains(".png"), "a frame for a clip: {e}");
        // A file where the folder should be.
        let blocker = dir.path().join("file");
        std::fs::write(&blocker, b"x").expect("write");
        let e = refusal(&opts, &blocker.join("x.png"), None);
        assert!(e.contains("file"), "unwritable: {e}");
    }
}
