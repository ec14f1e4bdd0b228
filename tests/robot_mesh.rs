//! Mesh robot descriptions: the toy 7-joint arm of `tests/fixtures/toy7_description`
//! (hand-written STL, OBJ and COLLADA links, relative and `package://` paths, scales, a
//! concave fork) through loading, collision pieces, the reach task, the IK reference and
//! the checkpoint's arm check.

mod common;

use brickgrasp::agent::{Normalizer, Sac};
use brickgrasp::config::{Config, MeshCollision, RobotConfig};
use brickgrasp::env::Env;
use brickgrasp::robot::mesh::MeshPaths;
use brickgrasp::robot::Robot;
use brickgrasp::task::{make_env, IkPolicy};
use brickgrasp::trajectory::Geometry;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const TOY_URDF: &str = "tests/fixtures/toy7_description/urdf/toy7.urdf";
const PACKAGE_ROOT: &str = "tests/fixtures";

fn toy_robot_config() -> RobotConfig {
    RobotConfig {
        urdf: TOY_URDF.into(),
        tcp_link: "tcp".into(),
        package_paths: vec![PACKAGE_ROOT.into()],
        ..RobotConfig::default()
    }
}

fn toy() -> Robot {
    Robot::from_config(&toy_robot_config()).expect("toy arm loads")
}

/// The folder of the toy arm's URDF, against which its relative mesh paths resolve.
fn toy_urdf_dir() -> &'static Path {
    Path::new(TOY_URDF)
        .parent()
        .expect("the fixture path has a folder")
}

/// A toy arm from an edited copy of its URDF text, relative mesh paths resolved against
/// `urdf_dir`, convex-hull collision.
fn toy_from_text(text: &str, urdf_dir: &Path) -> brickgrasp::Result<Robot> {
    Robot::from_urdf_str_with(
        text,
        "tcp",
        MeshPaths::new(Some(urdf_dir.to_path_buf()), &[PACKAGE_ROOT.into()]),
        MeshCollision::ConvexHull,
    )
}

/// The reach task scaled to the toy arm (~0.95 m from the shoulder).
fn toy_config() -> Config {
    let mut cfg = Config {
        robot: toy_robot_config(),
        ..Config::default()
    };
    cfg.task.corner_x_mm = [350.0, 500.0];
    cfg.task.corner_y_mm = [100.0, 300.0];
    cfg.task.corner_z_mm = [50.0, 200.0];
    cfg.task.azimuth_deg = [-45.0, 0.0];
    cfg.task.altitude_deg = [0.0, 30.0];
    cfg.task.grasp_offset_mm = [0.0, 0.0, 150.0];
    cfg.task.initial_joints_deg = vec![0.0, 30.0, 0.0, 90.0, 0.0, 60.0, 0.0];
    cfg
}

/// Extent of a shape's vertices along each axis, m.
fn extent(g: &Geometry) -> [f32; 3] {
    let Geometry::Mesh { mesh } = g else {
        panic!("not a mesh: {g:?}")
    };
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for v in &mesh.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]]
}

fn body<'a>(robot: &'a Robot, name: &str) -> &'a brickgrasp::robot::Body {
    robot
        .bodies
        .iter()
        .find(|b| b.name == name)
        .unwrap_or_else(|| panic!("no body {name}"))
}

#[test]
fn toy_arm_loads_its_stl_obj_and_dae_meshes() {
    let r = toy();
    assert_eq!(r.dof(), 7);
    // base, link1..link7 (fork and tcp merged into link7 by their fixed joints)
    assert_eq!(r.bodies.len(), 8);
    for b in &r.bodies {
        assert!(!b.visuals.is_empty(), "{} has no visuals", b.name);
        assert!(!b.shapes.is_empty(), "{} has no colliders", b.name);
        for s in b.visuals.iter().chain(&b.shapes) {
            assert!(matches!(s.geometry, Geometry::Mesh { .. }), "{}", b.name);
        }
    }
    // link7: the COLLADA flange and the OBJ fork, the fork 50 mm up the flange
    let l7 = body(&r, "link7");
    assert_eq!(l7.visuals.len(), 2);
    let flange = extent(&l7.visuals[0].geometry);
    assert!((flange[0] - 0.07).abs() < 1e-6 && (flange[2] - 0.05).abs() < 1e-6);
    assert!((l7.visuals[1].local.translation.z - 0.05).abs() < 1e-9);
    // material colours: the URDF's where it names one, else the link's default grey
    assert_eq!(body(&r, "link2").visuals[0].color, [0.1, 0.3, 0.8]);
}

#[test]
fn mesh_scale_is_applied_per_axis() {
    let r = toy();
    let link2 = extent(&body(&r, "link2").visuals[0].geometry);
    assert!((link2[0] - 0.06).abs() < 1e-6, "{link2:?}");
    assert!((link2[2] - 0.30).abs() < 1e-6, "{link2:?}");
    let link5 = extent(&body(&r, "link5").shapes[0].geometry);
    assert!((link5[0] - 0.048).abs() < 1e-6, "{link5:?}");
    assert!((link5[2] - 0.05).abs() < 1e-6, "{link5:?}");
}

#[test]
fn package_urls_need_a_package_root() {
    let mut cfg = toy_robot_config();
    cfg.package_paths.clear();
    // Only a root that holds the package finds it (the URDF's own folder does not).
    if std::env::var_os("ROS_PACKAGE_PATH").is_none() {
        let e = Robot::from_config(&cfg)
            .expect_err("no package root")
            .to_string();
        assert!(e.contains("link `link5`"), "{e}");
        assert!(
            e.contains("package://toy7_description/meshes/link.stl"),
            "{e}"
        );
        assert!(!e.contains('\n'), "one line: {e}");
    }
    // The package folder itself works as a root too.
    cfg.package_paths = vec!["tests/fixtures/toy7_description".into()];
    assert_eq!(Robot::from_config(&cfg).expect("package as root").dof(), 7);
}

#[test]
fn missing_mesh_is_one_line_naming_link_and_path() {
    let text = std::fs::read_to_string(TOY_URDF).expect("fixture");
    let broken = text.replacen("../meshes/base.obj", "../meshes/gone.obj", 1);
    let e = toy_from_text(&broken, toy_urdf_dir())
        .expect_err("missing mesh")
        .to_string();
    assert!(e.contains("link `base`"), "{e}");
    assert!(e.contains("gone.obj"), "{e}");
    assert!(!e.contains('\n'), "one line: {e}");
    // A file that is there but not a mesh.
    let dir = tempfile::tempdir().expect("tmp");
    std::fs::write(dir.path().join("junk.stl"), b"not a mesh at all").expect("write");
    let junk = text.replace("../meshes/base.obj", "junk.stl");
    let e = toy_from_text(&junk, dir.path())
        .expect_err("unreadable mesh")
        .to_string();
    assert!(e.contains("link `base`") && e.contains("junk.stl"), "{e}");
    assert!(!e.contains('\n'), "one line: {e}");
}

#[test]
fn concave_fork_gets_several_pieces_under_decomposition() {
    let hull = toy();
    let mut cfg = toy_robot_config();
    cfg.mesh_collision = MeshCollision::ConvexDecomposition;
    let parts = Robot::from_config(&cfg).expect("decomposed");
    // link7 = flange + fork: one hull each by default
    assert_eq!(body(&hull, "link7").shapes.len(), 2);
    let pieces = body(&parts, "link7").shapes.len();
    assert!(
        pieces >= 3,
        "the U should split into its bar and prongs: {pieces}"
    );
    // The hull fills the fork's slot, the pieces do not: a point in the slot's middle
    // lies inside the hull and outside every piece.
    let slot = nalgebra::Point3::new(0.0f32, 0.0, 0.05 + 0.06);
    let inside = |shapes: &[brickgrasp::robot::LinkShape]| {
        shapes.iter().any(|s| {
            let Geometry::Mesh { mesh } = &s.geometry else {
                return false;
            };
            let local = s.local.cast::<f32>().inverse_transform_point(&slot);
            // convex: inside iff behind every face plane
            mesh.triangles.iter().all(|t| {
                let [a, b, c] = t.map(|i| nalgebra::Vector3::from(mesh.vertices[i as usize]));
                let n = (b - a).cross(&(c - a));
                n.dot(&(local.coords - a)) <= 1e-9
            })
        })
    };
    assert!(inside(&body(&hull, "link7").shapes));
    assert!(!inside(&body(&parts, "link7").shapes));
}

#[test]
fn ignored_pairs_name_links() {
    let mut cfg = toy_robot_config();
    cfg.ignore_collision_pairs = vec![["link2".into(), "fork".into()]];
    let r = Robot::from_config(&cfg).expect("pairs");
    let (a, b) = (
        r.bodies
            .iter()
            .position(|b| b.name == "link2")
            .expect("link2"),
        r.bodies
            .iter()
            .position(|b| b.name == "link7")
            .expect("link7"),
    );
    assert_eq!(r.ignored_pairs, vec![(a, b)]);
    cfg.ignore_collision_pairs = vec![["link2".into(), "nope".into()]];
    let e = Robot::from_config(&cfg).expect_err("bad name").to_string();
    assert!(
        e.contains("ignore_collision_pairs[0]") && e.contains("nope"),
        "{e}"
    );
}

#[test]
fn reach_task_follows_the_arms_joint_count() {
    let cfg = toy_config();
    let mut env = make_env(&cfg, 3).expect("toy env");
    assert_eq!(env.act_dim(), 7);
    assert_eq!(env.obs_dim(), 7 + 12);
    let obs = env.reset();
    assert_eq!(obs.len(), 19);
    let step = env.step(&[0.5; 7]);
    assert_eq!(step.obs.len(), 19);
    assert!(!step.info.unstable);
    // A home pose of the wrong length is named.
    let mut bad = cfg.clone();
    bad.task.initial_joints_deg = vec![0.0; 6];
    let e = make_env(&bad, 3).err().expect("wrong length").to_string();
    assert!(
        e.contains("task.initial_joints_deg") && e.contains('7'),
        "{e}"
    );
    // The KR 50 keeps its 6 + 12.
    let kr50 = make_env(&Config::default(), 3).expect("kr50");
    assert_eq!((kr50.obs_dim(), kr50.act_dim()), (18, 6));
}

#[test]
fn ik_reaches_with_the_redundant_toy_arm() {
    let cfg = toy_config();
    let robot = Arc::new(toy());
    let mut ik = IkPolicy::new(robot, &cfg.task);
    let make = brickgrasp::task::env_factory(&cfg).expect("factory");
    let outcomes = brickgrasp::eval::run_episodes(&mut ik, &make, 7, 0..6).expect("episodes");
    let ok = outcomes.iter().filter(|o| o.success).count();
    assert!(ok >= 5, "{ok}/6 episodes reached the target");
}

fn save_checkpoint(dir: &Path, cfg: &Config, obs_dim: usize, act_dim: usize) {
    let sac = Sac::new(&cfg.agent, obs_dim, act_dim, 0).expect("agent");
    let norm = Normalizer::new(obs_dim, Some(10.0));
    brickgrasp::train::state::save(
        dir,
        &sac,
        &norm,
        cfg,
        brickgrasp::train::Counters::default(),
        &brickgrasp::train::ResumeState::default(),
    )
    .expect("save");
}

#[test]
fn checkpoint_records_the_dof_and_refuses_another_arm() {
    let dir = tempfile::tempdir().expect("tmp");
    let run: PathBuf = dir.path().join("kr50");
    save_checkpoint(&run, &Config::default(), 18, 6);
    let ck = brickgrasp::train::Checkpoint::load(&run).expect("load");
    assert_eq!(ck.meta.arm_dof, Some(6));
    ck.check_arm(&Robot::load_default().expect("kr50"))
        .expect("same arm");
    let e = ck.check_arm(&toy()).expect_err("toy has 7").to_string();
    assert!(
        e.contains("6 joints") && e.contains("toy7") && e.contains("has 7"),
        "{e}"
    );
    // A run whose URDF now describes another arm does not load.
    let swapped = dir.path().join("swapped");
    save_checkpoint(&swapped, &toy_config(), 18, 6);
    let e = brickgrasp::train::load_policy(&swapped)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("trained on an arm with 6 joints"), "{e}");
    // A 7-joint agent loads and acts with 7 values on the toy's observations.
    let seven = dir.path().join("seven");
    save_checkpoint(&seven, &toy_config(), 19, 7);
    let (_, mut policy) = brickgrasp::train::load_policy(&seven).expect("7-dof");
    let obs = make_env(&toy_config(), 1).expect("env").reset();
    assert_eq!(policy.act(&obs, 1, true).expect("act").len(), 7);
}

#[test]
fn visuals_are_drawn_and_a_link_without_one_falls_back_to_its_collision_meshes() {
    let text = std::fs::read_to_string(TOY_URDF).expect("fixture");
    // link3 loses its <visual>.
    let visual = r#"<visual><geometry><mesh filename="../meshes/link.stl" scale="1 1 0.5"/></geometry><material name="toy_grey"/></visual>"#;
    let at = text.find("<link name=\"link3\">").expect("link3");
    let cut = at + text[at..].find(visual).expect("link3 visual");
    let without = format!("{}{}", &text[..cut], &text[cut + visual.len()..]);
    let r = toy_from_text(&without, toy_urdf_dir()).expect("loads");
    let drawn = r.visual_bodies();
    let i = r
        .bodies
        .iter()
        .position(|b| b.name == "link3")
        .expect("link3");
    assert!(r.bodies[i].visuals.is_empty());
    assert_eq!(drawn[i].shapes.len(), r.bodies[i].shapes.len());
    assert_eq!(drawn[i].shapes[0].geometry, r.bodies[i].shapes[0].geometry);
    // link2 draws its visual mesh (the full STL in its URDF colour), not its hull.
    let j = r
        .bodies
        .iter()
        .position(|b| b.name == "link2")
        .expect("link2");
    assert_eq!(drawn[j].shapes[0].geometry, r.bodies[j].visuals[0].geometry);
    assert_ne!(drawn[j].shapes[0].geometry, r.bodies[j].shapes[0].geometry);
    assert_eq!(drawn[j].shapes[0].color, [0.1, 0.3, 0.8]);
}

/// `brickgrasp eval` on the toy arm from a config naming no package root: `package://`
/// meshes are found through `ROS_PACKAGE_PATH` (colon separated, a missing folder
/// skipped), and without it the command fails with one line naming the link and URL.
#[test]
fn ros_package_path_finds_packages_from_the_command_line() {
    let dir = tempfile::tempdir().expect("tmp");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let urdf = root.join(TOY_URDF);
    let toml = format!(
        r#"[robot]
urdf = "{}"
tcp_link = "tcp"

[task]
corner_x_mm = [350.0, 500.0]
corner_y_mm = [100.0, 300.0]
corner_z_mm = [50.0, 200.0]
azimuth_deg = [-45.0, 0.0]
altitude_deg = [0.0, 30.0]
grasp_offset_mm = [0.0, 0.0, 150.0]
initial_joints_deg = [0.0, 30.0, 0.0, 90.0, 0.0, 60.0, 0.0]
"#,
        urdf.display()
    );
    let cfg = dir.path().join("toy7.toml");
    std::fs::write(&cfg, toml).expect("write config");
    let run = |ros: Option<String>| {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_brickgrasp"));
        cmd.args([
            "eval",
            "--policy",
            "ik",
            "--episodes",
            "1",
            "--json",
            "--config",
        ])
        .arg(&cfg)
        .arg("--out")
        .arg(dir.path().join("eval"))
        .current_dir(dir.path());
        match ros {
            Some(v) => cmd.env("ROS_PACKAGE_PATH", v),
            None => cmd.env_remove("ROS_PACKAGE_PATH"),
        };
        cmd.output().expect("run brickgrasp")
    };
    let none = run(None);
    assert!(!none.status.success());
    let err = String::from_utf8_lossy(&none.stderr);
    let line = err.trim();
    assert!(
        line.starts_with("error: ")
            && line.contains("link `link5`")
            && line.contains("package://toy7_description/meshes/link.stl"),
        "{line}"
    );
    assert_eq!(line.lines().count(), 1, "{line}");
    let fixtures = root.join(PACKAGE_ROOT);
    let ok = run(Some(format!("/nonexistent/ws/src:{}", fixtures.display())));
    let v = common::json_stdout(&ok);
    assert_eq!(v["episodes"], 1);
}

#[test]
fn bench_counts_the_colliders_and_times_the_load() {
    let cfg = Config {
        robot: toy_robot_config(),
        ..Config::default()
    };
    let f = brickgrasp::bench::robot_load(&cfg, 2).expect("figures");
    let r = toy();
    assert_eq!((f.name.as_str(), f.dof, f.bodies), ("toy7", 7, 8));
    assert_eq!(
        f.colliders,
        r.bodies.iter().map(|b| b.shapes.len()).sum::<usize>()
    );
    assert!(f.collider_vertices > 0 && f.visual_triangles > 0);
    assert!(f.load_ms > 0.0 && f.load_ms.is_finite());
    let kr50 = brickgrasp::bench::robot_load(&Config::default(), 1).expect("kr50");
    assert_eq!(
        (kr50.dof, kr50.collider_vertices, kr50.visual_triangles),
        (6, 0, 0)
    );
}
