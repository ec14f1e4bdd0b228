//! Target sampling: the brick's pose in the configured region and the grasp pose it asks for.

use crate::config::TaskConfig;
use crate::error::{Error, Result};
use crate::robot::Robot;
use crate::seed::Rng;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng as _;
use std::f64::consts::PI;

/// The grasp frame relative to the brick frame, after the offset: turned 180 deg about y
/// so the approach axis points into the brick.
pub fn grasp_rotation() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), PI)
}

/// A sampled brick and its target grasp pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Brick base-corner pose.
    pub brick: Isometry3<f64>,
    /// Rotation angles of the brick (rx, ry, rz), rad: `R = Rz(rz) Ry(ry) Rx(rx)`.
    pub angles: [f64; 3],
    /// The grasp pose the TCP must reach.
    pub grasp: Isometry3<f64>,
}

impl Target {
    /// The brick at `corner` (m) turned by `azimuth` about z and `altitude` about its x (rad).
    pub fn new(
        corner: Vector3<f64>,
        azimuth: f64,
        altitude: f64,
        grasp_offset: Vector3<f64>,
    ) -> Self {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), azimuth)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), altitude);
        let brick = Isometry3::from_parts(Translation3::from(corner), rot);
        let grasp =
            brick * Isometry3::from_parts(Translation3::from(grasp_offset), grasp_rotation());
        Target {
            brick,
            // Wrapped to (-pi, pi] as the relabelled goals' angles are (`euler_angles`),
            // so one pose has one encoding whatever range `task.azimuth_deg` samples.
            angles: [altitude, 0.0, wrap_angle(azimuth)],
            grasp,
        }
    }

    /// Rebuild from the observation's target block (position m, angles rad).
    pub fn grasp_from_observation(position: [f64; 3], angles: [f64; 3]) -> Isometry3<f64> {
        let [rx, ry, rz] = angles;
        let rot = UnitQuaternion::from_euler_angles(rx, ry, rz) * grasp_rotation();
        Isometry3::from_parts(
            Translation3::new(position[0], position[1], position[2]),
            rot,
        )
    }

    /// Draw a target from the configured ranges.
    pub fn sample(cfg: &TaskConfig, rng: &mut Rng) -> Self {
        let mut u = |r: [f64; 2]| {
            if r[1] > r[0] {
                rng.random_range(r[0]..=r[1])
            } else {
                r[0]
            }
        };
        let corner =
            Vector3::new(u(cfg.corner_x_mm), u(cfg.corner_y_mm), u(cfg.corner_z_mm)) / 1000.0;
        let azimuth = u(cfg.azimuth_deg).to_radians();
        let altitude = u(cfg.altitude_deg).to_radians();
        Target::new(
            corner,
            azimuth,
            altitude,
            Vector3::from(cfg.grasp_offset_mm) / 1000.0,
        )
    }
}

/// A necessary condition for reachability: the target lies within the arm's reach
/// (shoulder to wrist) plus the tool length from the shoulder circle. The reach is an
/// upper bound, the lengths of the links between shoulder and wrist, so that an arm
/// whose zero pose is bent (an L-shaped upper and forearm, the Panda's elbow offsets) is
/// not refused targets it can reach; the IK finds out the rest.
pub(crate) fn check_reachable(robot: &Robot, cfg: &TaskConfig) -> Result<()> {
    let (frames, tcp) = robot.kinematics.joint_frames(&vec![0.0; robot.dof()]);
    if frames.len() < 5 {
        return Ok(());
    }
    let shoulder = frames[1].translation.vector;
    // The wrist: the second joint from the tip (A5 of the KR 50).
    let wrist = frames[frames.len() - 2].translation.vector;
    let links: f64 = frames[1..frames.len() - 1]
        .windows(2)
        .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
        .sum();
    let reach = links + (tcp.translation.vector - wrist).norm();
    let offset = Vector3::from(cfg.grasp_offset_mm).norm() / 1000.0;
    let radial = shoulder.xy().norm();
    for &x in &cfg.corner_x_mm {
        for &y in &cfg.corner_y_mm {
            for &z in &cfg.corner_z_mm {
                let p = Vector3::new(x, y, z) / 1000.0;
                let horizontal = (p.xy().norm() - radial).abs();
                let dist = (horizontal * horizontal + (p.z - shoulder.z).powi(2)).sqrt() - offset;
                if dist > reach {
                    return Err(Error::Unreachable(format!(
                        "brick corner ({x}, {y}, {z}) mm is {:.0} mm from the shoulder, beyond the arm's {:.0} mm reach",
                        dist * 1000.0,
                        reach * 1000.0
                    )));
                }
            }
        }
    }
    Ok(())
}

/// `angle` (rad) wrapped to (-pi, pi], as the observation's azimuth is.
pub(crate) fn wrap_angle(angle: f64) -> f64 {
    angle.sin().atan2(angle.cos())
}
