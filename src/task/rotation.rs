//! The measures of pose error: the rotation error by the configured metric, and the
//! relative pose error the observation carries.

use crate::config::RotationMetric;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use std::f64::consts::PI;

/// Target position minus TCP position, and the rotation vector taking the TCP's
/// orientation to the target's, both in the base frame.
pub fn relative_error(
    tcp: &Isometry3<f64>,
    target: &Isometry3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let dp = target.translation.vector - tcp.translation.vector;
    let rv = (target.rotation * tcp.rotation.inverse()).scaled_axis();
    (dp, rv)
}

/// Orientation error (rad) between the TCP and the target by `metric`.
pub fn rotation_error(
    metric: RotationMetric,
    tcp: &UnitQuaternion<f64>,
    target: &UnitQuaternion<f64>,
) -> f64 {
    match metric {
        // 2 atan2(|v|, |w|) of q_target * q_tcp^-1: q and -q are the same rotation.
        RotationMetric::Geodesic => {
            let d = target * tcp.inverse();
            let q = d.quaternion();
            2.0 * q.imag().norm().atan2(q.w.abs())
        }
        RotationMetric::StudyAzimuthAltitude => {
            let az_alt = |r: &UnitQuaternion<f64>| {
                let z = r * Vector3::z();
                (z.y.atan2(z.x), z.z.clamp(-1.0, 1.0).asin())
            };
            let (a1, h1) = az_alt(tcp);
            let (a2, h2) = az_alt(target);
            let mut da = (a1 - a2).abs() % (2.0 * PI);
            if da > PI {
                da = 2.0 * PI - da;
            }
            da + (h1 - h2).abs()
        }
    }
}
