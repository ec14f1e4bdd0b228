//! The depth camera and the brick pose estimator on rendered scenes (issue 13).
//!
//! Without a graphics adapter these tests print a notice and pass, except under
//! `CI=true`, where they fail (as the golden-image tests do).

use brickgrasp::config::{Config, PerceptionConfig, PerceptionSource};
use brickgrasp::perception::{symmetry, DepthSensor, Located};
use brickgrasp::render::{Camera, DepthRenderer, Overlays, Quality, Renderer};
use brickgrasp::task::{make_env, Drawn, ReachEnv, Target};
use brickgrasp::trajectory::{BodyKind, BodyVisual, Frame, Geometry, Pose, VisualShape};
use nalgebra::Vector3;

fn no_adapter(e: &dyn std::fmt::Display) {
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true but no renderer: {e}");
    }
    eprintln!("notice: skipping depth test, no graphics adapter: {e}");
}

/// Noise-free perception of the default camera.
fn exact_config() -> Config {
    let mut cfg = Config::default();
    cfg.perception.noise.enabled = false;
    cfg
}

fn sensor(cfg: &Config) -> Option<DepthSensor> {
    match DepthSensor::new(&cfg.perception, &cfg.task) {
        Ok(s) => Some(s),
        Err(e) => {
            no_adapter(&e);
            None
        }
    }
}

/// The reach env with the brick at `corner` (mm) turned by `az`, `alt` (deg).
fn env_at(cfg: &Config, corner_mm: [f64; 3], az: f64, alt: f64) -> ReachEnv {
    let mut env = make_env(cfg, 1).expect("env");
    let t = Target::new(
        Vector3::from(corner_mm) / 1000.0,
        az.to_radians(),
        alt.to_radians(),
        Vector3::from(cfg.task.grasp_offset_mm) / 1000.0,
    );
    env.reset_to(t).expect("reset");
    env
}

#[test]
fn depth_of_the_ground_plane_is_metric() {
    let mut r = match DepthRenderer::new(160, 120) {
        Ok(r) => r,
        Err(e) => return no_adapter(&e),
    };
    let bodies: Vec<BodyVisual> = Vec::new();
    let frame = Frame::empty(0);
    // Straight down from 2.5 m: every pixel sees the ground at 2.5 m.
    let down = Camera {
        eye: [0.7, 0.6, 2.5],
        look_at: [0.7, 0.6, 0.0],
        fov_y_deg: 40.0,
    };
    let d = r
        .render_depth(&bodies, &frame, &down, 0.3, 6.0)
        .expect("depth");
    assert_eq!(d.depth_m.len(), 160 * 120);
    for z in &d.depth_m {
        assert!((z - 2.5).abs() < 1e-5, "{z}");
    }
    // Incidence follows the ray's angle to the vertical (at most 31 deg in the corners).
    assert!(d.cos_incidence.iter().all(|c| *c > 0.85 && *c <= 1.0));
    // Tilted: the depth along the optical axis of the ray's hit with z = 0.
    let mut cfg = PerceptionConfig::default().camera;
    cfg.width = 160;
    cfg.height = 120;
    cfg.eye = Some([3.0, -1.0, 2.0]);
    cfg.look_at = Some([1.0, 0.5, 0.0]);
    let cam = brickgrasp::perception::DepthCamera::new(&cfg, &Default::default());
    let d = r
        .render_depth(&bodies, &frame, &cam.view, 0.3, 6.0)
        .expect("depth");
    let mut checked = 0;
    for v in 0..120 {
        for u in 0..160 {
            let ray = cam.ray(u, v);
            let want = -cam.eye().z / ray.z;
            let got = f64::from(d.depth(u, v));
            if ray.z < 0.0 && want < 6.0 {
                assert!(
                    (got - want).abs() < 2e-5 * want,
                    "({u}, {v}): {got} vs {want}"
                );
                // And it back-projects onto the plane.
                assert!(cam.point(u, v, got).z.abs() < 1e-4);
                checked += 1;
            } else {
                assert_eq!(got, 0.0, "({u}, {v}) beyond the far plane");
            }
        }
    }
    assert!(checked > 10_000, "{checked}");
    // The clip range cuts what is nearer or farther.
    let d = r
        .render_depth(&bodies, &frame, &down, 0.3, 2.0)
        .expect("depth");
    assert!(d.depth_m.iter().all(|z| *z == 0.0));
}

/// Brick poses both sensor tests look at, as (corner mm, rotation about z deg, about x
/// deg): near the base and tilted 60 deg, far and nearly flat, turned a quarter about x.
const HARD_POSES: [([f64; 3], f64, f64); 3] = [
    ([900.0, 500.0, 250.0], -80.0, 60.0),
    ([1800.0, 1300.0, 550.0], -5.0, 5.0),
    ([1500.0, 1000.0, 300.0], -45.0, 90.0),
];

#[test]
fn noiseless_renders_give_the_pose_within_a_millimetre_and_half_a_degree() {
    let cfg = exact_config();
    let Some(sensor) = sensor(&cfg) else { return };
    let poses = std::iter::once(([1200.0, 800.0, 400.0], -30.0, 20.0))
        .chain(HARD_POSES)
        .chain([
            ([1000.0, 1200.0, 500.0], 0.0, 90.0),
            ([1900.0, 450.0, 200.0], -90.0, 0.0),
        ]);
    for (corner, az, alt) in poses {
        let env = env_at(&cfg, corner, az, alt);
        let obs = sensor
            .observe(&env.visual_bodies(), &env.frame(false))
            .expect("observe");
        let Located::Found(est) = obs.located else {
            panic!("{corner:?} {az} {alt}: {:?}", obs.located);
        };
        let truth = env.target().brick;
        let d_mm = (est.brick.translation.vector - truth.translation.vector).norm() * 1e3;
        let ang = est.brick.rotation.angle_to(&truth.rotation).to_degrees();
        let ang_sym =
            symmetry::angle_modulo_symmetry(&est.brick.rotation, &truth.rotation).to_degrees();
        eprintln!(
            "{corner:?} az {az} alt {alt}: corner {d_mm:.3} mm, {ang:.3} deg ({ang_sym:.3} modulo symmetry), iou {:.3}, {} points, {:.2} ms",
            est.silhouette_iou, est.fit.points, obs.estimate_s * 1e3
        );
        assert!(
            d_mm < 1.0 && ang < 0.5,
            "{corner:?} {az} {alt}: {d_mm} mm {ang} deg"
        );
        // The symmetric target (assets/configs/perception.toml), above the base face's
        // centre: within 2 mm (0.5 deg at its 167.5 mm from the centre is 1.5 mm).
        let face = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(0.1075, 0.05125, 0.2),
            brickgrasp::task::grasp_rotation(),
        );
        let off = ((est.brick * face).translation.vector - (truth * face).translation.vector)
            .norm()
            * 1e3;
        assert!(off < 2.0, "{corner:?} {az} {alt}: face target {off} mm off");
    }
}

/// A box body of kind `kind` with its centre at `centre`.
fn slab(name: &str, half: [f32; 3]) -> BodyVisual {
    BodyVisual {
        name: name.into(),
        kind: BodyKind::Base,
        shapes: vec![VisualShape {
            local: Pose::IDENTITY,
            geometry: Geometry::Box { half_extents: half },
            color: [0.3; 3],
        }],
    }
}

fn assert_not_found(sensor: &DepthSensor, bodies: &[BodyVisual], frame: &Frame) {
    let obs = sensor.observe(bodies, frame).expect("observe");
    assert!(
        matches!(&obs.located, Located::NotFound(_)),
        "{:?}",
        obs.located
    );
}

#[test]
fn a_brick_out_of_view_or_hidden_is_not_found() {
    let cfg = exact_config();
    let Some(sensor) = sensor(&cfg) else { return };
    // Out of frame: behind the camera.
    let env = env_at(&cfg, [1200.0, 800.0, 400.0], -30.0, 20.0);
    let bodies = env.visual_bodies();
    let mut frame = env.frame(false);
    let brick = bodies.len() - 1;
    frame.body_poses[brick].translation = [5.0, 4.5, 3.0];
    assert_not_found(&sensor, &bodies, &frame);
    // Fully hidden behind a wall of the static scene between the camera and the brick.
    let mut bodies = env.visual_bodies();
    let mut frame = env.frame(false);
    bodies.push(slab("wall", [0.6, 0.02, 0.6]));
    let eye = Vector3::from(cfg.perception.camera.pose(&cfg.task).0);
    let mid = (Vector3::new(1.2, 0.8, 0.45) + eye) * 0.5;
    let to_cam = (eye - Vector3::new(1.2, 0.8, 0.45)).normalize();
    let face = nalgebra::UnitQuaternion::rotation_between(&Vector3::y(), &to_cam).expect("turn");
    frame
        .body_poses
        .push(Pose::from_isometry(&nalgebra::Isometry3::from_parts(
            mid.into(),
            face,
        )));
    assert_not_found(&sensor, &bodies, &frame);
    // Half hidden by a post: either refused or right, never a wrong pose.
    let mut bodies = env.visual_bodies();
    let mut frame = env.frame(false);
    bodies.push(slab("post", [0.03, 0.03, 0.6]));
    let near = Vector3::new(1.2, 0.8, 0.45) + to_cam * 0.5;
    frame
        .body_poses
        .push(Pose::from_isometry(&nalgebra::Isometry3::translation(
            near.x, near.y, near.z,
        )));
    let obs = sensor.observe(&bodies, &frame).expect("observe");
    match obs.located {
        Located::NotFound(why) => assert!(why.contains("hidden"), "{why}"),
        Located::Found(est) => {
            let d = (est.brick.translation.vector - env.target().brick.translation.vector).norm();
            assert!(
                d < 0.005,
                "half hidden: a pose {:.1} mm off was reported",
                d * 1e3
            );
        }
    }
}

#[test]
fn noisy_sensor_keeps_the_pose_within_a_few_millimetres() {
    let cfg = Config::default();
    assert!(cfg.perception.noise.enabled);
    let Some(sensor) = sensor(&cfg) else { return };
    let poses = std::iter::once(([1300.0, 900.0, 350.0], -40.0, 35.0)).chain(HARD_POSES);
    let mut worst: (f64, f64) = (0.0, 0.0);
    for (i, (corner, az, alt)) in poses.enumerate() {
        let env = env_at(&cfg, corner, az, alt);
        let obs = sensor
            .observe(&env.visual_bodies(), &env.frame(false))
            .expect("observe");
        if i == 0 {
            let again = sensor
                .observe(&env.visual_bodies(), &env.frame(false))
                .expect("observe");
            assert_eq!(
                obs.depth, again.depth,
                "the noise stream is seeded by the scene"
            );
        }
        let Located::Found(est) = obs.located else {
            panic!("{:?}", obs.located)
        };
        let truth = env.target().brick;
        let d_mm = (est.brick.translation.vector - truth.translation.vector).norm() * 1e3;
        let ang = est.brick.rotation.angle_to(&truth.rotation).to_degrees();
        let c_mm = (est.centre.translation.vector
            - (truth * nalgebra::Point3::from(Vector3::new(0.1075, 0.05125, 0.0325))).coords)
            .norm()
            * 1e3;
        let err = est.brick.rotation.inverse() * truth.rotation;
        eprintln!("noisy {corner:?} {az} {alt}: corner {d_mm:.2} mm centre {c_mm:.2} mm {ang:.2} deg (axis in brick frame {:?}), {} points, {:.2} ms", err.axis().map(|a| a.into_inner()), est.fit.points, obs.estimate_s * 1e3);
        worst = (worst.0.max(d_mm), worst.1.max(ang));
    }
    assert!(worst.0 < 5.0 && worst.1 < 2.0, "{worst:?}");
}

#[test]
fn the_ik_policy_reaches_the_estimated_target() {
    let mut cfg = Config::default();
    cfg.perception.source = PerceptionSource::Depth;
    let make = match brickgrasp::task::env_factory(&cfg) {
        Ok(m) => m,
        Err(e) => return no_adapter(&e),
    };
    let robot =
        std::sync::Arc::new(brickgrasp::robot::Robot::from_config(&cfg.robot).expect("robot"));
    let mut ik = brickgrasp::task::IkPolicy::new(robot, &cfg.task);
    let out = brickgrasp::eval::run_episodes_on(&mut ik, &make, cfg.train.eval_seed, 0..3, 1)
        .expect("episodes");
    for o in &out {
        assert!(o.success, "{o:?}");
    }
}

#[test]
fn regression_a_recorded_pick_with_the_depth_camera_aims_at_the_estimated_brick() {
    // The grasp task's recorder built its world without the sensor, so `render --task
    // grasp --perception depth` played the true pose: it now goes through the factory.
    use brickgrasp::config::TaskKind;
    use brickgrasp::env::Env;
    use brickgrasp::task::Task;
    let mut cfg = Config::default();
    cfg.task.kind = TaskKind::Grasp;
    cfg.perception.source = PerceptionSource::Depth;
    let make = match brickgrasp::task::env_factory(&cfg) {
        Ok(m) => m,
        Err(e) => return no_adapter(&e),
    };
    let episode = 3;
    let seed = brickgrasp::seed::episode_seed(cfg.train.eval_seed, episode);
    let mut env = make(seed).expect("env");
    env.reset();
    let perceived = env.perceived().expect("a sensor is attached").clone();
    assert!(perceived.found(), "{:?}", perceived.located);
    let truth = env.target().expect("a brick").grasp;
    let mut policy = brickgrasp::task::reference_policy(&cfg).expect("scripted pick");
    let seen =
        brickgrasp::task::record_episode(&cfg, policy.as_mut(), cfg.train.eval_seed, episode)
            .expect("record");
    let aim = &seen.frames[0].target;
    let observed = brickgrasp::trajectory::Pose::from_isometry(&perceived.observed);
    assert_eq!(
        aim, &observed,
        "the first frame aims at the estimated pre-grasp pose"
    );
    let off_mm = (perceived.observed.translation.vector - truth.translation.vector).norm() * 1e3;
    assert!(
        off_mm > 0.0 && off_mm < 10.0,
        "estimate {off_mm} mm from the truth"
    );
    // The same episode with the true pose aims at the truth.
    cfg.perception.source = PerceptionSource::Truth;
    let mut policy = brickgrasp::task::reference_policy(&cfg).expect("scripted pick");
    let true_run =
        brickgrasp::task::record_episode(&cfg, policy.as_mut(), cfg.train.eval_seed, episode)
            .expect("record");
    assert_eq!(
        true_run.frames[0].target,
        brickgrasp::trajectory::Pose::from_isometry(&truth)
    );
}

#[test]
fn depth_and_colour_renderers_share_one_context_and_draw_as_alone() {
    let context = match brickgrasp::render::GpuContext::new() {
        Ok(c) => std::sync::Arc::new(c),
        Err(e) => return no_adapter(&e),
    };
    let (w, h) = (96, 72);
    let mut depth = DepthRenderer::with_context(context.clone(), w, h).expect("depth camera");
    let mut colour = Renderer::with_context(context.clone(), w, h, Quality::Fast).expect("colour");
    assert!(std::sync::Arc::ptr_eq(depth.context(), colour.context()));
    assert_eq!(depth.adapter(), colour.adapter());
    let bodies = vec![slab("block", [0.1, 0.1, 0.1])];
    let frame = Frame {
        body_poses: vec![Pose {
            translation: [0.7, 0.6, 0.1],
            rotation: [0.0, 0.0, 0.0, 1.0],
        }],
        ..Frame::empty(0)
    };
    let cam = Camera {
        eye: [0.7, -0.4, 1.5],
        look_at: [0.7, 0.6, 0.0],
        fov_y_deg: 45.0,
    };
    let shared = depth
        .render_depth(&bodies, &frame, &cam, 0.3, 6.0)
        .expect("depth");
    let shared_rgb = colour
        .render(&bodies, &frame, &cam, Overlays::None)
        .expect("colour");
    // A renderer on its own device draws the same pixels.
    let alone = DepthRenderer::new(w, h)
        .expect("depth alone")
        .render_depth(&bodies, &frame, &cam, 0.3, 6.0)
        .expect("depth alone");
    let alone_rgb = Renderer::with_quality(w, h, Quality::Fast)
        .expect("colour alone")
        .render(&bodies, &frame, &cam, Overlays::None)
        .expect("colour alone");
    assert_eq!(shared, alone);
    assert_eq!(shared_rgb, alone_rgb);
    assert!(shared.depth_m.iter().any(|z| *z > 0.0));
}
