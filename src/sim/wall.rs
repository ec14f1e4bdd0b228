//! The lay task's wall: a fixed footing with its mortar bed, and the bricks already laid,
//! each a dynamic body carrying the mortar bed of the course above on its top face.
//!
//! **Mortar.** A bed joint is a layer of `joint` thickness, rigid in itself and part of
//! the body under it (the footing, or the brick below), so a brick laid on it rests at
//! its slot's height. Its contacts take the mortar's friction and restitution (high, and
//! none by default) through the grasp world's per-pair materials, and Rapier's soft
//! contact of the grasp world (`grasp.contact_frequency_hz`) is its compliance. Head
//! joints are open gaps of the joint's width: bricks in a course do not touch. What is
//! not modelled: adhesion (a laid brick is held by gravity and friction only) and the
//! mortar squeezing out as a brick is tapped down.

use super::{to_glam_pose, World};
use nalgebra::{Isometry3, Point3, Vector3};
use rapier3d::prelude::*;

/// Collider tag of a laid brick and its bed on top.
pub(super) const TAG_WALL: u128 = 5 << 64;
/// Collider tag of the footing and its bed.
pub(super) const TAG_FOOTING: u128 = 6 << 64;

/// A box in a body's frame: centre and half extents, m.
pub use super::grasp::SupportBox as LocalBox;

/// What the world needs to build a wall.
#[derive(Clone, Debug, PartialEq)]
pub struct WallSpec {
    /// The footing's pose and its boxes (the footing and its bed) in that frame.
    pub footing_pose: Isometry3<f64>,
    pub footing_boxes: Vec<LocalBox>,
    /// Base-corner poses of the bricks already laid.
    pub laid: Vec<Isometry3<f64>>,
    /// Half extents of a brick, m.
    pub brick_half_extents: Vector3<f64>,
    /// Bed joint thickness, m (the bed on top of each laid brick).
    pub joint: f64,
    /// Brick density, kg/m^3.
    pub density: f64,
}

/// The wall's bodies in the world.
pub(crate) struct WallParts {
    footing: RigidBodyHandle,
    footing_boxes: Vec<LocalBox>,
    bricks: Vec<RigidBodyHandle>,
    half: Vector3<f64>,
}

impl World {
    /// Add a wall (a grasp world only: the mortar's materials live in its hooks). The laid
    /// bricks may sleep once at rest; a brick laid on them or a push wakes them.
    pub fn insert_wall(&mut self, spec: &WallSpec, mortar: (f64, f64)) {
        let Some(grasp) = self.grasp.as_mut() else {
            return;
        };
        grasp.materials.mortar = Some((mortar.0 as f32, mortar.1 as f32));
        let physics = &mut self.physics;
        let footing = super::grasp::insert_fixed_boxes(
            physics,
            &spec.footing_pose,
            &spec.footing_boxes,
            mortar.0 as f32,
            TAG_FOOTING,
        );
        let h = spec.brick_half_extents;
        let (hx, hy, hz) = (h.x as f32, h.y as f32, h.z as f32);
        let j = spec.joint as f32;
        let mut bricks = Vec::with_capacity(spec.laid.len());
        for pose in &spec.laid {
            let body = physics.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(to_glam_pose(pose))
                    .ccd_enabled(true)
                    .build(),
            );
            let brick = ColliderBuilder::cuboid(hx, hy, hz)
                .translation(Vector::new(hx, hy, hz))
                .density(spec.density as f32)
                .friction(mortar.0 as f32)
                .active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS)
                .user_data(TAG_WALL)
                .build();
            physics.insert_collider(brick, Some(body));
            if j > 0.0 {
                // The bed of the course above: massless, on the top face.
                let bed = ColliderBuilder::cuboid(hx, hy, j / 2.0)
                    .translation(Vector::new(hx, hy, 2.0 * hz + j / 2.0))
                    .density(0.0)
                    .friction(mortar.0 as f32)
                    .active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS)
                    .user_data(TAG_WALL)
                    .build();
                physics.insert_collider(bed, Some(body));
            }
            bricks.push(body);
        }
        self.wall = Some(WallParts {
            footing,
            footing_boxes: spec.footing_boxes.clone(),
            bricks,
            half: h,
        });
    }

    /// Base-corner poses of the laid bricks (empty without a wall).
    pub fn laid_brick_poses(&self) -> Vec<Isometry3<f64>> {
        self.wall.as_ref().map_or_else(Vec::new, |w| {
            w.bricks.iter().map(|h| self.pose_of(*h)).collect()
        })
    }

    /// Centres of the laid bricks, world frame, m.
    pub fn laid_brick_centres(&self) -> Vec<Vector3<f64>> {
        let half = self.wall.as_ref().map_or(Vector3::zeros(), |w| w.half);
        self.laid_brick_poses()
            .iter()
            .map(|p| (p * Point3::from(half)).coords)
            .collect()
    }

    /// The footing's pose and its boxes (none without a wall).
    pub fn footing(&self) -> (Isometry3<f64>, Vec<LocalBox>) {
        match self.wall.as_ref() {
            None => (Isometry3::identity(), Vec::new()),
            Some(w) => (self.pose_of(w.footing), w.footing_boxes.clone()),
        }
    }

    /// Push laid brick `i` with `force` (N, world frame) at its centre from now until
    /// the next call (a zero force ends the push). Returns whether there is such a brick.
    pub fn push_laid_brick(&mut self, i: usize, force: Vector3<f64>) -> bool {
        let Some(h) = self.wall.as_ref().and_then(|w| w.bricks.get(i).copied()) else {
            return false;
        };
        self.physics.bodies.get_mut(h).is_some_and(|b| {
            b.reset_forces(true);
            b.add_force(
                Vector::new(force.x as f32, force.y as f32, force.z as f32),
                true,
            );
            true
        })
    }

    /// The laid bricks' bodies, for the stability check.
    pub(super) fn wall_bodies(&self) -> &[RigidBodyHandle] {
        self.wall.as_ref().map_or(&[], |w| &w.bricks)
    }

    /// A robot body touches a laid brick or the footing right now.
    pub fn robot_touches_wall(&self) -> bool {
        let kind = |t: u128| t & !((1u128 << 64) - 1);
        self.touching_tags().any(|(a, b)| {
            matches!(
                (kind(a), kind(b)),
                (super::TAG_ROBOT, TAG_WALL | TAG_FOOTING)
                    | (TAG_WALL | TAG_FOOTING, super::TAG_ROBOT)
            )
        })
    }

    /// The picked brick's base-corner pose and velocity magnitudes: linear (m/s) and
    /// angular (rad/s).
    pub fn brick_speeds(&self) -> (f64, f64) {
        self.physics.bodies.get(self.brick).map_or((0.0, 0.0), |b| {
            (
                f64::from(b.linvel().length()),
                f64::from(b.angvel().length()),
            )
        })
    }
}
