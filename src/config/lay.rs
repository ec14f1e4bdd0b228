//! `[lay]`: laying the picked brick in a wall (`task.kind = "lay"`): the wall's size,
//! place, joints and bond, the mortar's contact, and the place, release and settle
//! phases. The pick before it reads `[grasp]`.
//!
//! Defaults: a wall of 3 courses of 5 standard bricks (the brick is `task.brick_size_mm`,
//! 215 x 102.5 x 65 mm) with 10 mm joints in running bond, on a footing whose top is
//! 200 mm above the ground, its first brick 1000 mm out along x and 800 mm to the -y
//! side of the base: within the arm's reach, clear of the source region (y >= 400 mm).

use super::{check, check_fields, check_finite, check_non_negative, check_positive};
use crate::error::Result;
use serde::{Deserialize, Serialize};

/// How the courses of the wall are offset.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Bond {
    /// Each course offset by half a brick pitch from the one below, and one brick
    /// shorter: the ends are racked back (without half bats, which the source does not
    /// hold, the end brick of a course offset over a full one would tip). The default.
    #[default]
    Running,
    /// Every course right above the one below (no offset, continuous head joints).
    Stack,
}

impl Bond {
    pub const ALL: [Bond; 2] = [Bond::Running, Bond::Stack];

    pub fn name(self) -> &'static str {
        match self {
            Bond::Running => "running",
            Bond::Stack => "stack",
        }
    }
}

/// The lay task's wall and phases. Lengths in mm, angles in deg, times in s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LayConfig {
    /// Courses of the wall. Default 3.
    pub courses: usize,
    /// Bricks in the first course (each course above of a running bond holds one fewer).
    /// Default 5.
    pub bricks_per_course: usize,
    /// The wall's origin: the footing's top face at the outer corner of the first brick's
    /// bed (x along the wall, y its face, z up), world frame, mm. Default [1000, -800, 200].
    pub position_mm: [f64; 3],
    /// Direction of the wall about world z (0 = along +x), deg. Default 0.
    pub azimuth_deg: f64,
    /// Bed and head joint thickness, mm. Default 10.
    pub joint_mm: f64,
    /// Bond: "running" | "stack". Default "running".
    pub bond: Bond,
    /// Friction of the mortar bed (brick on mortar, brick on brick in the wall). Default 0.9.
    pub mortar_friction: f64,
    /// Restitution of the mortar bed. Default 0.
    pub mortar_restitution: f64,
    /// Footing margin beyond the wall on every side, mm. Default 100.
    pub footing_margin_mm: f64,
    /// Grasp depth of the pick before the lay: the TCP below the brick's top face, mm
    /// (replaces `grasp.grasp_depth_mm`, 30: the 80 mm fingers would then reach past the
    /// brick's bed face and scrape the course below). Default 15.
    pub grasp_depth_mm: f64,
    /// The carry ends over the slot, the brick this far above it, mm. Default 150.
    pub preplace_height_mm: f64,
    /// The brick is released this far above its slot, mm (it drops onto the bed).
    /// Default 1.
    pub release_height_mm: f64,
    /// Descent speed of the scripted policy, mm/s. Default 60.
    pub place_speed_mm_s: f64,
    /// The carry first takes the brick this far out of its support, along the support's
    /// normal (0 = straight to the pre-place pose), mm. The pick's lift runs along world
    /// z, which on a support tipped about x slides the brick along its bottom plate; a
    /// carry turning from there pushed the brick out of the fingers. Default 100.
    pub withdraw_mm: f64,
    /// ... then rises this far along world z before it turns to the wall, mm: a
    /// joint-space carry from a tool held sideways swept the brick back into its support
    /// (held-out episode 0). Default 150.
    pub rise_mm: f64,
    /// The carry ends within this distance of the pre-place pose (its withdrawal, of
    /// the withdrawn pose), mm. Default 5.
    pub carry_tolerance_mm: f64,
    /// The place target is planned again at every control step of the descent from the
    /// brick as it lies in the hand then, as a machine that watches the brick in its hand
    /// (a wrist camera) would: the brick turns in a two-finger grip as the carry stops
    /// (seen: 4.6 deg in the descent's first 8 steps), and a target planned once, as the
    /// carry ends, laid it that far off. `false`: planned once. Default true.
    pub place_tracks_brick: bool,
    /// The descent ends within this distance of the release pose, mm. Default 0.5.
    pub place_tolerance_mm: f64,
    /// ... and within this rotation, deg. Default 0.2.
    pub place_tolerance_deg: f64,
    /// Release: the fingers open until both have opened this far from their grip, mm.
    /// Default 10.
    pub release_open_mm: f64,
    /// Retreat of the TCP along world z after the release, mm. Default 100.
    pub retreat_mm: f64,
    /// Settle: the brick is judged this long after the release, s. Default 1.
    pub settle_s: f64,
    /// Success: at most this far from its slot (centre), mm. Default 3.
    pub success_distance_mm: f64,
    /// Success: at most this rotation from its slot, deg. Default 1.
    pub success_rotation_deg: f64,
    /// Success: no brick already laid moved more than this, mm. Default 1.
    pub max_wall_disturbance_mm: f64,
    /// Success: at rest at the end: the brick's speed below this, mm/s. Default 2.
    pub rest_speed_mm_s: f64,
    /// Episode length limit, control steps. Default 900.
    pub max_steps: usize,
}

impl Default for LayConfig {
    fn default() -> Self {
        LayConfig {
            courses: 3,
            bricks_per_course: 5,
            position_mm: [1000.0, -800.0, 200.0],
            azimuth_deg: 0.0,
            joint_mm: 10.0,
            bond: Bond::Running,
            mortar_friction: 0.9,
            mortar_restitution: 0.0,
            footing_margin_mm: 100.0,
            grasp_depth_mm: 15.0,
            preplace_height_mm: 150.0,
            release_height_mm: 1.0,
            place_speed_mm_s: 60.0,
            withdraw_mm: 100.0,
            rise_mm: 150.0,
            carry_tolerance_mm: 5.0,
            place_tracks_brick: true,
            place_tolerance_mm: 0.5,
            place_tolerance_deg: 0.2,
            release_open_mm: 10.0,
            retreat_mm: 100.0,
            settle_s: 1.0,
            success_distance_mm: 3.0,
            success_rotation_deg: 1.0,
            max_wall_disturbance_mm: 1.0,
            rest_speed_mm_s: 2.0,
            max_steps: 900,
        }
    }
}

impl LayConfig {
    /// Reject values out of range with the key that is wrong.
    pub fn validate(&self) -> Result<()> {
        check(self.courses >= 1, "lay.courses", || {
            format!("{} must be at least 1", self.courses)
        })?;
        // A racked running bond loses a brick a course.
        let min_bricks = match self.bond {
            Bond::Running => self.courses,
            Bond::Stack => 1,
        };
        check(
            self.bricks_per_course >= min_bricks,
            "lay.bricks_per_course",
            || {
                format!(
                    "{} must be at least {min_bricks} (each course of a running bond holds one brick fewer)",
                    self.bricks_per_course
                )
            },
        )?;
        check(
            self.courses * self.bricks_per_course <= 200,
            "lay.courses",
            || {
                format!(
                    "{} courses of {} is more than 200 bricks",
                    self.courses, self.bricks_per_course
                )
            },
        )?;
        for (i, v) in self.position_mm.iter().enumerate() {
            check_finite(&format!("lay.position_mm[{i}]"), *v)?;
        }
        check_finite("lay.azimuth_deg", self.azimuth_deg)?;
        check_fields!(
            check_positive,
            self,
            "lay",
            [
                joint_mm,
                preplace_height_mm,
                place_speed_mm_s,
                carry_tolerance_mm,
                place_tolerance_mm,
                place_tolerance_deg,
                release_open_mm,
                success_distance_mm,
                success_rotation_deg,
                max_wall_disturbance_mm,
                rest_speed_mm_s,
            ]
        )?;
        check_fields!(
            check_non_negative,
            self,
            "lay",
            [
                mortar_friction,
                mortar_restitution,
                footing_margin_mm,
                grasp_depth_mm,
                withdraw_mm,
                rise_mm,
                release_height_mm,
                retreat_mm,
                settle_s,
            ]
        )?;
        check(
            self.mortar_restitution <= 1.0,
            "lay.mortar_restitution",
            || format!("{} must be in [0, 1]", self.mortar_restitution),
        )?;
        check(
            self.release_height_mm < self.preplace_height_mm,
            "lay.release_height_mm",
            || {
                format!(
                    "{} must be below lay.preplace_height_mm = {}",
                    self.release_height_mm, self.preplace_height_mm
                )
            },
        )?;
        check(self.max_steps >= 1, "lay.max_steps", || {
            format!("{} must be at least 1", self.max_steps)
        })
    }

    /// Bricks in the whole wall.
    pub fn wall_size(&self) -> usize {
        (0..self.courses).map(|c| self.bricks_in_course(c)).sum()
    }

    /// Bricks in course `c` (0 = the bottom one).
    pub fn bricks_in_course(&self, c: usize) -> usize {
        match self.bond {
            Bond::Running => self.bricks_per_course.saturating_sub(c),
            Bond::Stack => self.bricks_per_course,
        }
    }
}
