//! The robot as data: a URDF parsed into a tree of rigid bodies and joints, with the
//! serial arm from the root to the tool centre point singled out for kinematics.
//!
//! Links joined by `fixed` joints are merged into one body (their shapes and mass are
//! carried over), so every body the simulator builds moves on its own. Revolute and
//! continuous joints on the root-to-TCP path are the arm's degrees of freedom; prismatic
//! joints off that path are the gripper's fingers; a revolute joint off that path (a
//! gripper's linkage) is simulated, held at 0 by its motor. A joint off the path with
//! `<mimic>` follows its leader instead (see [`Mimic`]); an arm joint with `<mimic>` is
//! refused (the arm's joints are driven one by one). Other joint types are an error
//! naming the joint.

mod kinematics;
pub mod mesh;
mod mjcf;
mod mount;
mod urdf;

pub use kinematics::{ArmKinematics, Jacobian6};
pub use mount::Mount;

use crate::trajectory::{BodyKind, BodyVisual, Geometry, Pose, VisualShape};
use mesh::{MeshCache, MeshPaths};
use nalgebra::{Isometry3, Matrix3, Unit, Vector3};

/// The bundled arm: the KUKA KR 50 R2500, its flange frame `tool0`.
pub const DEFAULT_ARM_URDF: &str = include_str!("../../assets/kr50_r2500.urdf");
/// The bundled gripper: a 2FGP20-like parallel gripper, a URDF fragment whose root
/// link mounts on a flange and whose TCP link is `tcp`.
pub const DEFAULT_GRIPPER_URDF: &str = include_str!("../../assets/grippers/onrobot_2fgp20.urdf");

/// Read and parse the URDF file at `path`; also its folder (relative mesh paths start
/// there).
fn read_urdf(
    path: &std::path::Path,
) -> crate::Result<(urdf_rs::Robot, Option<std::path::PathBuf>)> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| crate::Error::io("read URDF", path.display().to_string(), e))?;
    let dir = path.parent().map(|d| {
        if d.as_os_str().is_empty() {
            std::path::PathBuf::from(".")
        } else {
            d.to_path_buf()
        }
    });
    Ok((urdf::parse(&text)?, dir))
}

/// A collision or visual shape placed in its body's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkShape {
    pub local: Isometry3<f64>,
    pub geometry: Geometry,
    pub color: [f32; 3],
}

/// One rigid body of the robot (a URDF link plus every link fixed to it).
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// Name of the URDF link that heads this body.
    pub name: String,
    /// Names of the URDF links merged into it (the head first).
    pub merged_links: Vec<String>,
    /// Mass, kg (0 for a massless frame).
    pub mass: f64,
    /// Centre of mass in the body frame, m.
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass, body axes, kg m^2.
    pub inertia: Matrix3<f64>,
    /// Collision shapes (a collision mesh is here as its convex pieces).
    pub shapes: Vec<LinkShape>,
    /// The `<visual>` shapes with their material colours (drawn instead of `shapes`
    /// when there are any).
    pub visuals: Vec<LinkShape>,
    pub kind: BodyKind,
}

/// Kind of a moving joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Prismatic,
}

/// A moving joint between two bodies.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Index of the parent body.
    pub parent: usize,
    /// Index of the child body.
    pub child: usize,
    /// Joint frame in the parent body frame; the child body frame coincides with it at
    /// joint value 0.
    pub origin: Isometry3<f64>,
    /// Joint axis in the joint frame (unit).
    pub axis: Unit<Vector3<f64>>,
    /// Range, rad or m (a continuous joint gets +-infinity).
    pub lower: f64,
    pub upper: f64,
    /// Speed limit, rad/s or m/s (infinite when the URDF gives none).
    pub max_velocity: f64,
    /// Effort limit, N m or N (infinite when none).
    pub max_effort: f64,
    /// The joint this one follows (URDF `<mimic>`); `None` for a joint of its own.
    pub mimic: Option<Mimic>,
}

/// A joint that follows another (URDF `<mimic>`): its value is `multiplier * q +
/// offset` for the leader's value `q`, kept within its own limits (as the simulated
/// joint is). Only joints off the arm follow: a linkage drawn with the arm or the
/// gripper. The grasp task drives its two fingers itself, together, so there a finger's
/// own `<mimic>` is not applied (joints that follow a finger still follow it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mimic {
    /// Index into [`Robot::joints`] of the joint followed; the loader makes sure it is
    /// not itself a follower.
    pub leader: usize,
    /// Default 1 (URDF), follower units per leader unit.
    pub multiplier: f64,
    /// Default 0 (URDF), rad or m (the follower's unit).
    pub offset: f64,
}

impl Mimic {
    /// The follower's value for the leader's value `leader`, within the follower's
    /// `[lower, upper]`.
    pub fn follow(&self, leader: f64, lower: f64, upper: f64) -> f64 {
        // max/min, not clamp: never a panic, whatever a hand-built joint holds.
        (self.multiplier * leader + self.offset)
            .max(lower)
            .min(upper)
    }
}

/// A robot loaded from URDF.
#[derive(Clone, Debug)]
pub struct Robot {
    pub name: String,
    /// Bodies; index 0 is the root (fixed to the world).
    pub bodies: Vec<Body>,
    /// Moving joints, parents before children.
    pub joints: Vec<Joint>,
    /// Indices into `joints` of the arm's degrees of freedom, root to tip.
    pub arm_joints: Vec<usize>,
    /// Body carrying the tool centre point, and the TCP frame in that body.
    pub tcp_body: usize,
    pub tcp_offset: Isometry3<f64>,
    /// Kinematics of the arm (root to TCP), precomputed.
    pub kinematics: ArmKinematics,
    /// Pairs of bodies (lower index first) that never collide, from
    /// `robot.ignore_collision_pairs` (joined bodies never do, without being listed).
    pub ignored_pairs: Vec<(usize, usize)>,
}

impl Robot {
    /// Parse URDF text; `tcp_link` names the link whose frame is the tool centre point.
    /// Mesh paths resolve from the working directory, `ROS_PACKAGE_PATH` and
    /// `AMENT_PREFIX_PATH`.
    pub fn from_urdf_str(text: &str, tcp_link: &str) -> crate::Result<Self> {
        Self::from_urdf_str_with(
            text,
            tcp_link,
            MeshPaths::new(None, &[]),
            crate::config::MeshCollision::default(),
        )
    }

    /// Parse URDF text with meshes found through `paths` and collided as `mode` says.
    pub fn from_urdf_str_with(
        text: &str,
        tcp_link: &str,
        paths: MeshPaths,
        mode: crate::config::MeshCollision,
    ) -> crate::Result<Self> {
        let parsed = urdf::parse(text)?;
        Self::build(&parsed, tcp_link, paths, mode)
    }

    /// An arm's URDF text with a gripper's URDF text mounted on it (see [`Mount`]).
    pub fn from_urdf_parts(
        arm: &str,
        gripper: &str,
        mount: &Mount,
        tcp_link: &str,
    ) -> crate::Result<Self> {
        let mut parsed = urdf::parse(arm)?;
        mount::mount_gripper(&mut parsed, urdf::parse(gripper)?, None, mount)?;
        Self::build(
            &parsed,
            tcp_link,
            MeshPaths::new(None, &[]),
            crate::config::MeshCollision::default(),
        )
    }

    fn build(
        parsed: &urdf_rs::Robot,
        tcp_link: &str,
        paths: MeshPaths,
        mode: crate::config::MeshCollision,
    ) -> crate::Result<Self> {
        let mut meshes = urdf::MeshContext {
            paths,
            mode,
            cache: MeshCache::default(),
        };
        urdf::build(parsed, tcp_link, &mut meshes)
    }

    /// Mark the named link pairs as never colliding; a name that is no link is an error.
    pub fn ignore_collisions(&mut self, pairs: &[[String; 2]]) -> crate::Result<()> {
        for (k, [a, b]) in pairs.iter().enumerate() {
            let body_of = |name: &str| {
                self.body_of_link(name).ok_or_else(|| {
                    crate::Error::config(
                        format!("robot.ignore_collision_pairs[{k}]"),
                        format!("`{name}` is not a link of the robot"),
                    )
                })
            };
            let (i, j) = (body_of(a)?, body_of(b)?);
            self.ignore_pair(i, j);
        }
        Ok(())
    }

    /// The body a URDF link was merged into.
    fn body_of_link(&self, name: &str) -> Option<usize> {
        self.bodies
            .iter()
            .position(|body| body.merged_links.iter().any(|l| l == name))
    }

    /// Keep bodies `i` and `j` from colliding (once; a body with itself is no pair).
    fn ignore_pair(&mut self, i: usize, j: usize) {
        let pair = (i.min(j), i.max(j));
        if i != j && !self.ignored_pairs.contains(&pair) {
            self.ignored_pairs.push(pair);
        }
    }

    /// The bundled KR 50 R2500 with the bundled gripper on its flange.
    pub fn load_default() -> crate::Result<Self> {
        Self::from_config(&crate::config::RobotConfig::default())
    }

    /// Read the MJCF file at `path` (meshes and includes relative to its folder);
    /// `tcp` names a body or a site, `fixed_joints` the joints held where the file draws
    /// them.
    pub fn from_mjcf_file(
        path: &std::path::Path,
        tcp: &str,
        fixed_joints: &[String],
        mode: crate::config::MeshCollision,
    ) -> crate::Result<Self> {
        let converted = mjcf::read(path, &[tcp], fixed_joints)?;
        Self::from_mjcf(converted, tcp, mode)
    }

    /// MJCF text (includes and meshes relative to the working directory).
    pub fn from_mjcf_str(text: &str, tcp: &str) -> crate::Result<Self> {
        let converted = mjcf::parse(text, std::path::Path::new("."), &[tcp], &[])?;
        Self::from_mjcf(converted, tcp, crate::config::MeshCollision::default())
    }

    fn from_mjcf(
        converted: mjcf::Converted,
        tcp: &str,
        mode: crate::config::MeshCollision,
    ) -> crate::Result<Self> {
        let mut robot = Self::build(&converted.robot, tcp, MeshPaths::new(None, &[]), mode)
            .map_err(as_mjcf_error)?;
        robot.ignore_existing_pairs(&converted.excluded_pairs);
        Ok(robot)
    }

    /// Mark the pairs of `pairs` whose two links both exist as never colliding (MJCF
    /// excludes may name bodies a mounted gripper replaced).
    fn ignore_existing_pairs(&mut self, pairs: &[[String; 2]]) {
        let found: Vec<(usize, usize)> = pairs
            .iter()
            .filter_map(|[a, b]| Some((self.body_of_link(a)?, self.body_of_link(b)?)))
            .collect();
        for (i, j) in found {
            self.ignore_pair(i, j);
        }
    }

    /// Load the arm `cfg` names (empty paths = bundled) with the gripper it mounts.
    pub fn from_config(cfg: &crate::config::RobotConfig) -> crate::Result<Self> {
        let mut excluded_pairs = Vec::new();
        let (mut parsed, dir) = if !cfg.mjcf.is_empty() {
            if !cfg.urdf.is_empty() {
                return Err(crate::Error::config(
                    "robot.mjcf",
                    format!(
                        "robot.urdf (`{}`) and robot.mjcf (`{}`) are both set: set one of the two",
                        cfg.urdf, cfg.mjcf
                    ),
                ));
            }
            let mut anchors = vec![cfg.tcp_link.as_str()];
            anchors.extend(cfg.gripper.mount_link(false));
            let converted =
                mjcf::read(std::path::Path::new(&cfg.mjcf), &anchors, &cfg.fixed_joints)?;
            excluded_pairs = converted.excluded_pairs;
            (converted.robot, None)
        } else if cfg.urdf.is_empty() {
            (urdf::parse(DEFAULT_ARM_URDF)?, None)
        } else {
            read_urdf(std::path::Path::new(&cfg.urdf))?
        };
        hold_fixed_joints(&mut parsed, &cfg.fixed_joints)?;
        if let Some(link) = cfg.gripper.mount_link(cfg.is_bundled()) {
            let (gripper, gripper_dir) = if cfg.gripper.urdf.is_empty() {
                (urdf::parse(DEFAULT_GRIPPER_URDF)?, None)
            } else {
                read_urdf(std::path::Path::new(&cfg.gripper.urdf))?
            };
            let mount = Mount {
                link,
                xyz_m: cfg.gripper.xyz_mm.map(|v| v / 1000.0),
                rpy_rad: cfg.gripper.rpy_deg.map(f64::to_radians),
            };
            mount::mount_gripper(&mut parsed, gripper, gripper_dir.as_deref(), &mount)?;
        }
        let tcp = offset_tcp(&mut parsed, cfg)?;
        let paths = MeshPaths::new(dir, &cfg.package_paths);
        let built = Self::build(&parsed, &tcp, paths, cfg.mesh_collision);
        let mut robot = if cfg.mjcf.is_empty() {
            built?
        } else {
            built.map_err(as_mjcf_error)?
        };
        robot.ignore_existing_pairs(&excluded_pairs);
        robot.ignore_collisions(&cfg.ignore_collision_pairs)?;
        Ok(robot)
    }

    /// The gripper's fingers: indices into `joints` of the prismatic joints off the arm.
    pub fn finger_joints(&self) -> Vec<usize> {
        (0..self.joints.len())
            .filter(|j| {
                self.joints[*j].kind == JointKind::Prismatic && !self.arm_joints.contains(j)
            })
            .collect()
    }

    /// Refuse a gripper the grasp task cannot drive. It drives two prismatic fingers on
    /// one body, open at 0 and closing (coming together) with positive travel up to
    /// `stroke_m`; a gripper built the other way round (0 = closed, as the Panda's) would
    /// open when told to close.
    pub fn check_parallel_gripper(&self, stroke_m: f64) -> crate::Result<()> {
        let refuse = |why: String| {
            Err(crate::Error::config(
                "task.kind",
                format!(
                    "the grasp task needs a parallel gripper: robot `{}` {why}",
                    self.name
                ),
            ))
        };
        let fingers = self.finger_joints();
        let [a, b] = fingers[..] else {
            return refuse(format!(
                "has {} prismatic finger joints off the arm, not 2",
                fingers.len()
            ));
        };
        let (fa, fb) = (&self.joints[a], &self.joints[b]);
        if fa.parent != fb.parent {
            return refuse(format!(
                "has fingers `{}` and `{}` on different bodies",
                fa.name, fb.name
            ));
        }
        let at = |f: &Joint, q: f64| {
            f.origin.translation.vector + f.origin.rotation * (f.axis.into_inner() * q)
        };
        let gap = |q: f64| (at(fa, q) - at(fb, q)).norm();
        if gap(stroke_m) >= gap(0.0) {
            return refuse(format!(
                "has fingers `{}` and `{}` that do not come together with positive travel (0 = open, positive = closing)",
                fa.name, fb.name
            ));
        }
        Ok(())
    }

    /// Number of arm degrees of freedom.
    pub fn dof(&self) -> usize {
        self.arm_joints.len()
    }

    /// The arm joint `i` (0-based, root to tip).
    pub fn arm_joint(&self, i: usize) -> &Joint {
        &self.joints[self.arm_joints[i]]
    }

    /// Lower and upper limits of the arm joints.
    pub fn arm_limits(&self) -> Vec<(f64, f64)> {
        self.arm_joints
            .iter()
            .map(|&j| (self.joints[j].lower, self.joints[j].upper))
            .collect()
    }

    /// World pose of every body for arm angles `q` (other joints at
    /// [`Robot::joint_values`]).
    pub fn body_isometries(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        self.body_isometries_all(&self.joint_values(q))
    }

    /// The value of every joint (in `joints` order) for arm angles `q`: the arm's from
    /// `q`, a follower's from its leader ([`Mimic`]), every other joint at 0.
    pub fn joint_values(&self, q: &[f64]) -> Vec<f64> {
        let mut values = vec![0.0; self.joints.len()];
        for (i, &j) in self.arm_joints.iter().enumerate() {
            values[j] = q.get(i).copied().unwrap_or(0.0);
        }
        self.apply_mimics(&mut values, &[]);
        values
    }

    /// Set every follower in `values` (one per joint) from its leader's value, except
    /// the joints in `driven` (driven by something else, as the grasp world's fingers).
    pub fn apply_mimics(&self, values: &mut [f64], driven: &[usize]) {
        // Leaders are never followers themselves, so one pass sees every leader's value.
        for (j, joint) in self.joints.iter().enumerate() {
            if let (Some(m), false) = (joint.mimic, driven.contains(&j)) {
                let leader = values.get(m.leader).copied().unwrap_or(0.0);
                if let Some(v) = values.get_mut(j) {
                    *v = m.follow(leader, joint.lower, joint.upper);
                }
            }
        }
    }

    /// World pose of every body for values of every joint (in `joints` order).
    pub fn body_isometries_all(&self, values: &[f64]) -> Vec<Isometry3<f64>> {
        let mut poses = vec![Isometry3::identity(); self.bodies.len()];
        for (j, joint) in self.joints.iter().enumerate() {
            let v = values.get(j).copied().unwrap_or(0.0);
            poses[joint.child] = poses[joint.parent] * joint.origin * joint_motion(joint, v);
        }
        poses
    }

    /// Body poses as trajectory poses (for recording).
    pub fn body_poses(&self, q: &[f64]) -> Vec<Pose> {
        self.body_isometries(q)
            .iter()
            .map(Pose::from_isometry)
            .collect()
    }

    /// TCP pose for arm angles `q`.
    pub fn tcp_pose(&self, q: &[f64]) -> Isometry3<f64> {
        self.kinematics.tcp_pose(q)
    }

    /// The robot's bodies as renderer geometry: each body's visuals, or its collision
    /// shapes where it has none.
    pub fn visual_bodies(&self) -> Vec<BodyVisual> {
        self.bodies
            .iter()
            .map(|b| BodyVisual {
                name: b.name.clone(),
                kind: b.kind,
                shapes: if b.visuals.is_empty() {
                    &b.shapes
                } else {
                    &b.visuals
                }
                .iter()
                .map(|s| VisualShape {
                    local: Pose::from_isometry(&s.local),
                    geometry: s.geometry.clone(),
                    color: s.color,
                })
                .collect(),
            })
            .collect()
    }
}

/// Make the joints `names` (`robot.fixed_joints`) fixed; a name that is no joint is an
/// error.
fn hold_fixed_joints(parsed: &mut urdf_rs::Robot, names: &[String]) -> crate::Result<()> {
    for (k, name) in names.iter().enumerate() {
        let joint = parsed
            .joints
            .iter_mut()
            .find(|j| j.name == *name)
            .ok_or_else(|| {
                crate::Error::config(
                    format!("robot.fixed_joints[{k}]"),
                    format!("`{name}` is not a joint of the robot"),
                )
            })?;
        joint.joint_type = urdf_rs::JointType::Fixed;
    }
    Ok(())
}

/// The TCP link's name: `robot.tcp_link`, or, with a `robot.tcp_xyz_mm`/`tcp_rpy_deg`
/// offset, a link `<tcp_link>/tcp` added at that offset.
fn offset_tcp(
    parsed: &mut urdf_rs::Robot,
    cfg: &crate::config::RobotConfig,
) -> crate::Result<String> {
    if cfg.tcp_xyz_mm == [0.0; 3] && cfg.tcp_rpy_deg == [0.0; 3] {
        return Ok(cfg.tcp_link.clone());
    }
    if cfg
        .tcp_xyz_mm
        .iter()
        .chain(&cfg.tcp_rpy_deg)
        .any(|v| !v.is_finite())
    {
        return Err(crate::Error::config(
            "robot.tcp_xyz_mm",
            "the TCP offset (tcp_xyz_mm, tcp_rpy_deg) must be finite",
        ));
    }
    let name = format!("{}/tcp", cfg.tcp_link);
    parsed.links.push(urdf_rs::Link {
        name: name.clone(),
        inertial: urdf_rs::Inertial::default(),
        visual: Vec::new(),
        collision: Vec::new(),
    });
    parsed.joints.push(urdf_rs::Joint {
        name: format!("{name}_offset"),
        joint_type: urdf_rs::JointType::Fixed,
        origin: urdf_rs::Pose {
            xyz: urdf_rs::Vec3(cfg.tcp_xyz_mm.map(|v| v / 1000.0)),
            rpy: urdf_rs::Vec3(cfg.tcp_rpy_deg.map(f64::to_radians)),
        },
        parent: urdf_rs::LinkName {
            link: cfg.tcp_link.clone(),
        },
        child: urdf_rs::LinkName { link: name.clone() },
        axis: urdf_rs::Axis {
            xyz: urdf_rs::Vec3([1.0, 0.0, 0.0]),
        },
        limit: urdf_rs::JointLimit::default(),
        calibration: None,
        dynamics: None,
        mimic: None,
        safety_controller: None,
    });
    Ok(name)
}

/// An error of the URDF checks on a robot read from MJCF, told in MJCF's words (a link
/// there is a body).
fn as_mjcf_error(e: crate::Error) -> crate::Error {
    match e {
        crate::Error::Urdf { element, reason } => crate::Error::Mjcf {
            element: element.replace("link `", "body `"),
            reason,
        },
        other => other,
    }
}

/// The child-frame motion of `joint` at value `v`.
pub(crate) fn joint_motion(joint: &Joint, v: f64) -> Isometry3<f64> {
    match joint.kind {
        JointKind::Revolute => Isometry3::from_parts(
            nalgebra::Translation3::identity(),
            nalgebra::UnitQuaternion::from_axis_angle(&joint.axis, v),
        ),
        JointKind::Prismatic => {
            Isometry3::translation(joint.axis.x * v, joint.axis.y * v, joint.axis.z * v)
        }
    }
}

#[cfg(test)]
mod tests;
