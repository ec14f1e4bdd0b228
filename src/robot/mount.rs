//! A gripper is a description of its own: a URDF fragment whose root link is fixed to a
//! link of the arm (its flange). Mounting works on the parsed descriptions, before the
//! bodies are built, so the merged robot loads exactly as one URDF holding both would.
//!
//! Whatever hangs below the mount link (the arm's own hand, its fingers, a TCP frame) is
//! taken off first: a real cell bolts its gripper where the hand was.

use crate::error::{Error, Result};
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// Where a gripper is fixed: the arm's link and the gripper root's pose in that link's
/// frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Mount<'a> {
    /// The arm's link the gripper is fixed to.
    pub link: &'a str,
    /// Gripper root in the mount link's frame: translation, m.
    pub xyz_m: [f64; 3],
    /// Gripper root in the mount link's frame: roll, pitch, yaw, rad.
    pub rpy_rad: [f64; 3],
}

fn mount_error(reason: impl Into<String>) -> Error {
    Error::config("robot.gripper.mount", reason)
}

fn gripper_error(gripper: &urdf_rs::Robot, reason: impl Into<String>) -> Error {
    Error::Urdf {
        element: format!("gripper `{}`", gripper.name),
        reason: reason.into(),
    }
}

/// The links below `link` in `robot`, `link` itself excluded.
fn descendants(robot: &urdf_rs::Robot, link: &str) -> HashSet<String> {
    let mut below = HashSet::new();
    let mut frontier = vec![link.to_string()];
    while let Some(parent) = frontier.pop() {
        for j in robot.joints.iter().filter(|j| j.parent.link == parent) {
            // A cycle is the loader's to report: never walk a link twice.
            if below.insert(j.child.link.clone()) {
                frontier.push(j.child.link.clone());
            }
        }
    }
    below
}

/// The one link of `gripper` that no joint has as its child.
fn root_link(gripper: &urdf_rs::Robot) -> Result<String> {
    let children: HashSet<&str> = gripper
        .joints
        .iter()
        .map(|j| j.child.link.as_str())
        .collect();
    let roots: Vec<&str> = gripper
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|l| !children.contains(l))
        .collect();
    match roots[..] {
        [root] => Ok(root.to_string()),
        _ => Err(gripper_error(
            gripper,
            format!(
                "a gripper needs one root link to mount, found {}: {roots:?}",
                roots.len()
            ),
        )),
    }
}

/// Give every visual of `gripper` that names a robot-level material its colour inline,
/// so the arm's materials of the same name cannot recolour it.
fn inline_materials(gripper: &mut urdf_rs::Robot) {
    let colors: HashMap<String, urdf_rs::Color> = gripper
        .materials
        .iter()
        .filter_map(|m| m.color.clone().map(|c| (m.name.clone(), c)))
        .collect();
    for visual in gripper.links.iter_mut().flat_map(|l| l.visual.iter_mut()) {
        if let Some(m) = visual.material.as_mut() {
            if m.color.is_none() {
                m.color = colors.get(&m.name).cloned();
            }
        }
    }
}

/// Make the gripper's relative mesh paths absolute from its own folder: once merged,
/// the arm's folder would be the one they resolve from.
fn anchor_meshes(gripper: &mut urdf_rs::Robot, dir: &Path) {
    let relative = |f: &str| !f.contains("://") && !Path::new(f).is_absolute();
    let geometries = gripper.links.iter_mut().flat_map(|l| {
        l.visual
            .iter_mut()
            .map(|v| &mut v.geometry)
            .chain(l.collision.iter_mut().map(|c| &mut c.geometry))
    });
    for geometry in geometries {
        if let urdf_rs::Geometry::Mesh { filename, .. } = geometry {
            if relative(filename) {
                *filename = dir.join(&*filename).display().to_string();
            }
        }
    }
}

/// Fix `gripper` (read from `gripper_dir`, if from a file) to `arm` at `mount`, replacing
/// whatever hung below the mount link. A missing mount link, a gripper without one root,
/// or a gripper name that clashes with one of the arm's is an error naming it.
pub(super) fn mount_gripper(
    arm: &mut urdf_rs::Robot,
    mut gripper: urdf_rs::Robot,
    gripper_dir: Option<&Path>,
    mount: &Mount,
) -> Result<()> {
    if !arm.links.iter().any(|l| l.name == mount.link) {
        let names: Vec<&str> = arm.links.iter().map(|l| l.name.as_str()).collect();
        return Err(mount_error(format!(
            "`{}` is not a link of the arm (its links: {})",
            mount.link,
            names.join(", ")
        )));
    }
    if mount
        .xyz_m
        .iter()
        .chain(&mount.rpy_rad)
        .any(|v| !v.is_finite())
    {
        return Err(Error::config(
            "robot.gripper",
            "the mount's xyz_mm and rpy_deg must be finite",
        ));
    }
    let root = root_link(&gripper)?;
    let removed = descendants(arm, mount.link);
    arm.links.retain(|l| !removed.contains(&l.name));
    arm.joints.retain(|j| !removed.contains(&j.child.link));

    let mount_joint = format!("{}_gripper", mount.link);
    let arm_links: HashSet<&str> = arm.links.iter().map(|l| l.name.as_str()).collect();
    let arm_joints: HashSet<&str> = arm.joints.iter().map(|j| j.name.as_str()).collect();
    if let Some(l) = gripper
        .links
        .iter()
        .find(|l| arm_links.contains(l.name.as_str()))
    {
        return Err(gripper_error(
            &gripper,
            format!("link `{}` is also a link of the arm", l.name),
        ));
    }
    if let Some(j) = gripper
        .joints
        .iter()
        .find(|j| arm_joints.contains(j.name.as_str()) || j.name == mount_joint)
    {
        return Err(gripper_error(
            &gripper,
            format!("joint `{}` is also a joint of the arm", j.name),
        ));
    }
    if arm_joints.contains(mount_joint.as_str()) {
        return Err(mount_error(format!(
            "the arm already has a joint `{mount_joint}`, the name the mount joint takes"
        )));
    }
    inline_materials(&mut gripper);
    if let Some(dir) = gripper_dir {
        anchor_meshes(&mut gripper, dir);
    }
    let origin = urdf_rs::Pose {
        xyz: urdf_rs::Vec3(mount.xyz_m),
        rpy: urdf_rs::Vec3(mount.rpy_rad),
    };
    arm.joints.push(super::urdf::fixed_joint(
        &mount_joint,
        mount.link,
        &root,
        origin,
    ));
    arm.links.append(&mut gripper.links);
    arm.joints.append(&mut gripper.joints);
    arm.name = format!("{}+{}", arm.name, gripper.name);
    Ok(())
}
