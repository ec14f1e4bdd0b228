//! `brickgrasp render`: record a held-out evaluation episode with a policy and draw it
//! as an MP4 clip or a PNG still.

use anyhow::{bail, Context, Result};
use brickgrasp::render::{self, Camera, OutputKind, RenderOptions};
use brickgrasp::task;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Held-out evaluation episode to record (same target as `eval`'s episode N).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub episode: usize,
    #[command(flatten)]
    pub source: crate::cli::eval::PolicyArgs,
    /// Output file: .mp4 (clip) or .png (still). Default: videos/<policy>-ep<N>.mp4.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Frame to write as a still (PNG only; default: the last).
    #[arg(long)]
    pub frame: Option<usize>,
    /// Image width, pixels (even for MP4).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Image height, pixels (even for MP4).
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Clip frame rate (default: the control rate, one frame per step).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Camera position x,y,z in m (default: a three-quarter view of the work cell).
    #[arg(long, value_name = "X,Y,Z", value_parser = xyz, allow_hyphen_values = true)]
    pub eye: Option<[f32; 3]>,
    /// Point the camera looks at, x,y,z in m.
    #[arg(long, value_name = "X,Y,Z", value_parser = xyz, allow_hyphen_values = true)]
    pub look_at: Option<[f32; 3]>,
    /// Vertical field of view, degrees.
    #[arg(long)]
    pub fov: Option<f32>,
    /// Main camera: `fixed` (the view above), or `follow` (the same direction, closer,
    /// keeping the TCP framed).
    #[arg(long, default_value = "fixed", value_parser = ["fixed", "follow"])]
    pub camera: String,
    /// The close-up inset of the TCP, the target frame and the brick (bottom right).
    #[arg(long, default_value = "on", value_parser = ["on", "off"])]
    pub inset: String,
    /// A set of episodes `A..B` (both ends included: `0..99` is 100 episodes), each
    /// recorded and encoded to `--out DIR/<policy>-ep<N>.mp4`, several at once.
    #[arg(long, value_name = "A..B", value_parser = episode_range, conflicts_with_all = ["episode", "frame"])]
    pub episodes: Option<(usize, usize)>,
    /// Clips drawn at once with --episodes (default: the logical cores).
    #[arg(long, requires = "episodes")]
    pub jobs: Option<usize>,
    /// The lay task's whole wall (`--task lay`), laid as `eval --wall` lays it: one clip
    /// of every brick (default videos/wall.mp4), or the finished wall as a .png still.
    #[arg(long, conflicts_with_all = ["episode", "episodes"])]
    pub wall: bool,
    /// Draw every Nth control step, so the clip runs N times faster than the arm
    /// (default: 8 with --wall, else 1).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub speedup: Option<u32>,
}

/// `--wall`'s default speed-up: the default wall's 12 bricks in about 20 s of clip.
const WALL_SPEEDUP: usize = 8;

/// `A..B`, both ends included, A <= B.
fn episode_range(text: &str) -> std::result::Result<(usize, usize), String> {
    let (a, b) = text
        .split_once("..")
        .ok_or_else(|| format!("`{text}` is not a range A..B (e.g. 0..99)"))?;
    let num = |s: &str| {
        s.trim()
            .parse::<usize>()
            .map_err(|e| format!("`{s}` in `{text}`: {e}"))
    };
    let (a, b) = (num(a)?, num(b)?);
    if a > b {
        return Err(format!("`{text}`: the first episode is after the last"));
    }
    Ok((a, b))
}

/// The most recently trained run folder under `runs/` (one with a checkpoint).
fn latest_run(root: &Path) -> Result<PathBuf> {
    let hint = "train one first, or pass --run runs/NAME or --policy ik";
    let entries = std::fs::read_dir(root)
        .with_context(|| format!("no runs folder {} ({hint})", root.display()))?;
    let mut best: Option<(std::time::SystemTime, PathBuf)> = None;
    for entry in entries.flatten() {
        let meta = brickgrasp::run_dir::checkpoint_meta(&entry.path());
        let Ok(modified) = std::fs::metadata(&meta).and_then(|m| m.modified()) else {
            continue;
        };
        if best.as_ref().is_none_or(|(t, _)| modified > *t) {
            best = Some((modified, entry.path()));
        }
    }
    match best {
        Some((_, path)) => Ok(path),
        None => bail!("no trained run under {} ({hint})", root.display()),
    }
}

/// A point given as `x,y,z` (three numbers, m).
fn xyz(text: &str) -> std::result::Result<[f32; 3], String> {
    let parts: Vec<&str> = text.split(',').collect();
    let values: Vec<f32> = parts
        .iter()
        .map(|p| p.trim().parse::<f32>().map_err(|e| format!("`{p}`: {e}")))
        .collect::<std::result::Result<_, _>>()?;
    <[f32; 3]>::try_from(values.as_slice())
        .map_err(|_| format!("takes three numbers x,y,z (m), got {}", values.len()))
}

/// The camera the flags ask for; what they leave out comes from `d`.
fn camera(args: &RenderArgs, d: Camera) -> Camera {
    Camera {
        eye: args.eye.unwrap_or(d.eye),
        look_at: args.look_at.unwrap_or(d.look_at),
        fov_y_deg: args.fov.unwrap_or(d.fov_y_deg),
    }
}

pub fn run(args: &RenderArgs) -> Result<()> {
    let opts = RenderOptions {
        width: args.width,
        height: args.height,
        fps: args.fps,
        camera: camera(args, Camera::default()),
        camera_mode: render::CameraMode::parse(&args.camera)?,
        inset: args.inset == "on",
    };
    opts.camera.validate()?;
    if args.source.perception.as_deref() == Some("depth")
        && args
            .out
            .as_deref()
            .and_then(|o| OutputKind::from_path(o).ok())
            == Some(OutputKind::Png)
    {
        // No policy acts in a start-of-episode still: a run only lends its config, and
        // the latest run only when neither --policy nor --config says otherwise.
        let run = args.source.run.clone().or_else(|| {
            (args.source.policy.is_none() && args.source.config.is_none())
                .then(|| latest_run(Path::new("runs")).ok())
                .flatten()
        });
        let mut cfg = match run {
            Some(r) => crate::cli::runs::load_trained(&r)?.0,
            None => crate::cli::config::load(args.source.config.as_deref())?,
        };
        crate::cli::eval::set_perception(&mut cfg, Some("depth"));
        let out = args.out.clone().unwrap_or_default();
        return crate::cli::perception::seen(&cfg, args.source.eval_seed(&cfg), args.episode, &out);
    }
    // Without --run, --policy or --config: the latest trained run. A --config alone is
    // played by the IK under it, as in `eval` and the depth still.
    let run = match (&args.source.run, &args.source.policy, &args.source.config) {
        (Some(r), _, _) => Some(r.clone()),
        (None, Some(_), _) | (None, None, Some(_)) => None,
        (None, None, None) => Some(latest_run(Path::new("runs"))?),
    };
    let crate::cli::eval::Player {
        cfg,
        mut policy,
        name,
        label: playing,
        ..
    } = crate::cli::eval::load_player(&args.source, run.as_deref())?;
    let speedup = args
        .speedup
        .map_or(if args.wall { WALL_SPEEDUP } else { 1 }, |n| n as usize);
    // Without --eye/--look-at the view fits the task's region (a smaller arm's work
    // cell is drawn as large as the KR 50's).
    let opts = RenderOptions {
        camera: camera(
            args,
            if cfg.task.kind == brickgrasp::config::TaskKind::Lay {
                task::lay::WallLayout::new(&cfg.lay, cfg.task.brick_size_mm).view()
            } else {
                Camera::framing(&cfg.task)
            },
        ),
        ..opts
    };
    let label = Path::new(&name)
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| name.clone());
    if let Some(range) = args.episodes {
        let dir = args
            .out
            .clone()
            .context("--episodes writes one clip per episode: name a folder with --out DIR")?;
        return render_set(
            args,
            &cfg,
            policy.as_mut(),
            &playing,
            &label,
            range,
            &dir,
            &opts,
        );
    }
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(if args.wall {
            "videos/wall.mp4".to_string()
        } else {
            format!("videos/{label}-ep{}.mp4", args.episode)
        })
    });
    // Bad extension, odd size or a --frame for a clip: fail before the episode runs.
    let kind = OutputKind::from_path(&out)?;
    if kind == OutputKind::Mp4 && (!args.width.is_multiple_of(2) || !args.height.is_multiple_of(2))
    {
        bail!(
            "--width {} --height {}: an MP4 clip needs an even width and height",
            args.width,
            args.height
        );
    }
    if kind == OutputKind::Mp4 && args.frame.is_some() {
        bail!("--frame picks a still: use an --out ending in .png");
    }

    let seed = args.source.eval_seed(&cfg);
    let (traj, what) = if args.wall {
        if cfg.task.kind != brickgrasp::config::TaskKind::Lay {
            bail!(
                "--wall draws the lay task's wall: add --task lay (this is the {} task)",
                cfg.task.kind.name()
            );
        }
        let (traj, report) = task::lay::record_wall(&cfg, policy.as_mut(), seed, speedup)
            .with_context(|| format!("laying the wall with {playing}"))?;
        let what = format!(
            "the wall with {playing}, {speedup}x: {} of {} bricks within tolerance, level {:.2} mm, plumb {:.2} mm",
            report.laid_ok,
            report.bricks.len(),
            report.level_mm,
            report.plumb_mm
        );
        (traj, what)
    } else {
        let traj = task::record_episode(&cfg, policy.as_mut(), seed, args.episode)
            .with_context(|| format!("recording episode {} with {playing}", args.episode))?
            .sped_up(speedup);
        let what = format!(
            "episode {} with {playing} ({} steps)",
            args.episode,
            traj.frames.last().map_or(0, |f| f.step)
        );
        (traj, what)
    };
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("render {bar:30} {pos}/{len} frames  {per_sec}  eta {eta}")
            .context("progress template")?,
    );
    let job = render::RenderJob {
        traj: &traj,
        opts: &opts,
        out: &out,
        frame: args.frame,
    };
    let report = render::render_to_file(job, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    // The frame the still shows, or where the clip ends.
    let shown = match report.kind {
        OutputKind::Png => args.frame.and_then(|f| traj.frames.get(f)),
        OutputKind::Mp4 => None,
    };
    let caption = shown
        .or(traj.frames.last())
        .map(|f| f.caption())
        .unwrap_or_default();
    match report.kind {
        OutputKind::Mp4 => println!(
            "wrote {} ({} frames, {}x{}, {:.0} fps, {:.1} s, {:.0} kB) on {}",
            report.path.display(),
            report.frames,
            report.width,
            report.height,
            report.fps,
            report.duration_s,
            report.bytes as f64 / 1e3,
            report.adapter
        ),
        OutputKind::Png => println!(
            "wrote {} ({}x{}) on {}",
            report.path.display(),
            report.width,
            report.height,
            report.adapter
        ),
    }
    println!("  {what}: {}", caption.trim_end());
    Ok(())
}

/// `render --episodes A..B --out DIR`: record each episode with the policy (in order,
/// on this thread) while `--jobs` workers draw and encode the recorded ones, each with
/// its own renderer on one shared device; one progress bar over the clips.
#[allow(clippy::too_many_arguments)]
fn render_set(
    args: &RenderArgs,
    cfg: &brickgrasp::config::Config,
    policy: &mut dyn brickgrasp::policy::Policy,
    playing: &str,
    label: &str,
    (first, last): (usize, usize),
    dir: &Path,
    opts: &RenderOptions,
) -> Result<()> {
    if dir.extension().is_some_and(|e| e == "mp4" || e == "png") {
        bail!(
            "--out {}: --episodes writes one clip per episode into a folder, not one file",
            dir.display()
        );
    }
    if !args.width.is_multiple_of(2) || !args.height.is_multiple_of(2) {
        bail!(
            "--width {} --height {}: an MP4 clip needs an even width and height",
            args.width,
            args.height
        );
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let count = last - first + 1;
    let jobs = match args.jobs {
        Some(0) => bail!("--jobs must be at least 1"),
        Some(j) => j,
        None => cores,
    }
    .min(count);
    let first_renderer = render::Renderer::new(opts.width, opts.height)?;
    let context = first_renderer.context().clone();
    let adapter = first_renderer.adapter_summary();
    let bar = ProgressBar::new(count as u64);
    bar.set_style(
        ProgressStyle::with_template("render {bar:30} {pos}/{len} clips  {msg}  eta {eta}")
            .context("progress template")?,
    );
    let start = std::time::Instant::now();
    let seed = args.source.eval_seed(cfg);
    let (tx, rx) =
        std::sync::mpsc::sync_channel::<(usize, brickgrasp::trajectory::Trajectory)>(jobs);
    let rx = std::sync::Mutex::new(rx);
    let frames = std::sync::atomic::AtomicUsize::new(0);
    let mut first_renderer = Some(first_renderer);
    let results: Vec<Result<()>> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..jobs)
            .map(|_| {
                let renderer = first_renderer.take();
                let (rx, bar, frames, context) = (&rx, &bar, &frames, &context);
                scope.spawn(move || -> Result<()> {
                    let mut renderer = match renderer {
                        Some(r) => r,
                        None => render::Renderer::with_context(
                            context.clone(),
                            opts.width,
                            opts.height,
                            render::Quality::Auto,
                        )?,
                    };
                    loop {
                        let next = rx
                            .lock()
                            .map_err(|_| anyhow::anyhow!("a render worker failed"))?
                            .recv();
                        let Ok((episode, traj)) = next else {
                            return Ok(());
                        };
                        let out = dir.join(format!("{label}-ep{episode}.mp4"));
                        let job = render::RenderJob {
                            traj: &traj,
                            opts,
                            out: &out,
                            frame: None,
                        };
                        let report =
                            render::render_to_file_with(&mut renderer, job, &mut |_, _| {})
                                .with_context(|| format!("rendering episode {episode}"))?;
                        let done = frames
                            .fetch_add(report.frames, std::sync::atomic::Ordering::Relaxed)
                            + report.frames;
                        bar.set_message(format!("{done} frames"));
                        bar.inc(1);
                    }
                })
            })
            .collect();
        let mut recorded = Ok(());
        for episode in first..=last {
            let traj = match task::record_episode(cfg, policy, seed, episode)
                .with_context(|| format!("recording episode {episode} with {playing}"))
            {
                Ok(t) => t,
                Err(e) => {
                    recorded = Err(e);
                    break;
                }
            };
            // A closed channel: every worker has stopped on an error, reported below.
            if tx.send((episode, traj)).is_err() {
                break;
            }
        }
        drop(tx);
        let mut out = vec![recorded];
        out.extend(workers.into_iter().map(|w| {
            w.join()
                .unwrap_or_else(|_| Err(anyhow::anyhow!("a render worker panicked")))
        }));
        out
    });
    bar.finish_and_clear();
    for r in results {
        r?;
    }
    let wall = start.elapsed().as_secs_f64();
    let frames = frames.into_inner();
    println!(
        "wrote {count} clips of episodes {first}..{last} to {} ({frames} frames, {}x{}) in {wall:.1} s with {jobs} job{} on {adapter}",
        dir.display(),
        opts.width,
        opts.height,
        if jobs == 1 { "" } else { "s" }
    );
    println!(
        "  {playing}: {:.2} s per clip, {:.1} frames/s",
        wall / count as f64,
        frames as f64 / wall
    );
    Ok(())
}
