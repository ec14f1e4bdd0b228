//! The observation's goal block: the study's layout (target position and brick angles)
//! or the relative one (pose error and its fine channels).

use super::{grasp_rotation, relative_error};
use crate::config::{ObservationMode, TaskConfig};
use nalgebra::Isometry3;

/// Scale of the fine rotation channels of the relative observation, rad.
pub const RELATIVE_FINE_ROTATION: f64 = 0.1;

/// The observation's goal block after the joint angles: for the study's layout the
/// target position and its brick angles (`angles`, or recovered from the grasp pose),
/// for the relative layout the pose error and its fine channels.
pub(crate) fn goal_observation(
    task: &TaskConfig,
    tcp: &Isometry3<f64>,
    grasp: &Isometry3<f64>,
    angles: Option<[f64; 3]>,
) -> Vec<f64> {
    match task.observation {
        ObservationMode::Study => {
            let p = grasp.translation.vector;
            let a = angles.unwrap_or_else(|| {
                let (rx, ry, rz) = (grasp.rotation * grasp_rotation().inverse()).euler_angles();
                [rx, ry, rz]
            });
            vec![p.x, p.y, p.z, a[0], a[1], a[2]]
        }
        ObservationMode::Relative => {
            let (dp, rv) = relative_error(tcp, grasp);
            let mut v = vec![dp.x, dp.y, dp.z, rv.x, rv.y, rv.z];
            let fine_m = task.observation_fine_mm / 1000.0;
            v.extend(dp.iter().map(|x| (x / fine_m).tanh()));
            v.extend(rv.iter().map(|x| (x / RELATIVE_FINE_ROTATION).tanh()));
            v
        }
    }
}
