//! Fitting a box of known size to the points of its visible faces.
//!
//! 1. **Initial guess.** RANSAC finds the dominant plane (one face); the principal axes
//!    of its inliers give the face's in-plane directions. Which box axis is the face
//!    normal, and which of the other two runs along the face's long direction, is not
//!    known: all six assignments are tried, each placed with its face on the plane and
//!    centred on the cloud's extent.
//! 2. **Refinement.** Point-to-plane ICP against the faces that can face the camera:
//!    each point is paired with the nearest point of the nearest visible face; inside the
//!    face's rectangle the residual is its distance along the face normal (point to
//!    plane), outside it the distance to the rectangle's edge (so a single visible face
//!    still pins the box in its plane). Gauss-Newton on a small rotation and translation,
//!    Huber weights. The assignment with the lowest robust cost wins.
//!
//! The result is the box's centre pose modulo the box's symmetries (the identity and the
//! half turns about its three axes): the rotation's columns are the box axes up to those
//! turns.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point3, Rotation3, SymmetricEigen, Translation3, UnitQuaternion,
    Vector3, Vector6,
};
use rand::{Rng, SeedableRng};

/// The fitted box and how well it fits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxFit {
    /// Centre of the box and its axes (rotation columns, modulo half turns), world frame.
    pub centre: Isometry3<f64>,
    /// RMS residual of the inliers, m.
    pub rms_m: f64,
    /// Fraction of the points within `tolerance` of the fitted surface.
    pub inlier_fraction: f64,
    /// Points used.
    pub points: usize,
}

/// RANSAC draws (deterministic stream) and ICP iterations.
const RANSAC_DRAWS: usize = 160;
const ICP_TRIAL_ITERATIONS: usize = 6;
const ICP_ITERATIONS: usize = 30;
/// Assignments refined to the end.
const REFINED_TRIALS: usize = 3;
/// Points (an even subsample) the short ICP runs that rank the assignments use; the
/// refinement uses all of them.
const TRIAL_POINTS: usize = 400;

/// Fit a box with half extents `half` (m, along its own x, y, z) to `points` seen from
/// `eye`. `tolerance` (m) is the distance within which a point counts as on the surface
/// (a few noise sigmas). `None` when there are too few points or no plane among them.
pub fn fit_box(
    points: &[Point3<f64>],
    eye: &Vector3<f64>,
    half: &Vector3<f64>,
    tolerance: f64,
) -> Option<BoxFit> {
    fit_box_candidates(points, eye, half, tolerance, REFINED_TRIALS)
        .and_then(|c| c.into_iter().next())
}

/// The fits of the `refine` most promising face-axis assignments (at most six), each
/// refined to the end, lowest robust cost first: [`fit_box`] keeps the first; a caller
/// whose checks refuse it can look at the others.
pub fn fit_box_candidates(
    points: &[Point3<f64>],
    eye: &Vector3<f64>,
    half: &Vector3<f64>,
    tolerance: f64,
    refine: usize,
) -> Option<Vec<BoxFit>> {
    if points.len() < 12 {
        return None;
    }
    let (normal, inliers) = dominant_plane(points, tolerance)?;
    let face: Vec<Point3<f64>> = inliers.iter().map(|&i| points[i]).collect();
    let (mean, axes) = principal_axes(&face);
    let mut n = normal;
    if n.dot(&(eye - mean.coords)) < 0.0 {
        n = -n;
    }
    // In-plane directions: the largest principal axis made orthogonal to the normal.
    let a1 = (axes.0 - n * n.dot(&axes.0)).normalize();
    let a2 = n.cross(&a1);
    let face_offset = median(face.iter().map(|p| n.dot(&p.coords)).collect());
    let mid = |d: &Vector3<f64>| {
        let mut s: Vec<f64> = points.iter().map(|p| d.dot(&p.coords)).collect();
        s.sort_by(f64::total_cmp);
        let k = s.len() / 50;
        (s[k] + s[s.len() - 1 - k]) * 0.5
    };
    let (m1, m2) = (mid(&a1), mid(&a2));
    let scan = Scan {
        points,
        eye,
        half,
        tolerance,
    };
    let stride = (points.len() / TRIAL_POINTS).max(1);
    let sample: Vec<Point3<f64>> = points.iter().step_by(stride).copied().collect();
    let sampled = Scan {
        points: &sample,
        ..scan
    };
    let mut trials: Vec<(f64, Isometry3<f64>)> = Vec::with_capacity(6);
    for k in 0..3 {
        for (i, j) in [((k + 1) % 3, (k + 2) % 3), ((k + 2) % 3, (k + 1) % 3)] {
            let mut cols = [Vector3::zeros(); 3];
            cols[k] = n;
            cols[i] = a1;
            cols[j] = a2;
            if Matrix3::from_columns(&cols).determinant() < 0.0 {
                cols[j] = -a2;
            }
            let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&cols));
            // The visible face lies on the plane; the box extends behind it.
            let centre = n * (face_offset - half[k]) + a1 * m1 + a2 * m2;
            let start = Isometry3::from_parts(
                Translation3::from(centre),
                UnitQuaternion::from_rotation_matrix(&rot),
            );
            let (pose, cost) = sampled.icp(start, ICP_TRIAL_ITERATIONS);
            trials.push((cost, pose));
        }
    }
    // Refine the most promising assignments to the end: two can be close after a few
    // iterations while only one is right.
    trials.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut refined: Vec<(Isometry3<f64>, f64)> = trials
        .iter()
        .take(refine.max(1))
        .map(|(_, start)| scan.icp(*start, ICP_ITERATIONS))
        .collect();
    refined.sort_by(|a, b| a.1.total_cmp(&b.1));
    Some(
        refined
            .into_iter()
            .map(|(centre, _)| scan.summarise(centre))
            .collect(),
    )
}

/// The points of one view and what the fit knows about them: the camera position and
/// the box's half extents (m), and the distance within which a point is on the surface.
#[derive(Clone, Copy)]
struct Scan<'a> {
    points: &'a [Point3<f64>],
    eye: &'a Vector3<f64>,
    half: &'a Vector3<f64>,
    tolerance: f64,
}

impl Scan<'_> {
    /// How well the box at `centre` fits the points.
    fn summarise(&self, centre: Isometry3<f64>) -> BoxFit {
        let inv = centre.inverse();
        let eye_l = (inv * Point3::from(*self.eye)).coords;
        let residuals: Vec<f64> = self
            .points
            .iter()
            .map(|p| residual(&(inv * p).coords, &eye_l, self.half).0.abs())
            .collect();
        let inl: Vec<f64> = residuals
            .iter()
            .copied()
            .filter(|e| *e < self.tolerance)
            .collect();
        let rms_m = if inl.is_empty() {
            f64::INFINITY
        } else {
            (inl.iter().map(|e| e * e).sum::<f64>() / inl.len() as f64).sqrt()
        };
        BoxFit {
            centre,
            rms_m,
            inlier_fraction: inl.len() as f64 / self.points.len() as f64,
            points: self.points.len(),
        }
    }

    /// Gauss-Newton ICP from `start`: the refined centre pose and the robust cost (mean
    /// Huber loss at scale `tolerance`).
    fn icp(&self, start: Isometry3<f64>, iterations: usize) -> (Isometry3<f64>, f64) {
        let mut pose = start;
        let huber = |e: f64, s: f64| {
            let a = e.abs();
            if a <= s {
                0.5 * e * e
            } else {
                s * (a - 0.5 * s)
            }
        };
        // The lowest-cost pose seen: a step that makes things worse is never kept.
        let mut best = (start, f64::INFINITY);
        for _ in 0..iterations {
            let inv = pose.inverse();
            let eye_l = (inv * Point3::from(*self.eye)).coords;
            let res: Vec<(Vector3<f64>, f64, Vector3<f64>)> = self
                .points
                .iter()
                .map(|p| {
                    let q = (inv * p).coords;
                    let (e, u) = residual(&q, &eye_l, self.half);
                    (q, e, u)
                })
                .collect();
            // Scale of the weights: the tolerance, or wider while far from converged.
            let mut abs: Vec<f64> = res.iter().map(|r| r.1.abs()).collect();
            let mid = abs.len() / 2;
            let (_, median, _) = abs.select_nth_unstable_by(mid, f64::total_cmp);
            let scale = self.tolerance.max(1.5 * *median);
            let cost =
                res.iter().map(|r| huber(r.1, self.tolerance)).sum::<f64>() / res.len() as f64;
            if cost < best.1 {
                best = (pose, cost);
            }
            let mut a = Matrix6::zeros();
            let mut b = Vector6::zeros();
            for (q, e, u) in &res {
                let w = if e.abs() <= scale {
                    1.0
                } else {
                    scale / e.abs()
                };
                let qu = q.cross(u);
                let j = Vector6::new(qu.x, qu.y, qu.z, u.x, u.y, u.z);
                a += j * j.transpose() * w;
                b += j * (w * e);
            }
            let damping = 1e-9 * a.trace().max(1e-12);
            a += Matrix6::identity() * damping;
            let Some(ch) = a.cholesky() else { break };
            let delta = -ch.solve(&b);
            let step = Isometry3::from_parts(
                Translation3::new(delta[3], delta[4], delta[5]),
                UnitQuaternion::from_scaled_axis(Vector3::new(delta[0], delta[1], delta[2])),
            );
            pose *= step.inverse();
            // Converged: steps of a micrometre / microradian.
            if delta.norm() < 1e-6 {
                break;
            }
        }
        best
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Three directions, largest variance first.
type Axes = (Vector3<f64>, Vector3<f64>, Vector3<f64>);

/// Mean and principal axes (largest variance first) of a point set.
fn principal_axes(points: &[Point3<f64>]) -> (Point3<f64>, Axes) {
    let n = points.len().max(1) as f64;
    let mean = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p.coords - mean;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov / n);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let col = |i: usize| eig.eigenvectors.column(order[i]).into_owned();
    (Point3::from(mean), (col(0), col(1), col(2)))
}

/// The plane with the most points within `tolerance` (RANSAC on three-point draws from
/// a fixed stream), refined by least squares on its inliers: its unit normal and inliers.
fn dominant_plane(points: &[Point3<f64>], tolerance: f64) -> Option<(Vector3<f64>, Vec<usize>)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x0b71c);
    let n = points.len();
    // Count on a subsample of big clouds: the winner is the same plane.
    let stride = (n / 1500).max(1);
    let mut best: Option<(usize, Vector3<f64>, Point3<f64>)> = None;
    for _ in 0..RANSAC_DRAWS {
        let (a, b, c) = (
            points[rng.random_range(0..n)],
            points[rng.random_range(0..n)],
            points[rng.random_range(0..n)],
        );
        let normal = (b - a).cross(&(c - a));
        if normal.norm() < 1e-9 {
            continue;
        }
        let normal = normal.normalize();
        let count = points
            .iter()
            .step_by(stride)
            .filter(|p| normal.dot(&(*p - a)).abs() < tolerance)
            .count();
        if best.as_ref().is_none_or(|(k, _, _)| count > *k) {
            best = Some((count, normal, a));
        }
    }
    let (_, normal, origin) = best?;
    let inliers: Vec<usize> = (0..n)
        .filter(|&i| normal.dot(&(points[i] - origin)).abs() < tolerance)
        .collect();
    if inliers.len() < 3 {
        return None;
    }
    let set: Vec<Point3<f64>> = inliers.iter().map(|&i| points[i]).collect();
    let (_, (_, _, refined)) = principal_axes(&set);
    Some((refined.normalize(), inliers))
}

/// Residual of a point `q` seen from `eye` (both in the box frame): (signed distance,
/// unit direction of the residual). When the point's view ray enters the box, against
/// the face it enters through (point to plane): depth noise moves a point along its ray,
/// so only the pixel decides which face it belongs to. When the ray misses the box, the
/// distance to the nearest face the camera can see (this pulls the box under the pixel).
fn residual(q: &Vector3<f64>, eye: &Vector3<f64>, half: &Vector3<f64>) -> (f64, Vector3<f64>) {
    if let Some((k, sign)) = entry_face(eye, &(q - eye), half) {
        let mut normal = Vector3::zeros();
        normal[k] = sign;
        return (sign * q[k] - half[k], normal);
    }
    let mut best: Option<(f64, f64, Vector3<f64>)> = None;
    // Faces the camera sees (outside their plane); all six if it is inside the box.
    let any_visible = (0..3).any(|k| eye[k].abs() > half[k]);
    for k in 0..3 {
        for sign in [-1.0, 1.0] {
            if any_visible && sign * eye[k] <= half[k] {
                continue;
            }
            let mut s = *q;
            s[k] = sign * half[k];
            for j in 0..3 {
                if j != k {
                    s[j] = q[j].clamp(-half[j], half[j]);
                }
            }
            let d = q - s;
            let dist = d.norm();
            if best.as_ref().is_none_or(|(b, _, _)| dist < *b) {
                let (e, u) = if dist < 1e-12 {
                    let mut normal = Vector3::zeros();
                    normal[k] = sign;
                    (0.0, normal)
                } else {
                    (dist, d / dist)
                };
                best = Some((dist, e, u));
            }
        }
    }
    best.map_or((0.0, Vector3::z()), |(_, e, u)| (e, u))
}

/// The ray `origin + t dir` against the box `[-half, half]` by slabs: the parameters
/// where the line enters and leaves it, and the axis of the entry face (`None` when the
/// ray runs parallel to every face); `None` when it misses a slab it runs along.
pub(super) fn ray_slabs(
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
    half: &Vector3<f64>,
) -> Option<(f64, f64, Option<usize>)> {
    let (mut t_near, mut t_far, mut axis) = (f64::NEG_INFINITY, f64::INFINITY, None);
    for k in 0..3 {
        if dir[k].abs() < 1e-15 {
            if origin[k].abs() > half[k] {
                return None;
            }
            continue;
        }
        let a = (-half[k] - origin[k]) / dir[k];
        let b = (half[k] - origin[k]) / dir[k];
        let (lo, hi) = (a.min(b), a.max(b));
        if lo > t_near {
            t_near = lo;
            axis = Some(k);
        }
        t_far = t_far.min(hi);
    }
    Some((t_near, t_far, axis))
}

/// The face (axis, sign) through which the ray `origin + t dir`, t > 0, enters the box
/// `[-half, half]`, if it hits it.
fn entry_face(
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
    half: &Vector3<f64>,
) -> Option<(usize, f64)> {
    let (t_near, t_far, axis) = ray_slabs(origin, dir, half)?;
    let k = axis?;
    (t_near <= t_far && t_near > 0.0).then(|| (k, -dir[k].signum()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on the faces of a box at `pose` that face `eye`, on a grid of `step` m.
    fn visible_points(
        pose: &Isometry3<f64>,
        half: &Vector3<f64>,
        eye: &Vector3<f64>,
        step: f64,
    ) -> Vec<Point3<f64>> {
        let eye_l = (pose.inverse() * Point3::from(*eye)).coords;
        let mut out = Vec::new();
        for k in 0..3 {
            for sign in [-1.0, 1.0] {
                if sign * eye_l[k] <= half[k] {
                    continue;
                }
                let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                let (ni, nj) = ((2.0 * half[i] / step) as i32, (2.0 * half[j] / step) as i32);
                for a in 0..=ni {
                    for b in 0..=nj {
                        let mut q = Vector3::zeros();
                        q[k] = sign * half[k];
                        q[i] = -half[i] + 2.0 * half[i] * f64::from(a) / f64::from(ni);
                        q[j] = -half[j] + 2.0 * half[j] * f64::from(b) / f64::from(nj);
                        out.push(pose * Point3::from(q));
                    }
                }
            }
        }
        out
    }

    /// Geodesic angle between two rotations modulo the box's half turns, deg.
    fn angle_mod_symmetry(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        let turns = [
            UnitQuaternion::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
        ];
        turns
            .iter()
            .map(|s| a.angle_to(&(b * s)).to_degrees())
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn recovers_boxes_from_their_visible_faces() {
        let half = Vector3::new(0.1075, 0.05125, 0.0325);
        let eye = Vector3::new(3.2, 2.8, 2.2);
        for (t, r) in [
            ([1.4, 0.9, 0.45], Vector3::new(0.3, 0.0, -0.6)),
            ([1.0, 0.6, 0.3], Vector3::new(1.2, 0.4, -1.0)),
            ([1.8, 1.2, 0.7], Vector3::new(0.0, 0.0, 0.0)),
            (
                [1.5, 0.5, 0.6],
                Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, -0.3),
            ),
        ] {
            let truth = Isometry3::from_parts(
                Translation3::new(t[0], t[1], t[2]),
                UnitQuaternion::from_scaled_axis(r),
            );
            let pts = visible_points(&truth, &half, &eye, 0.004);
            let fit = fit_box(&pts, &eye, &half, 0.001).expect("fit");
            let d = (fit.centre.translation.vector - truth.translation.vector).norm();
            let ang = angle_mod_symmetry(&fit.centre.rotation, &truth.rotation);
            assert!(
                d < 2e-4 && ang < 0.05,
                "{t:?} {r:?}: {:.3} mm {ang:.3} deg",
                d * 1e3
            );
            assert!(fit.inlier_fraction > 0.99, "{fit:?}");
        }
        assert!(fit_box(&[Point3::origin(); 5], &eye, &half, 0.001).is_none());
    }
}
