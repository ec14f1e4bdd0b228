//! The goal view of the reach task, for hindsight relabelling: a pose as a 7-vector.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

/// Length of the reach task's goal: a pose, position (m) then unit quaternion
/// `(i, j, k, w)`, in the base frame.
pub const GOAL_DIM: usize = 7;

/// A pose as a goal vector.
pub fn pose_to_goal(p: &Isometry3<f64>) -> Vec<f32> {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
        .iter()
        .map(|v| *v as f32)
        .collect()
}

/// A goal vector as a pose (`None` if it is not 7 finite values).
pub fn goal_to_pose(g: &[f32]) -> Option<Isometry3<f64>> {
    if g.len() != GOAL_DIM || g.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let v: Vec<f64> = g.iter().map(|x| f64::from(*x)).collect();
    let q = nalgebra::Quaternion::new(v[6], v[3], v[4], v[5]);
    if q.norm() < 1e-6 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}
