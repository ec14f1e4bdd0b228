//! `[robot]`: which arm the worlds load and how its meshes collide.

use serde::{Deserialize, Serialize};

/// Which robot to load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// URDF path of the arm; empty = the bundled KR 50 R2500 (unless `mjcf` is set).
    /// Default "".
    pub urdf: String,
    /// MJCF (MuJoCo XML) path of the arm, in place of `urdf` (set one of the two, not
    /// both). Default "".
    pub mjcf: String,
    /// Name of the tool-centre-point link (for an MJCF arm: a body or a site). Default
    /// "tcp".
    pub tcp_link: String,
    /// The tool centre point in `tcp_link`'s frame: translation, mm (its z axis is the
    /// approach). Default [0, 0, 0].
    pub tcp_xyz_mm: [f64; 3],
    /// The tool centre point in `tcp_link`'s frame: roll, pitch, yaw (URDF order), deg; e.g.
    /// [0, 90, 0] turns a frame whose x axis points out of the gripper so that z does.
    /// Default [0, 0, 0].
    pub tcp_rpy_deg: [f64; 3],
    /// Joints held fixed where the description draws them (0 in URDF, the joint's `ref`
    /// in MJCF), as if they were fixed joints: a mobile base's, a torso lift. Default [].
    pub fixed_joints: Vec<String>,
    /// Folders searched for `package://NAME/...` mesh paths, before `ROS_PACKAGE_PATH`,
    /// `AMENT_PREFIX_PATH` and the URDF's own folder; each holds a folder `NAME`, is that
    /// folder, or holds the package named `NAME` deeper down (a workspace). Default [].
    pub package_paths: Vec<String>,
    /// How a collision mesh becomes colliders. Default "convex-hull".
    pub mesh_collision: MeshCollision,
    /// Pairs of link names that never collide with each other nor count as
    /// self-collision (joined links never do). Default [].
    pub ignore_collision_pairs: Vec<[String; 2]>,
    /// The gripper fixed to the arm (`[robot.gripper]`).
    pub gripper: GripperMountConfig,
}

impl RobotConfig {
    /// Whether this is the bundled arm (neither `urdf` nor `mjcf` set).
    pub fn is_bundled(&self) -> bool {
        self.urdf.is_empty() && self.mjcf.is_empty()
    }
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            urdf: String::new(),
            mjcf: String::new(),
            tcp_link: "tcp".into(),
            tcp_xyz_mm: [0.0; 3],
            tcp_rpy_deg: [0.0; 3],
            fixed_joints: Vec::new(),
            package_paths: Vec::new(),
            mesh_collision: MeshCollision::default(),
            ignore_collision_pairs: Vec::new(),
            gripper: GripperMountConfig::default(),
        }
    }
}

/// The link of the bundled arm the gripper mounts on unless told otherwise: its flange.
pub const DEFAULT_MOUNT_LINK: &str = "tool0";

/// A gripper description mounted on a link of the arm (`[robot.gripper]`): its root link
/// is fixed there, and whatever hung below that link (the arm's own hand) is taken off.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperMountConfig {
    /// URDF of the gripper (one root link); empty = the bundled 2FGP20-like gripper, whose
    /// TCP link is `tcp`. Default "".
    pub urdf: String,
    /// The arm's link the gripper is fixed to; "" = no gripper (the arm's URDF as it is).
    /// Unset (the default): `tool0` on the bundled arm, no gripper on an arm of your own.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mount: Option<String>,
    /// Gripper root in the mount link's frame: translation, mm. Default [0, 0, 0].
    pub xyz_mm: [f64; 3],
    /// Gripper root in the mount link's frame: roll, pitch, yaw (URDF order), deg.
    /// Default [0, 0, 0].
    pub rpy_deg: [f64; 3],
}

impl GripperMountConfig {
    /// The link the gripper mounts on, if one is mounted, for the bundled arm
    /// (`bundled_arm`) or an arm of the user's.
    pub fn mount_link(&self, bundled_arm: bool) -> Option<&str> {
        match self.mount.as_deref() {
            Some("") => None,
            Some(link) => Some(link),
            None => bundled_arm.then_some(DEFAULT_MOUNT_LINK),
        }
    }
}

/// Collider of a URDF collision mesh (`robot.mesh_collision`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MeshCollision {
    /// The mesh's convex hull (parry): one convex piece per mesh, fast. The default.
    #[default]
    ConvexHull,
    /// A convex decomposition (parry's VHACD) for concave links: several pieces that
    /// follow the hollows, slower to build.
    ConvexDecomposition,
}
