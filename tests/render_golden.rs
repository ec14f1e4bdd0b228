//! Golden-image tests of the renderer, plus PNG and MP4 output checks.
//!
//! Each scene of `task::scenes::GOLDEN_SCENES` is rendered small and compared with
//! `tests/golden/NAME.png` within a tolerance; on a mismatch `NAME-actual.png` and
//! `NAME-diff.png` (differences x4) are written beside it. `BRICKGRASP_BLESS=1`
//! rewrites the references and their `NAME.json` sidecars (adapter, driver, size).
//! Without any graphics adapter the rendering tests print a notice and pass, except
//! under `CI=true`, where they fail.

mod common;

use brickgrasp::render::{self, Camera, Mp4Encoder, Quality, RenderJob, RenderOptions, Renderer};
use brickgrasp::task::scenes;
use std::path::{Path, PathBuf};

const W: u32 = 200;
const H: u32 = 150;
/// Mean absolute difference per channel (0..255) allowed over the image.
const MAX_MEAN_DIFF: f64 = 1.0;
/// A pixel "differs" when a channel is off by more than this ...
const PIXEL_THRESHOLD: u8 = 40;
/// ... and at most this fraction of pixels may differ.
const MAX_DIFFERING: f64 = 0.005;

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("golden")
}

fn blessing() -> bool {
    std::env::var("BRICKGRASP_BLESS").is_ok_and(|v| v == "1")
}

/// A renderer, or `None` (with a notice) when there is no adapter outside CI.
fn renderer(w: u32, h: u32) -> Option<Renderer> {
    match Renderer::with_quality(w, h, Quality::Fast) {
        Ok(r) => Some(r),
        Err(e) => {
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("CI=true but no renderer: {e}");
            }
            eprintln!("notice: skipping render test, no graphics adapter: {e}");
            None
        }
    }
}

struct Diff {
    mean: f64,
    differing: f64,
    image: image::RgbaImage,
}

fn compare(a: &image::RgbaImage, b: &image::RgbaImage) -> Diff {
    assert_eq!(a.dimensions(), b.dimensions(), "image sizes differ");
    let mut sum = 0u64;
    let mut over = 0usize;
    let mut out = image::RgbaImage::new(a.width(), a.height());
    for ((pa, pb), po) in a.pixels().zip(b.pixels()).zip(out.pixels_mut()) {
        let mut worst = 0u8;
        for c in 0..3 {
            let d = pa[c].abs_diff(pb[c]);
            sum += u64::from(d);
            worst = worst.max(d);
            po[c] = d.saturating_mul(4);
        }
        po[3] = 255;
        if worst > PIXEL_THRESHOLD {
            over += 1;
        }
    }
    let n = f64::from(a.width() * a.height());
    Diff {
        mean: sum as f64 / (3.0 * n),
        differing: over as f64 / n,
        image: out,
    }
}

/// Compare `img` with `tests/golden/NAME.png` (or rewrite it and its sidecar when
/// blessing); a mismatch writes `NAME-actual.png` and `NAME-diff.png` and returns why.
fn check_golden(name: &str, img: &image::RgbaImage, r: &Renderer) -> Option<String> {
    let dir = golden_dir();
    let reference = dir.join(format!("{name}.png"));
    if blessing() {
        render::write_png(&reference, img).expect("write reference");
        let meta = serde_json::json!({
            "scene": name,
            "width": img.width(),
            "height": img.height(),
            "quality": "fast",
            "adapter": r.adapter(),
        });
        let text = serde_json::to_string_pretty(&meta).expect("json");
        brickgrasp::fsutil::write_atomic(&dir.join(format!("{name}.json")), text.as_bytes())
            .expect("write sidecar");
        eprintln!("blessed {} on {}", reference.display(), r.adapter_summary());
        return None;
    }
    let want = image::open(&reference)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e}; run with BRICKGRASP_BLESS=1 to create it",
                reference.display()
            )
        })
        .to_rgba8();
    let d = compare(img, &want);
    let actual = dir.join(format!("{name}-actual.png"));
    let diff = dir.join(format!("{name}-diff.png"));
    if d.mean > MAX_MEAN_DIFF || d.differing > MAX_DIFFERING {
        render::write_png(&actual, img).expect("write actual");
        render::write_png(&diff, &d.image).expect("write diff");
        Some(format!(
            "{name}: mean diff {:.3} (max {MAX_MEAN_DIFF}), {:.3}% pixels off by > {PIXEL_THRESHOLD} (max {:.3}%); \
             see {} and {}",
            d.mean,
            d.differing * 100.0,
            MAX_DIFFERING * 100.0,
            actual.display(),
            diff.display()
        ))
    } else {
        let _ = std::fs::remove_file(&actual);
        let _ = std::fs::remove_file(&diff);
        None
    }
}

#[test]
fn golden_scenes_match_references() {
    let Some(mut r) = renderer(W, H) else { return };
    let mut failures = Vec::new();
    for name in scenes::GOLDEN_SCENES {
        let traj = scenes::golden_scene(name).expect("scene");
        let img = r
            .render_frame(&traj, 0, &scenes::golden_camera(name))
            .expect("render");
        assert_eq!(img.dimensions(), (W, H));
        failures.extend(check_golden(name, &img, &r));
    }
    assert!(
        failures.is_empty(),
        "rendered on {}:\n{}",
        r.adapter_summary(),
        failures.join("\n")
    );
}

/// The views that show the work, at 320x240 so the inset has room: the `reach` scene
/// with the close-up inset (`reach_inset`), and frame 30 of the demo episode seen by
/// the follow camera, inset on (`demo_follow`).
#[test]
fn inset_and_follow_views_match_their_references() {
    use brickgrasp::render::{inset_rect, shot, CameraMode};
    let (w, h) = (320, 240);
    let Some(mut r) = renderer(w, h) else { return };
    let reach = scenes::golden_scene("reach").expect("reach");
    let cam = Camera::default();
    let with = r
        .render_shot(
            &reach,
            0,
            &shot(&reach, 0, &cam, CameraMode::Fixed, true).expect("shot"),
        )
        .expect("inset");
    let without = r.render_frame(&reach, 0, &cam).expect("plain");
    // The inset changes its corner (and its frame) and nothing else.
    let (x0, y0, iw, ih) = inset_rect(w, h);
    let pad = 3;
    let (mut inside, mut outside) = (0usize, 0usize);
    for (x, y, p) in with.enumerate_pixels() {
        let q = without.get_pixel(x, y);
        let in_rect = x + pad >= x0 && x < x0 + iw + pad && y + pad >= y0 && y < y0 + ih + pad;
        let differs = p.0[..3]
            .iter()
            .zip(&q.0[..3])
            .any(|(a, b)| a.abs_diff(*b) > 8);
        match (in_rect, differs) {
            (true, true) => inside += 1,
            (false, true) => outside += 1,
            _ => {}
        }
    }
    assert_eq!(outside, 0, "the inset changed pixels outside its corner");
    assert!(
        inside as f64 > 0.5 * f64::from(iw * ih),
        "the inset drew little: {inside} of {} pixels changed",
        iw * ih
    );
    let mut failures = Vec::new();
    failures.extend(check_golden("reach_inset", &with, &r));
    let demo = scenes::demo_episode(40).expect("demo");
    let s = shot(&demo, 30, &cam, CameraMode::Follow, true).expect("follow");
    let follow = r.render_shot(&demo, 30, &s).expect("follow");
    failures.extend(check_golden("demo_follow", &follow, &r));
    assert!(
        failures.is_empty(),
        "rendered on {}:\n{}",
        r.adapter_summary(),
        failures.join("\n")
    );
}

/// A clip drawn pipelined (frame k+1 drawn while k is read back) holds the same images
/// as frames drawn one at a time.
#[test]
fn pipelined_frames_equal_single_frames() {
    use brickgrasp::render::Shot;
    let Some(mut r) = renderer(W, H) else { return };
    let demo = scenes::demo_episode(12).expect("demo");
    let cam = Camera::default();
    let picks = [0, 5, 5, 11, 3];
    let mut got = Vec::new();
    r.render_frames(&demo, &picks, &|_| Ok(Shot::plain(cam)), &mut |k, img| {
        got.push((k, img));
        Ok(())
    })
    .expect("frames");
    assert_eq!(
        got.iter().map(|(k, _)| *k).collect::<Vec<_>>(),
        [0, 1, 2, 3, 4]
    );
    for (k, img) in &got {
        let single = r.render_frame(&demo, picks[*k], &cam).expect("single");
        assert!(img == &single, "pipelined frame {k} differs");
    }
    assert!(got[0].1 != got[3].1, "different frames drew alike");
}

/// The toy 7-joint mesh arm of `tests/fixtures/toy7_description` (STL, OBJ and COLLADA
/// visuals in their URDF colours) bent towards a tipped brick, from close by.
fn toy_mesh_scene(visuals: bool) -> (brickgrasp::trajectory::Trajectory, Camera) {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("fixtures");
    let cfg = brickgrasp::config::RobotConfig {
        urdf: fixtures
            .join("toy7_description/urdf/toy7.urdf")
            .display()
            .to_string(),
        tcp_link: "tcp".into(),
        package_paths: vec![fixtures.display().to_string()],
        ..Default::default()
    };
    let mut robot = brickgrasp::robot::Robot::from_config(&cfg).expect("toy arm");
    if !visuals {
        for b in &mut robot.bodies {
            b.visuals.clear();
        }
    }
    let q = [0.5, 0.7, 0.3, 1.1, -0.4, 0.9, 0.6];
    let brick = Isometry3::from_parts(
        Translation3::new(0.55, 0.3, 0.1),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.5),
    );
    let target = scenes::grasp_of(&brick);
    let traj = brickgrasp::trajectory::Trajectory {
        frame_dt: 0.05,
        bodies: scenes::scene_bodies(&robot),
        frames: vec![scenes::scene_frame(&robot, &q, &brick, &target, 0, false)],
    };
    let cam = Camera {
        eye: [1.7, -1.1, 1.0],
        look_at: [0.25, 0.1, 0.4],
        fov_y_deg: 36.0,
    };
    (traj, cam)
}

#[test]
fn mesh_robot_matches_its_reference() {
    let Some(mut r) = renderer(W, H) else { return };
    let (traj, cam) = toy_mesh_scene(true);
    let img = r.render_frame(&traj, 0, &cam).expect("render");
    let failure = check_golden("toy7_mesh", &img, &r);
    assert!(
        failure.is_none(),
        "rendered on {}: {}",
        r.adapter_summary(),
        failure.unwrap_or_default()
    );
    // Without visuals the collision hulls are drawn instead, in the link colours: the
    // concave fork becomes its hull and the per-visual colours go, so the image differs.
    let (hulls, cam) = toy_mesh_scene(false);
    let fallback = r.render_frame(&hulls, 0, &cam).expect("render hulls");
    let d = compare(&img, &fallback);
    assert!(
        d.differing > 0.001,
        "visuals and hulls drew alike: {}",
        d.differing
    );
}

#[test]
fn scenes_differ_from_each_other() {
    // The comparison must be able to fail: distinct scenes are far apart.
    let Some(mut r) = renderer(W, H) else { return };
    let cam = Camera::default();
    let a = r
        .render_frame(&scenes::golden_scene("home").expect("home"), 0, &cam)
        .expect("home");
    let b = r
        .render_frame(&scenes::golden_scene("reach").expect("reach"), 0, &cam)
        .expect("reach");
    let d = compare(&a, &b);
    assert!(
        d.mean > MAX_MEAN_DIFF && d.differing > MAX_DIFFERING,
        "mean {} differing {}",
        d.mean,
        d.differing
    );
    // And rendering is repeatable on one adapter.
    let a2 = r
        .render_frame(&scenes::golden_scene("home").expect("home"), 0, &cam)
        .expect("home");
    assert_eq!(a, a2, "two renders of the same frame differ");
}

#[test]
fn png_still_has_requested_size() {
    let Some(_) = renderer(8, 8) else { return };
    let dir = tempfile::tempdir().expect("tmp");
    let traj = scenes::demo_episode(6).expect("demo");
    let opts = RenderOptions {
        width: 123,
        height: 77,
        ..RenderOptions::default()
    };
    let out = dir.path().join("still.png");
    let rep =
        render::render_to_file(job(&traj, &opts, &out, Some(2)), &mut |_, _| {}).expect("png");
    assert_eq!(rep.frames, 1);
    let img = image::open(&out).expect("open png");
    assert_eq!((img.width(), img.height()), (123, 77));
}

/// Walk MP4 boxes: the payload of the first box on `path` (e.g. moov/trak/mdia/minf/stbl/stsz).
fn job<'a>(
    traj: &'a brickgrasp::trajectory::Trajectory,
    opts: &'a RenderOptions,
    out: &'a Path,
    frame: Option<usize>,
) -> RenderJob<'a> {
    RenderJob {
        traj,
        opts,
        out,
        frame,
    }
}

fn find_box<'a>(mut data: &'a [u8], path: &[&str]) -> Option<&'a [u8]> {
    let (head, rest) = path.split_first()?;
    while data.len() >= 8 {
        let size = u32::from_be_bytes(data[0..4].try_into().ok()?) as usize;
        let kind = std::str::from_utf8(&data[4..8]).ok()?;
        let (hdr, size) = if size == 1 {
            (
                16,
                u64::from_be_bytes(data[8..16].try_into().ok()?) as usize,
            )
        } else if size == 0 {
            (8, data.len())
        } else {
            (8, size)
        };
        if size < hdr || size > data.len() {
            return None;
        }
        if kind == *head {
            let body = &data[hdr..size];
            return if rest.is_empty() {
                Some(body)
            } else {
                find_box(body, rest)
            };
        }
        data = &data[size..];
    }
    None
}

fn be32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

/// Sample count (stsz), duration in seconds (mdhd), and the codec tag (stsd).
fn mp4_facts(bytes: &[u8]) -> (u32, f64, String) {
    let stbl = ["moov", "trak", "mdia", "minf", "stbl"];
    let stsz = find_box(bytes, &[&stbl[..], &["stsz"]].concat()).expect("stsz box");
    // version+flags, sample_size, sample_count
    let count = be32(stsz, 8);
    let mdhd = find_box(bytes, &["moov", "trak", "mdia", "mdhd"]).expect("mdhd box");
    assert_eq!(mdhd[0], 0, "mdhd version 0 expected");
    let (timescale, duration) = (be32(mdhd, 12), be32(mdhd, 16));
    let stsd = find_box(bytes, &[&stbl[..], &["stsd"]].concat()).expect("stsd box");
    let codec = String::from_utf8_lossy(&stsd[12..16]).into_owned();
    (count, f64::from(duration) / f64::from(timescale), codec)
}

fn ffprobe(path: &Path) -> Option<String> {
    let out = std::process::Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-count_frames",
            "-select_streams",
            "v:0",
            "-show_entries",
            "stream=codec_name,nb_read_frames,width,height",
            "-of",
            "csv=p=0",
        ])
        .arg(path)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

#[test]
fn encoded_mp4_has_every_frame_without_a_gpu() {
    // Synthetic frames: the encoder alone, so this runs on any machine.
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("synthetic.mp4");
    let (w, h, n) = (96u32, 64u32, 17usize);
    let mut enc = Mp4Encoder::new(&out, w, h, 20.0).expect("encoder");
    for k in 0..n {
        let img = image::RgbaImage::from_fn(w, h, |x, y| {
            image::Rgba([
                (x * 2 + k as u32 * 9) as u8,
                (y * 3) as u8,
                (k * 13) as u8,
                255,
            ])
        });
        enc.push(&img).expect("push");
    }
    let sum = enc.finish().expect("finish");
    assert_eq!(sum.frames, n);
    let bytes = std::fs::read(&out).expect("read mp4");
    assert_eq!(bytes.len() as u64, sum.bytes);
    let (count, duration, codec) = mp4_facts(&bytes);
    assert_eq!(count as usize, n);
    assert!(
        (duration - n as f64 / 20.0).abs() < 1e-3,
        "duration {duration}"
    );
    assert_eq!(codec, "avc1");
    if let Some(probe) = ffprobe(&out) {
        assert_eq!(probe, format!("h264,{w},{h},{n}"));
    }
    // Odd sizes are refused with a clear message.
    let err = Mp4Encoder::new(&out, 95, 64, 20.0)
        .err()
        .expect("odd width")
        .to_string();
    assert!(err.contains("95x64") && err.contains("even"), "{err}");
    // The encoder's own bounds: these used to pass the check and fail at the first
    // frame with a library message (after the whole episode had been rendered).
    for (w, h) in [(16, 16), (3840, 2160), (2160, 3840)] {
        let mut enc = Mp4Encoder::new(&out, w, h, 20.0).expect("within the bounds");
        enc.push(&image::RgbaImage::from_pixel(
            w,
            h,
            image::Rgba([90, 120, 150, 255]),
        ))
        .unwrap_or_else(|e| panic!("{w}x{h}: {e}"));
        assert_eq!(enc.finish().expect("finish").frames, 1);
    }
    for (w, h) in [(14, 16), (3840, 2162), (3842, 64)] {
        let err = Mp4Encoder::new(&out, w, h, 20.0)
            .err()
            .unwrap_or_else(|| panic!("{w}x{h} is out of bounds"))
            .to_string();
        assert!(
            err.contains(&format!("{w}x{h}")) && err.contains("16 to 3840"),
            "{err}"
        );
    }
}

#[test]
fn rendered_clip_has_right_frame_count_and_duration() {
    let Some(_) = renderer(8, 8) else { return };
    let dir = tempfile::tempdir().expect("tmp");
    let traj = scenes::demo_episode(9).expect("demo");
    let out = dir.path().join("clip.mp4");
    let opts = RenderOptions {
        width: 128,
        height: 96,
        fps: Some(40.0),
        ..RenderOptions::default()
    };
    let mut seen = Vec::new();
    let rep = render::render_to_file(job(&traj, &opts, &out, None), &mut |d, t| seen.push((d, t)))
        .expect("mp4");
    // 8 intervals of 0.05 s = 0.4 s at 40 fps: 17 frames.
    assert_eq!(rep.frames, 17);
    assert_eq!(seen.last(), Some(&(17, 17)));
    let (count, duration, _) = mp4_facts(&std::fs::read(&out).expect("read"));
    assert_eq!(count, 17);
    assert!((duration - 17.0 / 40.0).abs() < 1e-3, "duration {duration}");
    if let Some(probe) = ffprobe(&out) {
        assert_eq!(probe, "h264,128,96,17");
    }
}

fn brickgrasp(args: &[&str], cwd: &Path) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_brickgrasp"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run brickgrasp")
}

#[test]
fn cli_renders_an_ik_episode_still_and_rejects_bad_input_in_one_line() {
    let dir = tempfile::tempdir().expect("tmp");
    let one_line_error = |args: &[&str], needle: &str| {
        let out = brickgrasp(args, dir.path());
        assert!(!out.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error: ")).collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    };
    one_line_error(&["render", "--policy", "ik", "--out", "x.gif"], "x.gif");
    one_line_error(&["render", "--run", "runs/none"], "runs/none");
    one_line_error(&["render"], "no runs folder");
    one_line_error(
        &[
            "render", "--policy", "ik", "--width", "161", "--height", "120", "--out", "a.mp4",
        ],
        "even",
    );
    one_line_error(
        &["render", "--policy", "ik", "--episode", "-2"],
        "--episode",
    );
    one_line_error(&["render", "--policy", "ik", "--eye", "1,2"], "--eye");
    one_line_error(&["render", "--policy", "ik", "--camera", "orbit"], "orbit");
    one_line_error(&["render", "--policy", "ik", "--inset", "maybe"], "maybe");

    if renderer(8, 8).is_none() {
        return;
    }
    let out = brickgrasp(
        &[
            "render",
            "--policy",
            "ik",
            "--episode",
            "3",
            "--frame",
            "2",
            "--width",
            "160",
            "--height",
            "120",
            "--out",
            "s/still.png",
        ],
        dir.path(),
    );
    let stdout = common::success_stdout(&out);
    assert!(stdout.contains("step   2"), "{stdout}");
    let img = image::open(dir.path().join("s/still.png")).expect("still");
    assert_eq!((img.width(), img.height()), (160, 120));
    one_line_error(
        &[
            "render", "--policy", "ik", "--frame", "100000", "--out", "f.png", "--width", "16",
            "--height", "16",
        ],
        "frame 100000",
    );
}

#[test]
fn high_quality_path_draws_the_same_scene() {
    // The multisampled path (what a GPU uses by default) must show the same picture,
    // differing only along edges and in shadow softness.
    let Some(mut fast) = renderer(W, H) else {
        return;
    };
    let mut high = Renderer::with_quality(W, H, Quality::High).expect("high-quality renderer");
    let traj = scenes::golden_scene("reach").expect("reach");
    let cam = Camera::default();
    let a = fast.render_frame(&traj, 0, &cam).expect("fast");
    let b = high.render_frame(&traj, 0, &cam).expect("high");
    let d = compare(&a, &b);
    eprintln!(
        "fast vs high: mean {:.3}, differing {:.4}",
        d.mean, d.differing
    );
    assert!(d.mean > 0.0, "multisampling changed nothing");
    assert!(
        d.mean < 3.0 && d.differing < 0.03,
        "mean {} differing {}",
        d.mean,
        d.differing
    );
}
