//! `[robot]`: which arm the worlds load and how its meshes collide.

use serde::{Deserialize, Serialize};

/// Which robot to load.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// URDF path; empty = the bundled KR 50 R2500 + 2FGP20-like gripper. Default "".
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
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            urdf: String::new(),
            tcp_link: "tcp".into(),
            package_paths: Vec::new(),
            mesh_collision: MeshCollision::default(),
            ignore_collision_pairs: Vec::new(),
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
