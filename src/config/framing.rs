//! The depth camera's default pose: the study's, carried over to the task's target
//! region, for a `[perception.camera]` that gives no `eye` or `look_at`.

use super::TaskConfig;

/// The depth camera's eye in the study's workcell, m (world): it frames the study's target
/// region.
pub const STUDY_EYE: [f64; 3] = [3.2, 2.8, 2.2];
/// The point the study's camera looks at, m (world).
pub const STUDY_LOOK_AT: [f64; 3] = [1.4, 0.9, 0.45];

/// Eye and look-at point, m, of the study's pose carried over to `task`'s region: turned
/// about the vertical through the base by the azimuth from the study's region to this one
/// (so the camera keeps its side of the region, away from the arm), moved with the
/// region's centre and scaled about it by the region's size (half its diagonal plus the
/// brick's diagonal, as the brick reaches that far from its sampled corner), but never so
/// near that the region's nearest brick comes closer than `near_m` (the sensor's nearest
/// depth). So the study's task gets the study's pose exactly, and a smaller arm's region
/// the same view from nearer, where the depth noise (growing with the square of the range)
/// is smaller too.
pub fn framed_pose(task: &TaskConfig, near_m: f64) -> ([f64; 3], [f64; 3]) {
    let study = TaskConfig::default();
    let same_region = task.corner_x_mm == study.corner_x_mm
        && task.corner_y_mm == study.corner_y_mm
        && task.corner_z_mm == study.corner_z_mm
        && task.brick_size_mm == study.brick_size_mm;
    let (from, to) = (region_centre(&study), region_centre(task));
    let eye_range = (0..3)
        .map(|i| (STUDY_EYE[i] - from[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let size = region_size(task);
    let s = (size / region_size(&study)).max((near_m + size) / eye_range);
    let azimuth = |c: [f64; 3]| c[1].atan2(c[0]);
    let turn = if to[0].hypot(to[1]) > 1e-9 {
        azimuth(to) - azimuth(from)
    } else {
        0.0
    };
    let framed = !same_region && s.is_finite() && s > 0.0 && turn.is_finite();
    let carried = |p: [f64; 3]| -> [f64; 3] {
        if !framed {
            return p;
        }
        let d = [p[0] - from[0], p[1] - from[1], p[2] - from[2]];
        let (sin, cos) = turn.sin_cos();
        let turned = [d[0] * cos - d[1] * sin, d[0] * sin + d[1] * cos, d[2]];
        std::array::from_fn(|i| to[i] + turned[i] * s)
    };
    (carried(STUDY_EYE), carried(STUDY_LOOK_AT))
}

/// Centre of the task's corner region, m.
fn region_centre(task: &TaskConfig) -> [f64; 3] {
    let mid = |r: [f64; 2]| (r[0] + r[1]) * 0.5e-3;
    [
        mid(task.corner_x_mm),
        mid(task.corner_y_mm),
        mid(task.corner_z_mm),
    ]
}

/// How far a brick can reach from the centre of the task's region, m: half the region's
/// diagonal plus the brick's diagonal.
fn region_size(task: &TaskConfig) -> f64 {
    let span = |r: [f64; 2]| (r[1] - r[0]) * 1e-3;
    let diagonal = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let region = [
        span(task.corner_x_mm),
        span(task.corner_y_mm),
        span(task.corner_z_mm),
    ];
    0.5 * diagonal(region) + diagonal(task.brick_size_mm.map(|v| v * 1e-3))
}
