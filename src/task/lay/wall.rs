//! The wall's geometry, as pure functions of `[lay]` and the brick size: the slots in
//! laying order (course by course, along the wall), the footing, and how far a brick is
//! from its slot given the brick's symmetries.

use crate::config::{Bond, LayConfig};
use crate::sim::{SupportBox, WallSpec};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// One slot of the wall.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slot {
    /// Course (0 = on the footing) and place in the course (0 = at the wall's origin).
    pub course: usize,
    pub index: usize,
    /// The laid brick's base-corner pose, world frame.
    pub pose: Isometry3<f64>,
}

/// The wall of `lay` built of bricks of `brick_mm` (x, y, z; mm).
#[derive(Clone, Debug, PartialEq)]
pub struct WallLayout {
    /// The wall's frame: its origin on the footing's top, x along the wall, z up.
    pub frame: Isometry3<f64>,
    /// Every slot, in laying order.
    pub slots: Vec<Slot>,
    pub brick_half_extents: Vector3<f64>,
    /// Joint thickness, m.
    pub joint: f64,
    /// The footing and its bed, in the wall's frame.
    pub footing_boxes: Vec<SupportBox>,
}

impl WallLayout {
    pub fn new(lay: &LayConfig, brick_mm: [f64; 3]) -> Self {
        let [l, w, h] = brick_mm.map(|v| v / 1000.0);
        let j = lay.joint_mm / 1000.0;
        let p = lay.position_mm.map(|v| v / 1000.0);
        let frame = Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), lay.azimuth_deg.to_radians()),
        );
        let pitch = l + j;
        let mut slots = Vec::with_capacity(lay.wall_size());
        for course in 0..lay.courses {
            let offset = match lay.bond {
                Bond::Running => course as f64 * pitch / 2.0,
                Bond::Stack => 0.0,
            };
            let z = j + course as f64 * (h + j);
            for index in 0..lay.bricks_in_course(course) {
                let x = offset + index as f64 * pitch;
                slots.push(Slot {
                    course,
                    index,
                    pose: frame * Isometry3::translation(x, 0.0, z),
                });
            }
        }
        let length = lay.bricks_per_course as f64 * pitch - j;
        let m = lay.footing_margin_mm / 1000.0;
        // Down to the ground, or a 100 mm slab when the wall's origin is near or below it.
        let depth = if p[2] > 0.02 { p[2] } else { 0.1 };
        let make = SupportBox::spanning;
        let mut footing_boxes = vec![make((-m, length + m), (-m, w + m), (-depth, 0.0))];
        if j > 0.0 {
            footing_boxes.push(make((0.0, length), (0.0, w), (0.0, j)));
        }
        WallLayout {
            frame,
            slots,
            brick_half_extents: Vector3::new(l, w, h) / 2.0,
            joint: j,
            footing_boxes,
        }
    }

    /// The world's wall with the first `laid` slots filled at their exact poses.
    pub fn spec(&self, laid: &[Isometry3<f64>], density: f64) -> WallSpec {
        WallSpec {
            footing_pose: self.frame,
            footing_boxes: self.footing_boxes.clone(),
            laid: laid.to_vec(),
            brick_half_extents: self.brick_half_extents,
            joint: self.joint,
            density,
        }
    }

    /// The centre of a brick whose base corner is at `pose`.
    pub fn centre(&self, pose: &Isometry3<f64>) -> Vector3<f64> {
        (pose * Point3::from(self.brick_half_extents)).coords
    }

    /// The view a lay is drawn from: the wall's face from in front and to the side of its
    /// first brick, a little above, the arm and the source behind it; the wall in the
    /// frame's upper middle, clear of the close-up inset (bottom right).
    pub fn view(&self) -> crate::render::Camera {
        self.camera_on(
            |_| true,
            Vector3::new(0.05, 0.4, -0.03),
            Vector3::new(-1.3, -2.75, 1.67),
            44.0,
        )
    }

    /// A close view of one course: from in front of it and above, every brick and head
    /// joint of it seen.
    pub fn course_view(&self, course: usize) -> crate::render::Camera {
        self.camera_on(
            |s| s.course == course,
            Vector3::zeros(),
            Vector3::new(-0.3, -1.25, 0.7),
            40.0,
        )
    }

    /// A camera on the centre of the slots `pick` keeps, looking at it moved by `look`
    /// and seen from it moved by `eye` (both in the wall's frame: x along the wall, y
    /// across it, z up; m), with a vertical field of view of `fov_y_deg`.
    fn camera_on(
        &self,
        pick: impl Fn(&Slot) -> bool,
        look: Vector3<f64>,
        eye: Vector3<f64>,
        fov_y_deg: f32,
    ) -> crate::render::Camera {
        let centres: Vec<Vector3<f64>> = self
            .slots
            .iter()
            .filter(|s| pick(s))
            .map(|s| self.centre(&s.pose))
            .collect();
        let centre = centres.iter().sum::<Vector3<f64>>() / centres.len().max(1) as f64;
        let f = |v: Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
        crate::render::Camera {
            eye: f(centre + self.frame.rotation * eye),
            look_at: f(centre + self.frame.rotation * look),
            fov_y_deg,
        }
    }

    /// A base-corner pose turned half a turn about the brick's vertical axis through its
    /// centre: the same place in the wall.
    pub fn turned(&self, pose: &Isometry3<f64>) -> Isometry3<f64> {
        let h = self.brick_half_extents;
        *pose
            * Isometry3::translation(2.0 * h.x, 2.0 * h.y, 0.0)
            * Isometry3::rotation(Vector3::z() * std::f64::consts::PI)
    }
}

/// How far a brick at `pose` is from `slot` (both base-corner poses of a brick of half
/// extents `half`): the centres' distance (m) and the smallest rotation (rad) between
/// them over the box's four symmetries (a half turn about each axis through its centre).
pub fn placement_error(
    pose: &Isometry3<f64>,
    slot: &Isometry3<f64>,
    half: &Vector3<f64>,
) -> (f64, f64) {
    let c = |p: &Isometry3<f64>| (p * Point3::from(*half)).coords;
    let d = (c(pose) - c(slot)).norm();
    let pi = std::f64::consts::PI;
    let r = pose.rotation;
    let theta = [
        Vector3::zeros(),
        Vector3::x() * pi,
        Vector3::y() * pi,
        Vector3::z() * pi,
    ]
    .iter()
    .map(|axis| {
        let s = slot.rotation * UnitQuaternion::from_scaled_axis(*axis);
        r.angle_to(&s)
    })
    .fold(f64::INFINITY, f64::min);
    (d, theta)
}
