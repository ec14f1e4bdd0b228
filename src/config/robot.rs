//! `[robot]`: which arm the worlds load and how its meshes collide.

use serde::{Deserialize, Serialize};

/// Which robot to load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// URDF path of the arm; empty = the bundled KR 50 R2500. Default "".
    pub urdf: String,
    /// Name of the tool-centre-point link. Default "tcp".
    pub tcp_link: String,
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

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            urdf: String::new(),
            tcp_link: "tcp".into(),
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
